"""Sensitivity of a cohort's fits to the anatomy cost's weights (docs/sensitivity.md).

The weights (σ2 deg, µd mm, σd mm) are drawn by a seeded Latin hypercube
(:class:`scipy.stats.qmc.LatinHypercube`) from settable ranges, and every hand of a study
manifest is refitted with the anatomy approach for every draw. Each hand is first fitted at the
manifest's weights (the nominal fit, ``nominal/<subject>_<side>.json``); a draw's refit then
polishes, on each repetition, every distinct optimum the nominal search found, with the draw's
weights (``start="warm"``), or runs the whole search again with the nominal fit's seeds
(``start="cold"``, what :func:`cmcfit.api.fit_hand` would give at those weights).
Cross-validation picks a repetition's answer as the fit does, and the reported numbers are
computed on both repetitions together.

Every (hand, draw) result is written atomically as it finishes
(``draws/<subject>_<side>/<draw>.json``) with a fingerprint of what produced it (the nominal
study task's fingerprint — trial contents, map, search, seed, version — plus the draw's weights
and the start), so a rerun skips what is done and refits what changed. The work runs on the
study's executor (a process pool, or a Dask scheduler) in fixed chunks of draws, and every
number depends only on the manifest, the ranges, the seed and the start: the same for any
number of workers.

Outputs (:func:`write_outputs`): ``sensitivity.csv`` (every refit), ``correlations.csv/.md``
(Spearman rank correlation of each output with each weight, over all hands and draws),
``breaks.csv`` (the refits that break the anatomical ordering: AA RoM > FE RoM, PS RoM > AA RoM,
or d < 0), ``summary.md`` and, with figures, ``report/sensitivity_pdp.png``.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from cmcfit.errors import CmcfitError, InputError
from cmcfit.executors import cpu_time_s
from cmcfit.names import SENSITIVITY_METHODS
from cmcfit.options import WEIGHT_FIELDS, Ranges, SensitivityOptions, changed_fields

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.names import Method

__all__ = [
    "OUTPUTS",
    "WEIGHTS",
    "Ranges",
    "SensitivityResult",
    "draw_weights",
    "ordering_breaks",
    "run_sensitivity",
    "spearman_table",
    "write_outputs",
]

log = logging.getLogger(__name__)

#: Draws per executor task (fixed, so the chunks do not depend on the worker count).
CHUNK = 20
#: The weights drawn, in the order of the hypercube's columns (:class:`Weights`' fields).
WEIGHTS = WEIGHT_FIELDS
#: The outputs correlated with the weights (columns of ``sensitivity.csv``).
OUTPUTS = ("fe_from_nominal_deg", "aa_from_nominal_deg", "d_mm", "skew_deg", "rom_fe_deg",
           "rom_aa_deg", "rom_ps_deg", "cost_total")
#: The default ranges of the weights.
RANGES = Ranges()
#: The anatomical orderings a refit may break (name → description).
BREAKS = {"aa_gt_fe": "AA RoM > FE RoM", "ps_gt_aa": "PS RoM > AA RoM", "d_negative": "d < 0"}


def draw_weights(n: int, ranges: Ranges = RANGES, seed: int = 0) -> np.ndarray:
    """Latin hypercube draws of the weights.

    Parameters
    ----------
    n : int
        Draws (>= 1).
    ranges : Ranges
    seed : int

    Returns
    -------
    ndarray, shape (n, 3)
        Columns σ2 (deg), µd (mm), σd (mm) (:data:`WEIGHTS`).

    Examples
    --------
    >>> w = draw_weights(4, seed=1)
    >>> w.shape, bool(np.all((w[:, 0] >= 2) & (w[:, 0] <= 10)))
    ((4, 3), True)
    """
    from scipy.stats import qmc

    if n < 1:
        raise ValueError(f"Expected `n` >= 1 draws, got {n}")
    unit = qmc.LatinHypercube(d=3, seed=np.random.default_rng(int(seed))).random(int(n))
    lo = np.array([getattr(ranges, k)[0] for k in WEIGHTS], dtype=float)
    hi = np.array([getattr(ranges, k)[1] for k in WEIGHTS], dtype=float)
    return np.asarray(qmc.scale(unit, lo, hi))


# ------------------------------------------------------------------------------- the workers


@dataclass(frozen=True)
class _Job:
    """A hand's draws to refit (pickled to a worker)."""

    task: Any  # cmcfit.study.Task of the hand's nominal anatomy fit
    starts: tuple  # per repetition: ((zh, zt), ...) optima of the nominal search
    nominal_axes: tuple  # (fe (3,), aa (3,)) of the nominal model
    draws: tuple[tuple[int, tuple[float, float, float]], ...]
    start: str


