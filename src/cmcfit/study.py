"""Cohort studies: every hand of a manifest fitted with every approach, and its tables.

:func:`run_study` turns a :class:`~cmcfit.io.manifest.Manifest` into one task per hand and
approach, runs the tasks through a ``concurrent.futures`` executor — a process pool on one
machine, or a Dask cluster's executor — and writes each finished model atomically as it arrives
(``models/<subject>_<side>_<method>.json``); the approaches of one hand run as one job, which
reads the hand's files once. A model file carries a fingerprint of what produced
it — the content of the trial files, the marker map, the approach, the weights and search options,
the seed and the cmcfit version — so a study that is stopped and started again skips what is
done and refits what changed; ``force`` redoes it. A hand that fails is recorded with its error
and the others go on.

Before any fit runs, every trial file is checked and every output path too
(:func:`cmcfit.outputs.check_outputs`); the output folder is locked (``.cmcfit-study.lock``
holds the pid) so that a second study on it is refused while one runs, and a lock left by a
process that died is taken over. Pool workers end when the study's process dies, even by
``kill -9``.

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
import uuid
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cmcfit.errors import CmcfitError, InputError
from cmcfit.executors import open_executor
from cmcfit.io import atomic_write_bytes
from cmcfit.io._common import check_input_file
from cmcfit.io.manifest import Manifest
from cmcfit.io.markermap import MarkerMap
from cmcfit.io.results import write_json
from cmcfit.io.tables import write_table
from cmcfit.model import SCHEMA, FitResult
from cmcfit.names import Method, SearchKind, Side
from cmcfit.options import Admissible, SearchOptions, Weights, changed_fields
from cmcfit.results import STUDY_SCHEMA, QualityThresholds, StudyRecord
from cmcfit.studyfolder import HANDS_TABLE, TABLES, StudyFolder
from cmcfit.tables import PAPER, TABLE_BUILDERS, VERDICT_NOTE, hand_rows, methods_present

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.fitting.spec import FitSpec

__all__ = [
    "LOCK_NAME",
    "StudyResult",
    "Task",
    "TaskOutcome",
    "build_tables",
    "content_hash",
    "run_hand",
    "run_study",
    "run_task",
    "study_lock",
    "task_seed",
    "tasks_of",
    "warm_kernels",
]

log = logging.getLogger(__name__)

#: The lock file of an output folder while a study runs on it (it holds the pid).
LOCK_NAME = ".cmcfit-study.lock"

_HASHES: dict[tuple, str] = {}


def content_hash(path: str | os.PathLike) -> str:
    """SHA-256 of a file's content (hex); ``"missing"`` if it cannot be read.

    Cached per process by (path, size, modification time, inode).
    """
    try:
        st = os.stat(path)
    except OSError:
        return "missing"
    key = (os.path.realpath(path), st.st_size, st.st_mtime_ns, st.st_ino)
    if key not in _HASHES:
        h = hashlib.sha256()
        try:
            with open(path, "rb") as handle:
                for chunk in iter(lambda: handle.read(1 << 20), b""):
                    h.update(chunk)
        except OSError:
            return "missing"
        _HASHES[key] = h.hexdigest()
    return _HASHES[key]


def _version() -> str:
    from cmcfit import __version__

    return str(__version__)


@dataclass(frozen=True)
class Task:
    """One hand fitted with one approach (picklable; runs in any worker).

    Attributes
    ----------
    subject : str
    side : {"right", "left"}
    method : str
    trials : tuple of str
        The repetitions' files.
    marker_map : MarkerMap
    weights : Weights
    search : {"global", "paper"}
    seed : int
    admissible : Admissible
    quality : QualityThresholds
    """

    subject: str
    side: Side
    method: Method
    trials: tuple[str, ...]
    marker_map: MarkerMap
    weights: Weights
    search: SearchKind
    seed: int
    admissible: Admissible = field(default_factory=Admissible)
    quality: QualityThresholds = field(default_factory=QualityThresholds)

    @property
    def name(self) -> str:
        return f"{self.subject}_{self.side}_{self.method}"

    @property
    def hand(self) -> str:
        """``<subject>_<side>``."""
        return f"{self.subject}_{self.side}"

    @property
    def options(self) -> SearchOptions:
        """The search options that run (with the admissible set)."""
        return SearchOptions(kind=self.search, admissible=self.admissible)

    @property
    def spec(self) -> FitSpec:
        """The spec the task's fit runs by (:class:`cmcfit.fitting.spec.FitSpec`; the
        reference is the protocol file's)."""
        from cmcfit.fitting.spec import FitSpec

        return FitSpec.build(method=self.method, weights=self.weights, options=self.options,
                             seed=self.seed, thresholds=self.quality)

    def fingerprint(self) -> str:
        """What the result depends on: the trials' names and content (SHA-256), the map, the
        approach, the weights, the search options, the seed, the schema and cmcfit's version
        (the weights and thresholds by the values that differ from the defaults)."""
        key = json.dumps({
            "trials": [Path(t).name for t in self.trials],
            "content": [content_hash(t) for t in self.trials],
            "map": self.marker_map.labels, "method": self.method,
            "weights": changed_fields(self.weights), "search": self.options.to_dict(),
            "seed": self.seed, "schema": SCHEMA, "version": _version(),
            "quality": changed_fields(self.quality),
        }, sort_keys=True)
        return hashlib.sha256(key.encode()).hexdigest()[:16]


