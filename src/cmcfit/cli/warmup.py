"""`cmcfit warmup`."""

from __future__ import annotations

import click

__all__ = ["warmup"]


@click.command()
def warmup() -> None:
    """Compile the kernels into the cache (once per installation; a later run only loads them)."""
    from cmcfit.fitting.warmup import warmup as run_warmup

    report = run_warmup()
    what = "compiled" if report.compiled else "loaded"
    click.echo(f"kernels {what} in {report.seconds:.1f} s ({report.cache_dir})")
