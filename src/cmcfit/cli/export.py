"""`cmcfit export`."""

from __future__ import annotations

from pathlib import Path

import click

__all__ = ["export_command"]


@click.command("export")
@click.argument("model", type=click.Path(path_type=Path))
@click.option("--format", "fmt", type=click.Choice(["osim", "mjcf", "urdf", "all"]),
              required=True,
              help="osim: OpenSim model; mjcf: MuJoCo XML; urdf: URDF; all: the three into the "
                   "folder -o.")
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              metavar="FILE|DIR", help="The file to write (a folder for --format all).")
def export_command(model, fmt, output) -> None:
    """Export a fitted MODEL for OpenSim, MuJoCo or URDF tools (metres; coordinates
    cmc_flexion, cmc_pronation, cmc_abduction = the angles of `cmcfit angles`)."""
    from cmcfit.export import export_model
    from cmcfit.outputs import Output, check_outputs

    outs = [Output(output, "-o", folder=(fmt == "all"))]
    if fmt == "all":
        stem = model.stem
        outs += [Output(output / f"{stem}{suffix}", f"{stem}{suffix} in -o", make_parent=True)
                 for suffix in (".osim", ".mjcf.xml", ".urdf")]
    check_outputs(outs, [model])
    for path in export_model(model, fmt, output):
        click.echo(f"wrote {path}")
