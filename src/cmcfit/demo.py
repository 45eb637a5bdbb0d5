"""The demo: a phantom cohort simulated, fitted with every approach, reported, compared with
its truth (``cmcfit demo``).

:func:`run_demo` does the work and tells what it is doing through a callback, so that the
command line only prints.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from cmcfit.options import DemoOptions, PhantomOptions
from cmcfit.summary import count, study_verdict_lines, truth_lines

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.study import TaskOutcome

__all__ = ["DemoResult", "run_demo"]


@dataclass(frozen=True)
class DemoResult:
    """What a demo run wrote and how it went.

    Attributes
    ----------
    phantom, study : Path
        Folders of the phantom (trials, truth.json, study.toml) and of the study (models,
        tables, report).
    page : Path
        The report page.
    n_failed : int
        Hand-approach fits that failed.
    elapsed_s : float
        Wall time, s.
    """

    phantom: Path
    study: Path
    page: Path
    n_failed: int
    elapsed_s: float


def run_demo(
    outdir: str | os.PathLike,
    *,
    hands: int = DemoOptions.hands,
    samples: int = PhantomOptions.n_samples,
    seed: int = 0,
    workers: int | None = None,
    figures: bool = True,
    say: Callable[[str, bool], None] | None = None,
    replace: bool = False,
) -> DemoResult:
    """Simulate ``hands`` phantom hands, fit them with every approach, write the report.

    Parameters
    ----------
    outdir : path-like
        The phantom goes to ``outdir/phantom``, the study to ``outdir/study``; a second run
        reuses the fits already done.
    hands : int
        Hands to simulate, two per subject (even).
    samples : int
        Samples per repetition.
    seed : int
    workers : int, optional
        Processes (default: all cores): one pool simulates the hands, fits them and gathers
        and draws each hand's part of the report.
    figures : bool
        Also write the static figures.
    say : callable, optional
        ``say(line, is_progress)`` for each line of progress (``is_progress`` True) and of the
        final summary.
    replace : bool
        Write the study into ``outdir/study`` even if it holds files but no study of cmcfit's
        (``cmcfit demo --force``).

    Returns
    -------
    DemoResult
    """
    from cmcfit.executors import open_executor
    from cmcfit.io.manifest import read_manifest
    from cmcfit.report import write_study_report
    from cmcfit.simulate import PhantomOptions, simulate_cohort
    from cmcfit.study import run_study

    def tell(line: str, progress: bool = False) -> None:
        if say is not None:
            say(line, progress)

    if hands < 2 or hands % 2:
        raise ValueError(f"each subject has two hands: expected an even number, got {hands}")
    t0 = time.perf_counter()
    root = Path(outdir)
    phantom, out = root / "phantom", root / "study"
    n_subjects = hands // 2
    # one pool for every step: the simulation, the fits, the report's per-hand work (a cold
    # kernel cache is compiled once, by this process, before the first fit)
    with open_executor(workers) as pool:
        tell(f"Simulating {hands} hands ({count(n_subjects, 'subject')}, two repetitions of "
             f"the calibration movement each, {samples} samples) in {phantom} ...")
        truth = simulate_cohort(phantom, n_subjects=n_subjects,
                                options=PhantomOptions(n_samples=samples), seed=seed,
                                executor=pool)
        manifest = read_manifest(phantom / "study.toml")
        counts: dict[str, int] = {}
        n_methods = len(manifest.methods)

        def on_start(n_pending: int, n_skipped: int) -> None:
            done = f" ({n_skipped} fits already done)" if n_skipped else ""
            tell(f"Fitting them with {', '.join(manifest.methods)} on "
                 f"{workers or os.cpu_count() or 1} worker(s){done} ...")

        def on_done(name: str, outcome: TaskOutcome) -> None:
            key = name.rsplit("_", 1)[0]
            counts[key] = counts.get(key, 0) + 1
            if not outcome.ok:
                tell(f"  {name} FAILED: {outcome.error}", True)
            if counts[key] == n_methods:
                tell(f"  [{len([k for k, v in counts.items() if v == n_methods])}/{hands}] "
                     f"{key} ({time.perf_counter() - t0:.0f} s)", True)

        result = run_study(manifest, out, on_start=on_start, on_done=on_done, executor=pool,
                           replace=replace)
        tell(f"Study: {len(result.fitted)} fits, {len(result.skipped)} reused, "
             f"{len(result.failures)} failed, in {result.elapsed_s:.1f} s")
        tell("Writing the report ...")
        files = write_study_report(out, figures=figures, executor=pool)
    tell("")
    for line in truth_lines(out, truth, manifest.methods):
        tell(line)
    tell("")
    for line in study_verdict_lines(out, manifest.methods):
        tell(line)
    tell("")
    tell(f"Tables (CSV, Markdown) and models are in {out}/; the phantom's trials and "
         f"truth.json in {phantom}/.")
    mb = 1e6
    tell(f"Report: {files.page}  ({files.page_bytes / mb:.1f} MB + "
         f"{files.plotly_js.stat().st_size / mb:.1f} MB plotly.js; {len(files.figures)} figures "
         f"in {files.page.parent / 'figures'})")
    elapsed = time.perf_counter() - t0
    tell(f"Done in {elapsed:.1f} s. Open the report in a browser (it works offline).")
    return DemoResult(phantom=phantom, study=out, page=files.page,
                      n_failed=len(result.failures), elapsed_s=elapsed)
