"""`cmcfit sensitivity`."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from cmcfit.cli.params import (
    field_option,
    figures_option,
    force_option,
    range_pair,
    seed_option,
    shown_pair,
    workers_option,
)
from cmcfit.cli.progress import progress
from cmcfit.names import SENSITIVITY_METHODS

__all__ = ["sensitivity"]


@click.command()
@click.argument("manifest", type=click.Path(path_type=Path))
@field_option("--draws", type=click.IntRange(min=2), field=("SensitivityOptions", "draws"),
              help="Latin hypercube draws of the weights.")
@click.option("-o", "--output", type=click.Path(path_type=Path),
              default=Path("cmcfit-sensitivity"), show_default=True,
              help="Output folder: sensitivity.csv, correlations, breaks.csv, summary.md, "
                   "report/; nominal/ and draws/ (what a rerun resumes from).")
@field_option("--sigma-ps-deg", "sigma_ps", field=("Ranges", "sigma_ps_deg"), shown=shown_pair,
              callback=range_pair, metavar="LO,HI", help="Range of sigma_2, degrees.")
@field_option("--mu-d-mm", "mu_d", field=("Ranges", "mu_d_mm"), shown=shown_pair,
              callback=range_pair, metavar="LO,HI", help="Range of mu_d, mm.")
@field_option("--sigma-d-mm", "sigma_d", field=("Ranges", "sigma_d_mm"), shown=shown_pair,
              callback=range_pair, metavar="LO,HI", help="Range of sigma_d, mm.")
@click.option("--method", type=click.Choice(SENSITIVITY_METHODS), default="anatomy",
              show_default=True,
              help="The approach refitted (hybrid: its stage 1 is the anatomy cost).")
@field_option("--start", type=click.Choice(["warm", "cold"]),
              field=("SensitivityOptions", "start"),
              help="Refit from the nominal fit's optima, or by the whole search.")
@seed_option
@workers_option
@click.option("--scheduler", metavar="tcp://HOST:PORT", default=None,
              help="Run on a Dask cluster instead (needs cmcfit[cluster]).")
@figures_option
@force_option
def sensitivity(manifest, draws, output, sigma_ps, mu_d, sigma_d, method, start, seed, workers,
                scheduler, figures, force) -> None:
    """Refit every hand of a study manifest (anatomy approach) for Latin hypercube draws of
    the weights; rank correlations, partial dependence plots, ordering breaks."""
    from cmcfit.io.manifest import read_manifest
    from cmcfit.sensitivity import Ranges, run_sensitivity, summary_markdown, write_outputs

    try:
        ranges = Ranges(sigma_ps_deg=sigma_ps, mu_d_mm=mu_d, sigma_d_mm=sigma_d)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None
    m = read_manifest(manifest)
    from cmcfit.outputs import Output, check_outputs

    trials = [t for h in m.hands for t in h.trials]
    check_outputs([Output(output, "-o", folder=True, kind="sensitivity")], [manifest, *trials],
                  force=force)

    result = run_sensitivity(m, output, draws=draws, ranges=ranges, seed=seed, start=start,
                             workers=workers, scheduler=scheduler,
                             on_done=progress("sensitivity", "chunk"), method=method)
    files = write_outputs(result, ranges, seed, start, figures=figures)
    click.echo(summary_markdown(result, ranges, seed, start), nl=False)
    click.echo(f"{result.refitted} refitted, {result.skipped} already done, "
               f"{len(result.failures)} failed, in {result.wall_s:.1f} s "
               f"(CPU {result.cpu_s:.1f} s)")
    for f in files:
        click.echo(f"  wrote {f}")
    if result.failures:
        sys.exit(1)