def task_seed(base_seed: int, subject: str, side: str, method: str) -> int:
    """Seed of one hand and approach: a function of these four values only."""
    h = zlib.crc32(f"{subject}\x00{side}\x00{method}".encode())
    return int(np.random.SeedSequence([int(base_seed), h]).generate_state(1)[0])


def tasks_of(manifest: Manifest) -> list[Task]:
    """The tasks of a manifest, hands in manifest order, approaches in manifest order."""
    return [Task(subject=h.subject, side=h.side, method=m, trials=tuple(str(t) for t in h.trials),
                 marker_map=h.marker_map, weights=manifest.weights, search=manifest.search,
                 seed=task_seed(manifest.seed, h.subject, h.side, m),
                 admissible=manifest.admissible, quality=manifest.quality)
            for h in manifest.hands for m in manifest.methods]


@dataclass(frozen=True)
class TaskOutcome:
    """What one task gave: the fit with its study record, or the one-line error of a user
    error.

    Attributes
    ----------
    task : str
        The task's name (``<subject>_<side>_<method>``).
    result : FitResult or None
        The fit (with :attr:`~cmcfit.model.FitResult.study`, without the evaluation), when it
        succeeded: what the model file holds.
    error : str or None
        Why it failed, otherwise.
    """

    task: str
    result: FitResult | None = None
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.result is not None


def run_task(task: Task, trials: list | None = None) -> TaskOutcome:
    """Fit one task: a :class:`TaskOutcome` with the model file's dictionary, or the error.

    ``trials`` are the task's trials already read (:class:`~cmcfit.io.Trial`), to share the
    reading between the approaches of one hand. User errors (bad files, degenerate motion) are
    caught and returned; anything else is a bug and propagates.
    """
    from cmcfit.api import fit_hand

    t0 = time.perf_counter()
    try:
        result = fit_hand(trials or list(task.trials), side=task.side,
                          marker_map=task.marker_map, spec=task.spec)
    except CmcfitError as exc:
        return TaskOutcome(task=task.name, error=str(exc))
    record = StudyRecord(subject=task.subject, trials=tuple(Path(t).name for t in task.trials),
                         fingerprint=task.fingerprint(), seed=task.seed,
                         wall_s=time.perf_counter() - t0, pid=os.getpid(),
                         cmcfit_version=_version(), search_options=task.options)
    return TaskOutcome(task=task.name, result=replace(result, study=record, evaluation=None))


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
    return StudyFolder(outdir).model_named(task.name)


def read_json_dict(path: Path) -> dict | None:
    """A JSON object written by an earlier run, or None if it is missing or unreadable (a
    result to recompute, not an error)."""
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _done_model(path: Path, task: Task) -> dict | None:
    """The model file of a finished task, or None if it is missing, unreadable or stale."""
    data = read_json_dict(path)
    if data is not None and data.get("study", {}).get("fingerprint") == task.fingerprint():
        return data
    return None


