"""`cmcfit export`."""

from __future__ import annotations

from pathlib import Path

import click

from cmcfit.cli.params import force_option
from cmcfit.names import EXPORT_SUFFIXES

__all__ = ["export_command"]


@click.command("export")
@click.argument("model", type=click.Path(path_type=Path))
@click.option("--format", "fmt", type=click.Choice([*EXPORT_SUFFIXES, "all"]),
              required=True,
              help="osim: OpenSim model; mjcf: MuJoCo XML; urdf: URDF; all: the three into the "
                   "folder -o.")
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              metavar="FILE|DIR", help="The file to write (a folder for --format all).")
@click.option("--allow-unreliable", is_flag=True,
              help="Export a model whose verdict is unreliable (refused otherwise: exit 3, "
                   "nothing written).")
@force_option
def export_command(model, fmt, output, allow_unreliable, force) -> None:
    """Export a fitted MODEL for OpenSim, MuJoCo or URDF tools (metres; coordinates
    cmc_flexion, cmc_pronation, cmc_abduction = the angles of `cmcfit angles`)."""
    from cmcfit.export import export_model, export_verdict_lines
    from cmcfit.outputs import Output, check_outputs

    outs = [Output(output, "-o", folder=(fmt == "all"))]
    if fmt == "all":
        stem = model.stem
        outs += [Output(output / f"{stem}{suffix}", f"{stem}{suffix} in -o", make_parent=True)
                 for suffix in EXPORT_SUFFIXES.values()]
    check_outputs(outs, [model], force=force)
    for path in export_model(model, fmt, output, allow_unreliable=allow_unreliable):
        click.echo(f"wrote {path}")
    for line in export_verdict_lines(model):
        click.echo(line, err=True)
