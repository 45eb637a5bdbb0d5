"""Cohort studies: every hand of a manifest fitted with every approach, and its tables.

:func:`run_study` turns a :class:`~cmcfit.io.manifest.Manifest` into one task per hand and
approach, runs the tasks through a ``concurrent.futures`` executor — a process pool on one
machine, or a Dask cluster's executor — and writes each finished model atomically as it arrives
(``models/<subject>_<side>_<method>.json``); the approaches of one hand run as one job, which
reads the hand's files once. A model file carries a fingerprint of what produced
it, so a study that is stopped and started again skips what is done; ``force`` redoes it. A hand
that fails is recorded with its error and the others go on.

Seeds are derived from the manifest's seed, the subject, the side and the approach alone, so the
results are the same for one worker, many workers or a cluster. The tables are built from the
model files, in manifest order (:func:`build_tables`, with the rows and tables of
:mod:`cmcfit.tables`).
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import logging
import os
import time
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from cmcfit.errors import CmcfitError, InputError
from cmcfit.io import atomic_write_bytes
from cmcfit.io.manifest import Manifest
from cmcfit.io.markermap import MarkerMap
from cmcfit.io.results import write_json
from cmcfit.io.tables import write_table
from cmcfit.model import SCHEMA, FitResult
from cmcfit.names import Method, SearchKind, Side
from cmcfit.results import StudyRecord
from cmcfit.tables import (
    PAPER,
    hand_rows,
    methods_present,
    summary_rows,
    table2_axes,
    table3_rom,
    table4_repeatability,
)

__all__ = [
    "StudyResult",
    "Task",
    "TaskOutcome",
    "build_tables",
    "run_hand",
    "run_study",
    "run_task",
    "task_seed",
    "tasks_of",
]

log = logging.getLogger(__name__)

@dataclass(frozen=True)
class Task:
    """One hand fitted with one approach (picklable; runs in any worker)."""

    subject: str
    side: Side
    method: Method
    trials: tuple[str, ...]
    marker_map: MarkerMap
    weights: dict
    search: SearchKind
    seed: int
    admissible: dict = field(default_factory=dict)
    quality: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return f"{self.subject}_{self.side}_{self.method}"

    def fingerprint(self) -> str:
        """What the result depends on: inputs (names, sizes), approach, weights, search, seed."""
        sizes = []
        for t in self.trials:
            try:
                sizes.append(os.path.getsize(t))
            except OSError:
                sizes.append(-1)
        key = json.dumps({
            "trials": [Path(t).name for t in self.trials], "sizes": sizes,
            "map": self.marker_map.labels, "method": self.method, "weights": self.weights,
            "search": self.search, "seed": self.seed, "schema": SCHEMA,
            "admissible": self.admissible, "quality": self.quality,
        }, sort_keys=True)
        return hashlib.sha256(key.encode()).hexdigest()[:16]


def task_seed(base_seed: int, subject: str, side: str, method: str) -> int:
    """Seed of one hand and approach: a function of these four values only."""
    h = zlib.crc32(f"{subject}\x00{side}\x00{method}".encode())
    return int(np.random.SeedSequence([int(base_seed), h]).generate_state(1)[0])


def tasks_of(manifest: Manifest) -> list[Task]:
    """The tasks of a manifest, hands in manifest order, approaches in manifest order."""
    return [Task(subject=h.subject, side=h.side, method=m, trials=tuple(str(t) for t in h.trials),
                 marker_map=h.marker_map, weights=dict(manifest.weights), search=manifest.search,
                 seed=task_seed(manifest.seed, h.subject, h.side, m),
                 admissible=dict(manifest.admissible), quality=dict(manifest.quality))
            for h in manifest.hands for m in manifest.methods]


@dataclass(frozen=True)
class TaskOutcome:
    """What one task gave: the model file's dictionary, or the one-line error of a user error.

    Attributes
    ----------
    task : str
        The task's name (``<subject>_<side>_<method>``).
    model : dict or None
        ``FitResult.to_dict()`` with the study record, when the fit succeeded.
    error : str or None
        Why it failed, otherwise.
    """

    task: str
    model: dict | None = None
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.model is not None


def run_task(task: Task, trials: list | None = None) -> TaskOutcome:
    """Fit one task: a :class:`TaskOutcome` with the model file's dictionary, or the error.

    ``trials`` are the task's trials already read (:class:`~cmcfit.io.Trial`), to share the
    reading between the approaches of one hand. User errors (bad files, degenerate motion) are
    caught and returned; anything else is a bug and propagates.
    """
    from cmcfit.api import fit_hand
    from cmcfit.fitting.costs import Admissible, Weights
    from cmcfit.fitting.quality import QualityThresholds
    from cmcfit.fitting.search import SearchOptions

    t0 = time.perf_counter()
    try:
        result = fit_hand(trials or list(task.trials), side=task.side,
                          marker_map=task.marker_map, weights=Weights(**task.weights),
                          options=SearchOptions(kind=task.search,
                                                admissible=Admissible(**task.admissible)),
                          seed=task.seed, method=task.method,
                          thresholds=QualityThresholds.from_dict(task.quality))
    except CmcfitError as exc:
        return TaskOutcome(task=task.name, error=str(exc))
    record = StudyRecord(subject=task.subject, trials=tuple(Path(t).name for t in task.trials),
                         fingerprint=task.fingerprint(), seed=task.seed,
                         wall_s=time.perf_counter() - t0, pid=os.getpid())
    model = replace(result, study=record, evaluation=None).to_dict()
    return TaskOutcome(task=task.name, model=model)


def run_hand(tasks: tuple[Task, ...]) -> list[TaskOutcome]:
    """The tasks of one hand (same trials), reading its files once; one outcome per task."""
    from cmcfit.io import read_trial

    try:
        trials = [read_trial(t) for t in tasks[0].trials]
    except CmcfitError as exc:
        return [TaskOutcome(task=t.name, error=str(exc)) for t in tasks]
    return [run_task(t, trials) for t in tasks]


@dataclass
class StudyResult:
    """What a study run did."""

    outdir: Path
    fitted: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failures: dict[str, str] = field(default_factory=dict)
    tables: dict[str, Path] = field(default_factory=dict)
    elapsed_s: float = 0.0


def _model_path(outdir: Path, task: Task) -> Path:
    return outdir / "models" / f"{task.name}.json"


def _done_model(path: Path, task: Task) -> dict | None:
    """The model file of a finished task, or None if it is missing, unreadable or stale."""
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if isinstance(data, dict) and data.get("study", {}).get("fingerprint") == task.fingerprint():
        return data
    return None


@contextmanager
def _executor(workers: int | None, scheduler: str | None) -> Iterator[cf.Executor]:
    if scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise InputError(None, "--scheduler needs dask.distributed: pip install "
                                   "'cmcfit[cluster]'") from None
        try:
            client = Client(scheduler, timeout="10s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise InputError(scheduler, f"cannot reach the Dask scheduler ({exc})") from None
        try:
            yield client.get_executor(pure=False)
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    # the platform's default start method (fork on Linux): "spawn" would need every caller's
    # script to guard its main module
    with cf.ProcessPoolExecutor(max_workers=n) as ex:
        try:
            yield ex
        except BaseException:
            ex.shutdown(wait=False, cancel_futures=True)
            raise


def run_study(
    manifest: Manifest,
    outdir: str | os.PathLike,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    force: bool = False,
    on_done: Callable[[str, TaskOutcome], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
) -> StudyResult:
    """Fit every hand of a manifest with every approach and write the tables.

    Parameters
    ----------
    manifest : Manifest
    outdir : path-like
        Output folder (created): ``models/``, ``hands.csv``, the tables, ``failures.json``,
        and ``study.json`` (what the study was: the manifest, methods and each hand's trials and
        marker map, for the report).
    workers : int, optional
        Processes of the local pool (default: all cores). Ignored with ``scheduler``.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:port``); needs ``cmcfit[cluster]``.
    force : bool
        Refit hands whose model files are already there.
    on_done : callable, optional
        Called as ``on_done(task_name, outcome)`` as each task finishes (for progress).
    on_start : callable, optional
        Called as ``on_start(n_pending, n_skipped)`` before the tasks are submitted.

    Returns
    -------
    StudyResult
    """
    t0 = time.perf_counter()
    out = Path(outdir)
    (out / "models").mkdir(parents=True, exist_ok=True)
    result = StudyResult(outdir=out)
    for stale in (out / "models").glob(".*.tmp"):  # a write cut short by a kill
        stale.unlink(missing_ok=True)
    write_json(out / "study.json", {
        "schema": "cmcfit.study/1",
        "manifest": str(manifest.path.resolve()),
        "methods": list(manifest.methods),
        "weights": manifest.weights,
        "search": manifest.search,
        "seed": manifest.seed,
        "admissible": manifest.admissible,
        "quality": manifest.quality,
        "hands": [{"subject": h.subject, "side": h.side,
                   "trials": [str(t) for t in h.trials], "map": h.marker_map.labels}
                  for h in manifest.hands],
    })
    tasks = tasks_of(manifest)
    pending = []
    for t in tasks:
        if not force and _done_model(_model_path(out, t), t) is not None:
            result.skipped.append(t.name)
        else:
            pending.append(t)
    if on_start is not None:
        on_start(len(pending), len(result.skipped))
    log.info("study %s: %d tasks, %d already done", manifest.path, len(tasks),
             len(result.skipped))
    if pending:
        # one job per hand: its files are read once for all its approaches
        jobs: dict[tuple[str, str], list[Task]] = {}
        for t in pending:
            jobs.setdefault((t.subject, t.side), []).append(t)
        with _executor(workers, scheduler) as ex:
            futures = {ex.submit(run_hand, tuple(ts)): ts for ts in jobs.values()}
            for fut in cf.as_completed(futures):
                for task, outcome in zip(futures[fut], fut.result()):
                    if outcome.model is not None:
                        write_json(_model_path(out, task), outcome.model)
                        result.fitted.append(task.name)
                    else:
                        result.failures[task.name] = str(outcome.error)
                        log.warning("%s failed: %s", task.name, outcome.error)
                    if on_done is not None:
                        on_done(task.name, outcome)
    failures_path = out / "failures.json"
    if result.failures:
        atomic_write_bytes(failures_path, (json.dumps(result.failures, indent=2, sort_keys=True)
                                           + "\n").encode("utf-8"))
    elif failures_path.exists():
        failures_path.unlink()
    result.tables = build_tables(manifest, out)
    _record_verdicts(out, manifest)
    result.elapsed_s = time.perf_counter() - t0
    return result


# ------------------------------------------------------------------------------------- tables


def _load_models(manifest: Manifest, out: Path) -> list[FitResult]:
    models = []
    for t in tasks_of(manifest):
        path = _model_path(out, t)
        data = _done_model(path, t)
        if data is not None:
            models.append(FitResult.from_dict(data, source=str(path)))
    return models


def _record_verdicts(out: Path, manifest: Manifest) -> None:
    """Add each model's verdict and the counts per approach to ``study.json`` (for the report
    and scripts): ``verdicts`` (task name → verdict, reason codes) and ``verdict_counts``."""
    from cmcfit.io.results import read_json
    from cmcfit.tables import verdict_counts

    models = _load_models(manifest, out)
    spec = read_json(out / "study.json")
    spec["verdicts"] = {
        f"{m.study.subject}_{m.model.side}_{m.model.method}": {
            "verdict": m.quality.verdict if m.quality is not None else "none",
            "reasons": list(m.quality.codes) if m.quality is not None else []}
        for m in models if m.study is not None}
    spec["verdict_counts"] = verdict_counts(hand_rows(models), list(manifest.methods))
    write_json(out / "study.json", spec)


def build_tables(manifest: Manifest, outdir: str | os.PathLike) -> dict[str, Path]:
    """Write ``hands.csv`` and Tables II–IV and the summary (CSV and Markdown) from the models.

    Returns
    -------
    dict
        Table name → CSV path.
    """
    out = Path(outdir)
    rows = hand_rows(_load_models(manifest, out))
    paths: dict[str, Path] = {}
    if not rows:
        return paths
    methods = methods_present(manifest.methods, rows)
    paths["hands"] = write_table(out / "hands", rows, markdown=False)
    paths["table2_axes"] = write_table(
        out / "table2_axes", table2_axes(rows, methods),
        title="Table II: axis directions (spherical means, deviations of the hands)")
    paths["table3_rom"] = write_table(out / "table3_rom", table3_rom(rows, methods),
                                      title="Table III: range of motion, degrees")
    paths["table4_repeatability"] = write_table(
        out / "table4_repeatability", table4_repeatability(rows, methods),
        title="Table IV: repeatability between the two repetitions")
    from cmcfit.tables import VERDICT_NOTE

    notes = ["", VERDICT_NOTE, "", "Published (Chang & Pollard 2008, 48 hands):", ""]
    notes += [f"- {k}: {v}" for k, v in PAPER.items()]
    paths["summary"] = write_table(out / "summary", summary_rows(rows, methods),
                                   title="Summary per approach", notes="\n".join(notes))
    return paths