def _nominal(task: Any) -> dict:
    """The nominal fit of a hand (the manifest's weights): its axes, numbers and verdict, and
    each repetition's distinct search optima (the warm starts), or ``{"error": ...}``."""
    from cmcfit.api import fit_hand
    from cmcfit.fitting.refit import Start

    t0 = time.perf_counter()
    try:
        r = fit_hand(list(task.trials), side=task.side, marker_map=task.marker_map,
                     spec=task.spec)
    except CmcfitError as exc:
        return {"error": str(exc)}
    warm = Start.from_fit(r.repetitions).warm or ()
    if r.joint is not None:  # a joint fit (hybrid): its answer first in every repetition's starts
        from cmcfit.fitting.hybrid import joint_starts

        warm = joint_starts(r.joint, warm)
    starts = [[[[float(v) for v in zh], [float(v) for v in zt]] for zh, zt in rep]
              for rep in warm]
    return {"fe_axis": [float(v) for v in r.model.fe_axis],
            "aa_axis": [float(v) for v in r.model.aa_axis], "d_mm": float(r.model.d_mm),
            "skew_deg": float(r.skew_deg),
            "rom_deg": r.rom_deg.to_dict(),
            "cost_total": float(r.cost["total"]),
            "verdict": r.quality.verdict if r.quality is not None else "",
            "weights": changed_fields(task.weights), "seed": int(task.seed), "starts": starts,
            "wall_s": time.perf_counter() - t0}


def _prepare(task: Any) -> tuple[list, Any]:
    """The task's prepared repetitions (by its spec, as its nominal fit) and its spec with the
    reference resolved."""
    from cmcfit.api import axis_reference, prepare

    spec = task.spec
    motions = [prepare(t, marker_map=task.marker_map, side=task.side, spec=spec).motion
               for t in task.trials]
    return motions, spec.with_reference(axis_reference(task.marker_map))


def _refit(job: _Job, motions: list, spec: Any) -> dict:
    """One draw's refit of one hand by ``spec`` (the draw's weights): the row of
    ``sensitivity.csv`` (without hand and draw)."""
    from cmcfit.fitting.refit import Start, refit
    from cmcfit.results import RangeOfMotion
    from cmcfit.stats import line_angle_deg
    from cmcfit.tables import axis_columns, rom_columns

    adm = spec.admissible
    start = (Start.from_seed(spec.seed, len(motions)) if job.start == "cold"
             else Start(warm=job.starts))
    found = refit(motions, start, spec)
    ev, choice = found.evaluation, found.choice
    viol = ev.feasibility.violations(adm) if adm.enabled else {}
    return {
        "fe_from_nominal_deg": float(line_angle_deg(ev.zh, np.asarray(job.nominal_axes[0]))),
        "aa_from_nominal_deg": float(line_angle_deg(ev.zt, np.asarray(job.nominal_axes[1]))),
        "d_mm": float(ev.loc.d_physical),
        "skew_deg": float(np.rad2deg(ev.theta[:, 1].mean())),
        **rom_columns(RangeOfMotion.of_ranges(ev.ranges)),
        "cost_total": float(ev.total),
        **{f"cost_{k}": float(v) for k, v in ev.terms.items()},
        "cv_choice": choice + 1,
        **{k: float(v) for k, v in axis_columns(ev.zh, ev.zt).items()},
        "verdict": "admissible" if not viol else "inadmissible",
        "violations": ";".join(sorted(viol)),
    }


def _run_job(job: _Job) -> list[tuple[int, dict | None, str | None]]:
    """The refits of a job's draws: (draw, row or None, error or None) each."""
    from cmcfit.options import Weights

    try:
        motions, spec = _prepare(job.task)
    except CmcfitError as exc:
        return [(i, None, str(exc)) for i, _ in job.draws]
    out: list[tuple[int, dict | None, str | None]] = []
    for i, w in job.draws:
        weights = Weights(**dict(zip(WEIGHTS, w)))
        try:
            out.append((i, _refit(job, motions, spec.with_weights(weights)), None))
        except CmcfitError as exc:
            out.append((i, None, str(exc)))
    return out


