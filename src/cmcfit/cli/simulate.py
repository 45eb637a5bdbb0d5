"""`cmcfit simulate`."""

from __future__ import annotations

from pathlib import Path

import click

from cmcfit.cli.params import (
    NON_NEGATIVE,
    POSITIVE,
    Real,
    build,
    count,
    field_option,
    force_option,
    seed_option,
)

__all__ = ["simulate"]


@click.command()
@click.argument("outdir", type=click.Path(path_type=Path))
@click.option("--subjects", type=click.IntRange(min=1), default=1, show_default=True)
@field_option("--samples", type=click.IntRange(min=200), field=("PhantomOptions", "n_samples"),
               help="Samples per repetition.")
@field_option("--rate-hz", type=POSITIVE, field=("PhantomOptions", "rate_hz"))
@field_option("--noise-mm", type=NON_NEGATIVE, field=("PhantomOptions", "noise_mm"),
               help="SD of white marker noise, mm.")
@field_option("--sta-mm", type=NON_NEGATIVE, field=("PhantomOptions", "sta_mm"),
               help="SD of the smooth soft-tissue artifact, mm.")
@field_option("--gap-fraction", type=Real(0, high=0.5, high_open=True), field=("PhantomOptions", "gap_fraction"),
               help="Share of samples lost to occlusion gaps.")
@seed_option
@click.option("--format", "fmt", type=click.Choice(["trc", "c3d", "csv"]), default="trc",
              show_default=True)
@force_option
def simulate(outdir, subjects, samples, rate_hz, noise_mm, sta_mm, gap_fraction, seed,
             fmt, force) -> None:
    """Write phantom calibration trials with a known ground truth (truth.json) to OUTDIR."""
    from cmcfit.outputs import Output, check_outputs
    from cmcfit.simulate import PhantomOptions, simulate_cohort

    check_outputs([Output(outdir, "OUTDIR", folder=True, kind="simulate")], [], force=force)
    opts = build(PhantomOptions, {"n_samples": "--samples", "rate_hz": "--rate-hz",
                                   "noise_mm": "--noise-mm", "sta_mm": "--sta-mm",
                                   "gap_fraction": "--gap-fraction"},
                  n_samples=samples, rate_hz=rate_hz, noise_mm=noise_mm, sta_mm=sta_mm,
                  gap_fraction=gap_fraction)
    truth = simulate_cohort(outdir, n_subjects=subjects, options=opts, seed=seed, fmt=fmt)
    n = len(truth["hands"])
    n_trials = sum(len(h["trials"]) for h in truth["hands"])
    click.echo(f"wrote {count(n_trials, 'trial')} of {count(n, 'hand')} "
               f"({count(subjects, 'subject')}) and truth.json to {outdir}")
