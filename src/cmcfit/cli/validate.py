"""`cmcfit validate`."""

from __future__ import annotations

from pathlib import Path

import click

from cmcfit.cli.params import figures_option, force_option, seed_option, workers_option
from cmcfit.cli.progress import progress
from cmcfit.options import QUICK_VALIDATION, ValidationOptions

__all__ = ["validate"]


@click.command()
@click.option("--quick", is_flag=True,
              help=f"{QUICK_VALIDATION.hands} hands per level, {QUICK_VALIDATION.n_samples} "
                   "samples per repetition (under 2 minutes).")
@click.option("--hands", type=click.IntRange(min=1), default=None,
              help=f"Hands per level (default {ValidationOptions.hands}, "
                   f"{QUICK_VALIDATION.hands} with --quick).")
@click.option("--samples", type=click.IntRange(min=200), default=None,
              help=f"Samples per repetition (default {ValidationOptions.n_samples}, "
                   f"{QUICK_VALIDATION.n_samples} with --quick).")
@click.option("-o", "--output", type=click.Path(path_type=Path), default=Path("cmcfit-validation"),
              show_default=True, help="Output folder: validation.md, the CSV tables, the figure.")
@seed_option
@workers_option
@figures_option
@force_option
def validate(quick, hands, samples, output, seed, workers, figures, force) -> None:
    """Every approach on phantom cohorts at several artifact levels, against the truth: the
    errors, whether each fit's calibrated 95 % cone holds the true axis and how wide it is, and
    the verdicts against the errors (validation.md in the output folder)."""
    from cmcfit.validation import markdown_table, run_validation, write_validation

    if output.exists() and not output.is_dir():
        raise click.BadParameter(f"{output} exists and is not a folder",
                                 param_hint="'-o' / '--output'")
    from cmcfit.outputs import Output, check_outputs

    check_outputs([Output(output, "-o", folder=True, kind="validate")], [], force=force)
    base = QUICK_VALIDATION if quick else ValidationOptions()
    result = run_validation(hands=hands or base.hands, n_samples=samples or base.n_samples,
                            seed=seed, workers=workers, on_done=progress("validate", "hand"))
    files = write_validation(result, output, figures=figures)
    from cmcfit.trust import COVERAGE_COLUMNS, VERDICT_COLUMNS, coverage_rows, table, verdict_rows

    click.echo(markdown_table(result.summary), nl=False)
    click.echo("\ncalibrated 95 % cones: truth inside, median half-angle and median error")
    click.echo(table(coverage_rows(result.rows), COVERAGE_COLUMNS[1:4] + COVERAGE_COLUMNS[5:7]
                     + COVERAGE_COLUMNS[9:]), nl=False)
    click.echo("\nverdicts against the errors (ok bounds: FE 10°, AA 20°)")
    click.echo(table(verdict_rows(result.rows), VERDICT_COLUMNS[1:]), nl=False)
    click.echo(f"  {len(result.rows)} fits in {result.wall_s:.1f} s (CPU {result.cpu_s:.1f} s)")
    for f in files:
        click.echo(f"  wrote {f}")
