"""`cmcfit demo`."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from cmcfit.cli.params import (
    field_option,
    figures_option,
    force_option,
    seed_option,
    workers_option,
)

__all__ = ["demo"]


@click.command()
@click.argument("outdir", type=click.Path(path_type=Path), default=Path("cmcfit-demo"))
@field_option("--hands", type=click.IntRange(min=2), field=("DemoOptions", "hands"),
              help="Hands to simulate, two per subject (48 is the paper's cohort).")
@field_option("--samples", type=click.IntRange(min=200), field=("PhantomOptions", "n_samples"),
               help="Samples per repetition.")
@seed_option
@workers_option
@figures_option
@force_option
def demo(outdir, hands, samples, seed, workers, figures, force) -> None:
    """Simulate a phantom cohort, fit it with the paper's four approaches and the default
    method (hybrid), and write the report.

    The phantom (trials, truth.json, study.toml) goes to OUTDIR/phantom, the study (models,
    tables, report.html, figures) to OUTDIR/study. A second run reuses the fits already done.
    """
    from cmcfit.demo import run_demo
    from cmcfit.outputs import Output, check_outputs

    check_outputs([Output(outdir, "OUTDIR", folder=True, kind="demo"),
                   Output(outdir / "phantom", "OUTDIR/phantom", folder=True, kind="simulate"),
                   Output(outdir / "study", "OUTDIR/study", folder=True, kind="study")], [],
                  force=force)
    if hands % 2:
        raise click.BadParameter(f"each subject has two hands: expected an even number, got "
                                 f"{hands}", param_hint="--hands")

    def say(line: str, progress: bool) -> None:
        click.echo(line, err=progress)

    result = run_demo(outdir, hands=hands, samples=samples, seed=seed, workers=workers,
                      figures=figures, say=say, replace=force)
    if result.n_failed:
        sys.exit(1)
