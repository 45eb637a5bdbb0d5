"""`cmcfit validate`."""

from __future__ import annotations

from pathlib import Path

import click

from cmcfit.cli.params import figures_option, seed_option, workers_option

__all__ = ["validate"]


@click.command()
@click.option("--quick", is_flag=True,
              help="3 hands per level, 1500 samples per repetition (under 2 minutes).")
@click.option("--hands", type=click.IntRange(min=1), default=None,
              help="Hands per level (default 12, 3 with --quick).")
@click.option("--samples", type=click.IntRange(min=200), default=None,
              help="Samples per repetition (default 4500, 1500 with --quick).")
@click.option("-o", "--output", type=click.Path(path_type=Path), default=Path("cmcfit-validation"),
              show_default=True, help="Output folder: validation.md, the CSV tables, the figure.")
@seed_option
@workers_option
@figures_option
def validate(quick, hands, samples, output, seed, workers, figures) -> None:
    """Every approach on phantom cohorts at several artifact levels, against the truth."""
    from cmcfit.validation import markdown_table, run_validation, write_validation

    if output.exists() and not output.is_dir():
        raise click.BadParameter(f"{output} exists and is not a folder",
                                 param_hint="'-o' / '--output'")
    result = run_validation(hands=hands or (3 if quick else 12),
                            n_samples=samples or (1500 if quick else 4500), seed=seed,
                            workers=workers)
    files = write_validation(result, output, figures=figures)
    click.echo(markdown_table(result.summary), nl=False)
    click.echo(f"  {len(result.rows)} fits in {result.wall_s:.1f} s (CPU {result.cpu_s:.1f} s)")
    for f in files:
        click.echo(f"  wrote {f}")