def _lock_pid(path: Path) -> int | None:
    try:
        return int(path.read_text(encoding="utf-8").split()[0])
    except (OSError, ValueError, IndexError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


@contextmanager
def study_lock(outdir: str | os.PathLike) -> Iterator[Path]:
    """Hold the lock of a study output folder (``.cmcfit-study.lock`` with the pid).

    Raises
    ------
    InputError
        If a live process holds it (a study is running on the folder). A lock whose process is
        dead is taken over, with a warning.
    """
    out = Path(outdir)
    path = out / LOCK_NAME
    me = os.getpid()
    tmp = out / f".{LOCK_NAME}.{uuid.uuid4().hex[:12]}.tmp"
    try:
        tmp.write_text(f"{me}\n", encoding="utf-8")
    except OSError as exc:
        raise InputError(out, f"cannot write the study lock ({exc.strerror or exc})") from None
    try:
        for _ in range(3):
            try:
                os.link(tmp, path)  # atomic: fails if the lock exists; complete when seen
                break
            except FileExistsError:
                pid = _lock_pid(path)
                if pid is not None and pid != me and _alive(pid):
                    raise InputError(out, f"another cmcfit study (pid {pid}) is running on this "
                                          f"folder; wait for it to end (or remove {path} if "
                                          "no study runs)") from None
                log.warning("%s: taking over the lock of pid %s, which is no longer running",
                            out, pid)
                path.unlink(missing_ok=True)
        else:
            raise InputError(out, f"cannot take the study lock {path}")
    finally:
        tmp.unlink(missing_ok=True)
    try:
        yield path
    finally:
        if _lock_pid(path) == me:
            path.unlink(missing_ok=True)


def check_trials(manifest: Manifest) -> None:
    """Every trial file of a manifest exists and is a non-empty file, before any fit runs."""
    problems = []
    for h in manifest.hands:
        for t in h.trials:
            try:
                check_input_file(t)
            except InputError as exc:
                problems.append(f"{h.subject} {h.side}: {exc}")
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise InputError(manifest.path, f"trial file problem before any fit: {problems[0]}{more}")


def _check_study_outputs(manifest: Manifest, out: Path, *, replace: bool = False) -> None:
    from cmcfit.outputs import Output, check_outputs

    folder = StudyFolder(out)
    outs = [Output(out, "the output folder", folder=True, kind="study"),
            Output(folder.models, "models/ in the output folder", folder=True)]
    outs += [Output(p, f"{p.name} in the output folder", make_parent=True, within=True)
             for p in folder.files()]
    outs += [Output(_model_path(out, t), f"models/{t.name}.json in the output folder",
                    make_parent=True, within=True) for t in tasks_of(manifest)]
    inputs: list[Path] = [manifest.path, *(Path(t) for h in manifest.hands for t in h.trials)]
    inputs += [Path(str(h.marker_map.source)) for h in manifest.hands
               if h.marker_map.source and Path(str(h.marker_map.source)).is_file()]
    check_outputs(outs, inputs, force=replace)


def warm_kernels() -> None:
    """Compile the kernels here when their cache is cold, before any worker gets a fit.

    Called before the first fit is submitted. The workers of a pool that the study opens start
    at its first job, after this, and inherit the compiled kernels; workers that started before
    (the demo's, which simulated the cohort) or elsewhere (a Dask cluster's on this machine or
    sharing the cache folder) find the cache warm and load them. So N workers do not compile N
    times. On a warm cache it only checks the warm marker. A cluster's workers on other
    machines with a cache of their own still compile on their first fit (``cmcfit warmup`` in
    the worker's image avoids it).
    """
    from cmcfit.fitting import kernels

    kernels.ensure_compiled()


def run_study(
    manifest: Manifest,
    outdir: str | os.PathLike,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    force: bool = False,
    replace: bool = False,
    on_done: Callable[[str, TaskOutcome], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
    executor: cf.Executor | None = None,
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
    replace : bool
        Write into an existing ``outdir`` that holds files but not a study of cmcfit's
        (refused otherwise; ``cmcfit study --force`` gives both).
    on_done : callable, optional
        Called as ``on_done(task_name, outcome)`` as each task finishes (for progress).
    on_start : callable, optional
        Called as ``on_start(n_pending, n_skipped)`` before the tasks are submitted.
    executor : concurrent.futures.Executor, optional
        An open executor to run the fits on (:func:`cmcfit.executors.open_executor`; the demo
        passes the same one to the report); ``workers`` and ``scheduler`` are then ignored,
        and the executor is left open.

    Returns
    -------
    StudyResult

    Raises
    ------
    InputError
        Before any fit runs: if a trial file is missing (or empty, or not a file), an output
        path cannot be written or is an input, or another study is running on ``outdir``.

    Notes
    -----
    When the kernel cache is cold, the kernels are compiled here, once, before the first fit is
    submitted (:func:`warm_kernels`), not by every worker on its own.
    """
    t0 = time.perf_counter()
    out = Path(outdir)
    check_trials(manifest)
    _check_study_outputs(manifest, out, replace=replace)
    try:
        StudyFolder(out).models.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(out, f"cannot create the output folder ({exc.strerror or exc})") \
            from None
    with study_lock(out):
        return _run_locked(manifest, out, t0, workers=workers, scheduler=scheduler,
                           force=force, on_done=on_done, on_start=on_start, executor=executor)


def _run_locked(
    manifest: Manifest,
    out: Path,
    t0: float,
    *,
    workers: int | None,
    scheduler: str | None,
    force: bool,
    on_done: Callable[[str, TaskOutcome], None] | None,
    on_start: Callable[[int, int], None] | None,
    executor: cf.Executor | None = None,
) -> StudyResult:
    result = StudyResult(outdir=out)
    folder = StudyFolder(out)
    for stale in folder.models.glob(".*.tmp"):  # a write cut short by a kill
        stale.unlink(missing_ok=True)
    write_json(folder.spec, {
        "schema": STUDY_SCHEMA,
        "cmcfit_version": _version(),
        "manifest": str(manifest.path.resolve()),
        "methods": list(manifest.methods),
        "weights": changed_fields(manifest.weights),
        "search": manifest.search,
        "seed": manifest.seed,
        "admissible": changed_fields(manifest.admissible),
        "quality": changed_fields(manifest.quality),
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
        warm_kernels()
        with (nullcontext(executor) if executor is not None
              else open_executor(workers, scheduler)) as ex:
            futures = {ex.submit(run_hand, tuple(ts)): ts for ts in jobs.values()}
            for fut in cf.as_completed(futures):
                for task, outcome in zip(futures[fut], fut.result()):
                    if outcome.result is not None:
                        write_json(_model_path(out, task), outcome.result.to_dict())
                        result.fitted.append(task.name)
                    else:
                        result.failures[task.name] = str(outcome.error)
                        log.warning("%s failed: %s", task.name, outcome.error)
                    if on_done is not None:
                        on_done(task.name, outcome)
    failures_path = folder.failures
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
    spec_path = StudyFolder(out).spec
    spec = read_json(spec_path)
    spec["verdicts"] = {
        f"{m.study.subject}_{m.model.side}_{m.model.method}": {
            "verdict": m.quality.verdict if m.quality is not None else "none",
            "reasons": list(m.quality.codes) if m.quality is not None else []}
        for m in models if m.study is not None}
    spec["verdict_counts"] = verdict_counts(hand_rows(models), list(manifest.methods))
    write_json(spec_path, spec)


def build_tables(manifest: Manifest, outdir: str | os.PathLike) -> dict[str, Path]:
    """Write ``hands.csv`` and Tables II–IV and the summary (CSV and Markdown) from the models.

    Returns
    -------
    dict
        Table name → CSV path.
    """
    folder = StudyFolder(outdir)
    rows = hand_rows(_load_models(manifest, folder.root))
    paths: dict[str, Path] = {}
    if not rows:
        return paths
    methods = methods_present(manifest.methods, rows)
    paths[HANDS_TABLE] = write_table(folder.table(HANDS_TABLE), [r.to_dict() for r in rows],
                                     markdown=False)
    notes = ["", VERDICT_NOTE, "", "Published (Chang & Pollard 2008, 48 hands):", ""]
    notes += [f"- {k}: {v}" for k, v in PAPER.items()]
    for stem, title in TABLES.items():
        paths[stem] = write_table(folder.table(stem), TABLE_BUILDERS[stem](rows, methods),
                                  title=title,
                                  notes="\n".join(notes) if stem == "summary" else None)
    return paths
