"""`cmcfit angles`."""

from __future__ import annotations

from pathlib import Path

import click

from cmcfit.cli.params import count, force_option, map_option

__all__ = ["angles"]


@click.command()
@click.argument("model", type=click.Path(path_type=Path))
@click.argument("trial", type=click.Path(path_type=Path))
@map_option
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="Angles file to write: CSV (time_s, fe_deg, ps_deg, aa_deg) or .mot; - for "
                   "standard output.")
@click.option("--format", "fmt", type=click.Choice(["csv", "mot"]), default=None,
              help="csv, or mot: an OpenSim motion file of cmc_flexion, cmc_pronation, "
                   "cmc_abduction in degrees, for the `cmcfit export` model (default: mot for "
                   "an .mot output, else csv).")
@click.option("--margin-deg", type=click.FloatRange(min=0), default=5.0, show_default=True,
              help="Flag a sample more than this outside the model's calibrated range of a DOF, "
                   "degrees (the CSV's flags column).")
@force_option
def angles(model, trial, map_, output, fmt, margin_deg, force) -> None:
    """Joint angles of any trial of a hand under its fitted MODEL.

    The trial is read with the marker map and side the model was fitted with (when the trial
    has those labels); --map wins over it.
    """
    from cmcfit.api import angles as angles_api
    from cmcfit.api import load_model
    from cmcfit.outputs import Output, check_outputs, is_stdout, map_inputs, write_output

    check_outputs([Output(output, "-o", stdout_ok=True)], [model, trial, *map_inputs(map_)],
                  force=force)
    jm = load_model(model)
    ja = angles_api(jm, trial, marker_map=map_)
    if map_ is None and jm.marker_map is not None:
        given = jm.marker_map.get("given")
        click.echo(f"markers: the model's map{f' ({given})' if given else ''}, {jm.side} hand",
                   err=is_stdout(output))
    from cmcfit.angle_flags import check_angles
    from cmcfit.io.results import read_json

    check = check_angles(read_json(model), ja.theta, margin_deg=margin_deg)
    if (fmt or ("mot" if output.suffix.lower() == ".mot" else "csv")) == "mot":
        from cmcfit.export.mot import mot_text

        name = "cmc_angles" if is_stdout(output) else (output.stem or "cmc_angles")
        data = mot_text(ja.time_s, ja.theta, name=name, source=str(trial)).encode("utf-8")
    else:
        from cmcfit.io.results import angles_csv_bytes

        data = angles_csv_bytes(ja.time_s, ja.degrees, flags=check.flags)
    write_output(output, data)
    import numpy as np

    n_missing = int(np.sum(~np.isfinite(ja.theta[:, 0])))
    where = "to standard output" if is_stdout(output) else f"wrote {output}"
    click.echo(f"{trial}: {count(ja.theta.shape[0], 'sample')} ({n_missing} NaN for missing "
               f"markers); {where}", err=is_stdout(output))
    for line in check.lines():
        click.echo(line, err=is_stdout(output))