# ------------------------------------------------------------------------------- the driver


@dataclass
class SensitivityResult:
    """What a sensitivity run did.

    Attributes
    ----------
    outdir : Path
    rows : list of dict
        Every refit (hands in manifest order, then draws), as in ``sensitivity.csv``.
    weights : ndarray, shape (n_draws, 3)
        The draws (:data:`WEIGHTS`).
    refitted, skipped : int
        Refits done in this run, and found done already.
    failures : dict
        ``<hand>`` or ``<hand>/<draw>`` → one-line error.
    wall_s, cpu_s : float
        Wall time, and CPU time of this process and its finished children, s.
    """

    outdir: Path
    rows: list[dict] = field(default_factory=list)
    weights: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    refitted: int = 0
    skipped: int = 0
    failures: dict[str, str] = field(default_factory=dict)
    wall_s: float = 0.0
    cpu_s: float = 0.0


def _fingerprint(task: Any, w: Sequence[float], start: str) -> str:
    key = json.dumps({"hand": task.fingerprint(), "weights": [float(v) for v in w],
                      "start": start}, sort_keys=True)
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def _read_done(path: Path, fingerprint: str) -> dict | None:
    """A result written by an earlier run with this fingerprint, or None (recompute it)."""
    from cmcfit.study import read_json_dict

    data = read_json_dict(path)
    return data if data is not None and data.get("fingerprint") == fingerprint else None


def run_sensitivity(
    manifest: Any,
    outdir: str | os.PathLike,
    *,
    draws: int = SensitivityOptions.draws,
    ranges: Ranges = RANGES,
    seed: int = 0,
    start: str = SensitivityOptions.start,
    workers: int | None = None,
    scheduler: str | None = None,
    on_done: Callable[[int, int], None] | None = None,
    method: str = "anatomy",
) -> SensitivityResult:
    """Refit every hand of a manifest for every Latin-hypercube draw of the weights.

    Parameters
    ----------
    manifest : cmcfit.io.manifest.Manifest
        The hands (their trials, maps, search, admissible set and seed); only ``method`` is
        refitted, whatever the manifest's methods.
    outdir : path-like
        Output folder (created): ``nominal/``, ``draws/`` and the files of
        :func:`write_outputs` (written by the caller).
    draws : int
        Draws of the weights (>= 2).
    ranges : Ranges
    seed : int
        Seed of the hypercube.
    start : {"warm", "cold"}
        Refit from the nominal optima, or by the whole search (module docstring).
    workers : int, optional
        Processes of the local pool (default: all cores); ignored with ``scheduler``.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:port``).
    on_done : callable, optional
        ``on_done(n_done, n_total)`` after each finished chunk (for progress).
    method : {"anatomy", "hybrid"}
        The approach refitted: the anatomy cost (default), or the two-stage estimator, whose
        stage 1 is the anatomy cost (docs/hybrid.md).

    Returns
    -------
    SensitivityResult

    Raises
    ------
    InputError
        Before any fit: a trial file missing, the output folder not writable, or another
        study or sensitivity run on it.
    """
    from cmcfit.io.results import write_json
    from cmcfit.study import check_trials, open_executor, study_lock, tasks_of

    SensitivityOptions(draws=draws, start=start)  # checked
    if method not in SENSITIVITY_METHODS:
        raise ValueError(f"Expected `method` {' or '.join(map(repr, SENSITIVITY_METHODS))}, "
                         f"got {method!r}")
    t0, c0 = time.perf_counter(), cpu_time_s()
    out = Path(outdir)
    check_trials(manifest)
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    try:
        (out / "nominal").mkdir(parents=True, exist_ok=True)
        (out / "draws").mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(out, f"cannot create the output folder ({exc.strerror or exc})") \
            from None
    weights = draw_weights(draws, ranges, seed)
    seen: set[tuple[str, str]] = set()
    tasks = []
    for t in tasks_of(manifest):
        if (t.subject, t.side) not in seen:
            seen.add((t.subject, t.side))
            tasks.append(replace(t, method=cast("Method", method),
                                 seed=_anatomy_seed(manifest, t.subject, t.side)))
    result = SensitivityResult(outdir=out, weights=weights)
    with study_lock(out), open_executor(workers, scheduler) as ex:
        # 1. the nominal fits (resumed by the study task's fingerprint)
        nominal: dict[str, dict] = {}
        todo = []
        for t in tasks:
            hand = f"{t.subject}_{t.side}"
            done = _read_done(out / "nominal" / f"{hand}.json", t.fingerprint())
            if done is not None:
                nominal[hand] = done
            else:
                todo.append(t)
        for t, data in zip(todo, ex.map(_nominal, todo)):
            hand = f"{t.subject}_{t.side}"
            if "error" in data:
                result.failures[hand] = str(data["error"])
                log.warning("%s: nominal fit failed: %s", hand, data["error"])
                continue
            data["fingerprint"] = t.fingerprint()
            write_json(out / "nominal" / f"{hand}.json", data)
            nominal[hand] = data
        # 2. the draws (resumed per hand and draw)
        jobs = []
        for t in tasks:
            hand = f"{t.subject}_{t.side}"
            if hand not in nominal:
                continue
            (out / "draws" / hand).mkdir(exist_ok=True)
            pending = []
            for i, w in enumerate(weights):
                if _read_done(_draw_path(out, hand, i), _fingerprint(t, w, start)) is None:
                    pending.append((i, (float(w[0]), float(w[1]), float(w[2]))))
                else:
                    result.skipped += 1
            model = nominal[hand]
            starts = tuple(tuple((np.asarray(zh), np.asarray(zt)) for zh, zt in rep)
                           for rep in nominal[hand]["starts"])
            axes = (tuple(model["fe_axis"]), tuple(model["aa_axis"]))
            for k in range(0, len(pending), CHUNK):
                jobs.append(_Job(t, starts, axes, tuple(pending[k:k + CHUNK]), start))
        total = sum(len(j.draws) for j in jobs)
        n_done = 0
        futures = {ex.submit(_run_job, j): j for j in jobs}
        for fut in cf.as_completed(futures):
            job = futures[fut]
            hand = f"{job.task.subject}_{job.task.side}"
            for i, row, error in fut.result():
                if row is None:
                    result.failures[f"{hand}/{i}"] = str(error)
                    continue
                write_json(_draw_path(out, hand, i),
                           {"fingerprint": _fingerprint(job.task, weights[i], start),
                            "row": row})
                result.refitted += 1
            n_done += len(job.draws)
            if on_done is not None:
                on_done(n_done, total)
    result.rows = _collect(out, tasks, weights, start)
    result.wall_s = time.perf_counter() - t0
    result.cpu_s = cpu_time_s() - c0
    log.info("sensitivity: %d refits (%d reused) in %.1f s", result.refitted, result.skipped,
             result.wall_s)
    return result


