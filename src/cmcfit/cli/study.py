"""`cmcfit study`."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import click

from cmcfit.cli.params import workers_option
from cmcfit.studyfolder import StudyFolder

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.study import TaskOutcome

__all__ = ["study"]


@click.command()
@click.argument("manifest", type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="Output folder: models/, hands.csv, the tables (CSV and Markdown).")
@workers_option
@click.option("--scheduler", metavar="tcp://HOST:PORT", default=None,
              help="Run on a Dask cluster instead (needs cmcfit[cluster]).")
@click.option("--force", is_flag=True,
              help="Refit hands that are already done, and write into an output folder that "
                   "cmcfit did not write (refused otherwise).")
def study(manifest, output, workers, scheduler, force) -> None:
    """Fit every hand of a study manifest with every approach; write the tables."""
    from cmcfit.io.manifest import read_manifest
    from cmcfit.study import run_study

    m = read_manifest(manifest)
    progress = _Progress(output)
    try:
        result = run_study(m, output, workers=workers, scheduler=scheduler, force=force,
                           replace=force,
                           on_done=progress.done, on_start=progress.start)
    finally:
        progress.close()
    click.echo(f"study {manifest}: {len(result.fitted)} fitted, {len(result.skipped)} already "
               f"done, {len(result.failures)} failed, in {result.elapsed_s:.1f} s")
    for name, path in result.tables.items():
        click.echo(f"  {name}: {path}")
    if result.tables:
        from cmcfit.summary import study_verdict_lines

        for line in study_verdict_lines(output, m.methods):
            click.echo(line)
    if result.failures:
        click.echo(f"cmcfit: {len(result.failures)} fit(s) failed (also in "
                   f"{StudyFolder(output).failures}):", err=True)
        for name, err in sorted(result.failures.items()):
            click.echo(f"  {name}: {err}", err=True)
        sys.exit(1)


class _Progress:
    """The study's progress on stderr: a bar on a terminal, else one line per finished fit."""

    def __init__(self, output: Path) -> None:
        self.output = output
        self.bar = None
        self.t0 = time.perf_counter()
        self.n_done = 0
        self.n_total = 0

    def start(self, n_pending: int, n_skipped: int) -> None:
        self.n_total = n_pending
        if n_skipped:
            click.echo(f"{n_skipped} hand-approach fits already done in {self.output} "
                       f"(--force redoes them)", err=True)
        if sys.stderr.isatty() and n_pending:
            from tqdm import tqdm

            self.bar = tqdm(total=n_pending, unit="fit", file=sys.stderr, dynamic_ncols=True)

    def done(self, name: str, outcome: TaskOutcome) -> None:
        self.n_done += 1
        status = "ok" if outcome.ok else "FAILED"
        if self.bar is not None:
            self.bar.set_postfix_str(f"{name} {status}")
            self.bar.update(1)
        else:
            rate = self.n_done / max(time.perf_counter() - self.t0, 1e-9)
            left = (self.n_total - self.n_done) / rate if rate > 0 else 0.0
            click.echo(f"[{self.n_done}/{self.n_total}] {name} {status} "
                       f"({rate:.2f} fits/s, {left:.0f} s left)", err=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