def _anatomy_seed(manifest: Any, subject: str, side: str) -> int:
    from cmcfit.study import task_seed

    return task_seed(manifest.seed, subject, side, "anatomy")


def _draw_path(out: Path, hand: str, i: int) -> Path:
    return out / "draws" / hand / f"{i:05d}.json"


def _collect(out: Path, tasks: list, weights: np.ndarray, start: str) -> list[dict]:
    rows = []
    for t in tasks:
        hand = f"{t.subject}_{t.side}"
        for i, w in enumerate(weights):
            data = _read_done(_draw_path(out, hand, i), _fingerprint(t, w, start))
            if data is None:
                continue
            rows.append({"subject": t.subject, "side": t.side, "draw": i,
                         **{k: float(v) for k, v in zip(WEIGHTS, w)}, **data["row"]})
    return rows


# ------------------------------------------------------------------------------- the tables


def spearman_table(rows: list[dict]) -> list[dict]:
    """Spearman rank correlation of each output with each weight, over all rows.

    Returns
    -------
    list of dict
        One row per output: ``output`` and ``rho_<weight>`` for each of :data:`WEIGHTS`
        (NaN when an output is constant).
    """
    from scipy.stats import spearmanr

    table = []
    for o in OUTPUTS:
        y = np.array([r[o] for r in rows], dtype=float)
        row: dict[str, Any] = {"output": o}
        for w in WEIGHTS:
            x = np.array([r[w] for r in rows], dtype=float)
            if len(y) < 3 or np.ptp(y) == 0 or np.ptp(x) == 0:
                row[f"rho_{w}"] = float("nan")
            else:
                row[f"rho_{w}"] = float(spearmanr(x, y).statistic)
        table.append(row)
    return table


def ordering_breaks(rows: list[dict]) -> list[dict]:
    """The refits that break the anatomical ordering: one row each, with ``breaks`` naming
    which (``aa_gt_fe``: AA RoM > FE RoM, ``ps_gt_aa``: PS RoM > AA RoM, ``d_negative``)."""
    out = []
    for r in rows:
        which = [k for k, bad in (("aa_gt_fe", r["rom_aa_deg"] > r["rom_fe_deg"]),
                                  ("ps_gt_aa", r["rom_ps_deg"] > r["rom_aa_deg"]),
                                  ("d_negative", r["d_mm"] < 0)) if bad]
        if which:
            out.append({k: r[k] for k in ("subject", "side", "draw", *WEIGHTS, "d_mm",
                                          "rom_fe_deg", "rom_aa_deg", "rom_ps_deg")}
                       | {"breaks": ";".join(which)})
    return out


def summary_markdown(result: SensitivityResult, ranges: Ranges, seed: int, start: str) -> str:
    """``summary.md``: the draws, the correlation table and the ordering breaks."""
    rows = result.rows
    corr = spearman_table(rows) if rows else []
    brk = ordering_breaks(rows)
    hands = sorted({(r["subject"], r["side"]) for r in rows})
    lines = [f"# Sensitivity to the weights: {len(hands)} hands x {len(result.weights)} draws",
             "",
             (f"Latin hypercube, seed {seed}: sigma_ps_deg {ranges.sigma_ps_deg[0]:g}-"
             f"{ranges.sigma_ps_deg[1]:g}, mu_d_mm {ranges.mu_d_mm[0]:g}-"
             f"{ranges.mu_d_mm[1]:g}, sigma_d_mm {ranges.sigma_d_mm[0]:g}-"
             f"{ranges.sigma_d_mm[1]:g}; {start} start; {len(rows)} refits."), "",
             "Spearman rank correlation of each output with each weight (all hands and draws):",
             "", "| output | " + " | ".join(WEIGHTS) + " | median | 5-95 % |",
             "|---|" + "---|" * (len(WEIGHTS) + 2)]
    for c in corr:
        y = np.array([r[c["output"]] for r in rows], dtype=float)
        lo, med, hi = np.quantile(y, [0.05, 0.5, 0.95])
        lines.append(f"| {c['output']} | " + " | ".join(
            f"{c[f'rho_{w}']:+.2f}" for w in WEIGHTS) + f" | {med:.2f} | {lo:.2f} to {hi:.2f} |")
    lines += ["", f"Refits breaking the anatomical ordering: {len(brk)} of {len(rows)}"]
    for k, text in BREAKS.items():
        n = sum(k in b["breaks"].split(";") for b in brk)
        lines.append(f"- {text}: {n}")
    n_inadm = sum(r["verdict"] != "admissible" for r in rows)
    lines += [f"- outside the admissible set: {n_inadm}", ""]
    if result.failures:
        lines += [f"Failures: {len(result.failures)} (failures.json)", ""]
    return "\n".join(lines)


def write_outputs(result: SensitivityResult, ranges: Ranges, seed: int, start: str, *,
                  figures: bool = True) -> list[Path]:
    """Write ``sensitivity.csv``, ``correlations.csv/.md``, ``breaks.csv``, ``summary.md``,
    ``failures.json`` (if any) and, with ``figures``, ``report/sensitivity_pdp.png``."""
    from cmcfit.io import atomic_write_bytes
    from cmcfit.io.tables import write_table

    out = result.outdir
    files: list[Path] = []
    if result.rows:
        files.append(write_table(out / "sensitivity", result.rows, markdown=False))
        files.append(write_table(out / "correlations", spearman_table(result.rows),
                                 title="Spearman rank correlation of each output with each "
                                       "weight"))
    brk = ordering_breaks(result.rows)
    if brk:
        files.append(write_table(out / "breaks", brk, markdown=False))
    elif (out / "breaks.csv").exists():
        (out / "breaks.csv").unlink()
    summary = out / "summary.md"
    atomic_write_bytes(summary, summary_markdown(result, ranges, seed, start).encode("utf-8"))
    files.append(summary)
    fail = out / "failures.json"
    if result.failures:
        atomic_write_bytes(fail, (json.dumps(result.failures, indent=2, sort_keys=True)
                                  + "\n").encode("utf-8"))
        files.append(fail)
    elif fail.exists():
        fail.unlink()
    if figures and result.rows:
        from cmcfit.report.sensitivity_figures import partial_dependence_figure

        files.append(partial_dependence_figure(result.rows, out / "report"
                                               / "sensitivity_pdp.png"))
    return files
