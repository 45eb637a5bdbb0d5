"""Validation against ground truth: every approach on phantom cohorts at several artifact levels
(docs/validation.md; ``cmcfit validate``).

Each level is a :class:`~cmcfit.simulate.PhantomOptions` (soft-tissue artifact, white noise,
gaps); level ``exact`` has none of them, so its errors are the method's own bias. For every
level the same hands are drawn (hand ``i`` from ``SeedSequence([seed, i])``), two repetitions are
simulated, prepared as a file would be (static ends clipped), and every approach is fitted. The
errors against the truth: the angle between the fitted and the true axis (lines, degrees), and
fitted minus true d (mm), skew and ranges of motion (degrees). The true skew and ranges are those
of the simulated joint angles (:func:`cmcfit.simulate.simulate_cohort`'s ``truth.json``).

The hands run as tasks on a process pool (or any :class:`concurrent.futures.Executor`); each
task's result depends only on its seed, so the table is the same for any number of workers.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cmcfit.executors import cpu_time_s, map_jobs
from cmcfit.names import PAPER_METHODS
from cmcfit.options import ValidationOptions
from cmcfit.simulate import PhantomOptions
from cmcfit.stats import line_angle_deg, mean_interval

__all__ = [
    "COLUMNS",
    "LEVELS",
    "METHODS",
    "PAIRED_COLUMNS",
    "Level",
    "PhantomHand",
    "ValidationResult",
    "hand_errors",
    "paired_rows",
    "phantom_hand",
    "run_validation",
    "summary_rows",
    "write_validation",
]

#: The approaches validated: the published ones, the robust anatomy cost (docs/robust.md) and
#: the two-stage estimator (docs/hybrid.md).
METHODS: tuple[str, ...] = (*PAPER_METHODS, "anatomy-robust", "hybrid")

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Level:
    """One artifact level of the validation: a name and its soft-tissue artifact, noise and gaps."""

    name: str
    sta_mm: float
    noise_mm: float
    gap_fraction: float

    def options(self, n_samples: int) -> PhantomOptions:
        return PhantomOptions(n_samples=n_samples, sta_mm=self.sta_mm, noise_mm=self.noise_mm,
                              gap_fraction=self.gap_fraction)


#: The levels: none (the method's bias), the phantom's default, and two harder ones (mm).
LEVELS: tuple[Level, ...] = (
    Level("exact", 0.0, 0.0, 0.0),
    Level("default", 0.5, 0.2, 0.02),
    Level("moderate", 1.0, 0.3, 0.02),
    Level("hard", 2.0, 0.5, 0.02),
)

#: Per-hand columns of validation.csv.
HAND_COLUMNS = ("level", "sta_mm", "noise_mm", "hand", "approach", "fe_axis_err_deg",
                "aa_axis_err_deg", "d_err_mm", "skew_err_deg", "rom_fe_err_deg",
                "rom_aa_err_deg", "rom_ps_err_deg", "rms_mm", "aa_skew_err_deg")

#: Columns of the summary table (validation.md): per level and approach, over the hands.
COLUMNS = ("level", "STA mm", "noise mm", "approach", "hands", "FE axis err mean deg",
           "FE axis err max deg", "AA axis err mean deg", "AA axis err max deg",
           "d err mean mm", "|d err| mean mm", "skew err mean deg", "|skew err| mean deg",
           "RoM FE err mean deg", "RoM AA err mean deg", "RoM PS err mean deg",
           "FE axis err SD deg", "AA axis err SD deg", "AA err in skew share")

#: Columns of the paired comparison (validation.md): per level, an approach beyond the published
#: ones against the best published approach of the level on each axis (lowest mean error).
PAIRED_COLUMNS = ("level", "approach", "FE vs", "FE diff mean deg", "FE diff 95% CI deg",
                  "AA vs", "AA diff mean deg", "AA diff 95% CI deg")


def _skew_component_deg(zh_true, zt_true, zt_fit, model, theta: np.ndarray) -> float:
    """|Component| of the AA axis error along the direction that changes θ2 (degrees).

    θ2 = acos(zh · Rm zt), so moving zt along (Rm^T zh) projected off zt changes θ2; over the
    samples that direction is the mean of Rm^T zh = Rt^T (row 3 of Rj), from the true angles.
    """
    from cmcfit.joint import dh_rotation

    a = np.asarray(zt_true, float) / np.linalg.norm(zt_true)
    b = np.asarray(zt_fit, float) / np.linalg.norm(zt_fit)
    b = b if a @ b >= 0 else -b
    ang = float(np.arccos(min(1.0, float(a @ b))))
    u = model.R_t.T @ dh_rotation(theta)[:, 2, :].mean(axis=0)
    u = u - (u @ a) * a
    v = b - (b @ a) * a
    nu, nv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
    if nv < 1e-15 or nu < 1e-15:
        return 0.0
    return float(np.rad2deg(ang * abs(float(v @ u)) / (nu * nv)))


@dataclass(frozen=True)
class PhantomHand:
    """One validation hand: the simulated hand, its two repetitions with their true angles
    (each shape (n_samples, 3), radians), its truth entry (:func:`cmcfit.simulate.truth_entry`)
    and the marker map that reads the trials."""

    hand: Any
    trials: list
    thetas: list
    truth: dict
    marker_map: Any


def phantom_hand(level: Level, hand_index: int, *, seed: int, n_samples: int,
                 repetitions: int = 2) -> PhantomHand:
    """The validation's phantom hand ``hand_index`` at ``level`` (hand *i* from the seed
    sequence (``seed``, *i*), a right hand), as every approach is validated on it.

    ``repetitions`` beyond the validation's two are drawn after them from the same generator:
    the first two are the validation's whatever the number (the truth's axes and d too; its
    ranges and skew are those of every repetition drawn)."""
    from cmcfit.io import MarkerMap
    from cmcfit.simulate import marker_map_for, random_hand, simulate_repetition, truth_entry

    rng = np.random.default_rng(np.random.SeedSequence([seed, hand_index]))
    hand = random_hand(rng)
    trials, thetas = [], []
    for r in range(repetitions):
        trial, theta = simulate_repetition(hand, rng, level.options(n_samples),
                                           source=f"{level.name}-hand{hand_index}-rep{r + 1}")
        trials.append(trial)
        thetas.append(theta)
    truth = truth_entry(hand, "right", f"H{hand_index}", [t.source for t in trials], thetas)
    return PhantomHand(hand, trials, thetas, truth, MarkerMap(labels=marker_map_for("right")))


def hand_errors(level: Level, hand_index: int, *, seed: int, n_samples: int,
                methods: Sequence[str] = METHODS) -> list[dict]:
    """Simulate one hand at one level, fit every approach, and its errors against the truth.

    Returns
    -------
    list of dict
        One row per approach, keys :data:`HAND_COLUMNS`.
    """
    from cmcfit.api import fit_hand

    ph = phantom_hand(level, hand_index, seed=seed, n_samples=n_samples)
    hand, trials, thetas, truth, mm = ph.hand, ph.trials, ph.thetas, ph.truth, ph.marker_map
    rows = []
    for method in methods:
        fit = fit_hand(trials, side="right", marker_map=mm, method=method,  # type: ignore[arg-type]
                       seed=hand_index)
        rows.append({
            "level": level.name, "sta_mm": level.sta_mm, "noise_mm": level.noise_mm,
            "hand": hand_index, "approach": method,
            "fe_axis_err_deg": float(line_angle_deg(fit.model.fe_axis, truth["fe_axis"])),
            "aa_axis_err_deg": float(line_angle_deg(fit.model.aa_axis, truth["aa_axis"])),
            "d_err_mm": fit.model.d_mm - truth["d_mm"],
            "skew_err_deg": fit.skew_deg - truth["skew_deg"],
            "rom_fe_err_deg": fit.rom_deg.fe - truth["rom_deg"]["fe"],
            "rom_aa_err_deg": fit.rom_deg.aa - truth["rom_deg"]["aa"],
            "rom_ps_err_deg": fit.rom_deg.ps - truth["rom_deg"]["ps"],
            "rms_mm": fit.rms_mm,
            "aa_skew_err_deg": _skew_component_deg(truth["fe_axis"], truth["aa_axis"],
                                                   fit.model.aa_axis, hand.model,
                                                   np.concatenate(thetas)),
            "generator": "cmcfit", "repetitions_fitted": 2,
            **{k: v for k, v in fit_row(fit, truth).items() if k not in _ERRORS},
        })
    return rows


#: fit_row's keys that hand_errors already has (the same values).
_ERRORS = frozenset({"d_err_mm", "skew_err_deg", "rms_mm"})


def fit_row(fit: Any, truth: dict, *, other: Any = None) -> dict:
    """What a fit can observe beside its true errors (one row of the calibration data).

    Parameters
    ----------
    fit : FitResult
    truth : dict
        :func:`cmcfit.simulate.truth_entry`'s keys ``fe_axis``, ``aa_axis``, ``d_mm``,
        ``skew_deg``.
    other : RepetitionFit, optional
        For a fit of one repetition: another repetition's own fit of the same hand, whose axes
        the fit's cone should hold too (``other_fe_deg``, ``other_aa_deg``).

    Returns
    -------
    dict
        Errors (``fe_err_deg``, ``aa_err_deg``, ``d_err_mm``, ``skew_err_deg``); the fit's rms,
        ranges, samples and repetitions; the angles between the repetitions' own axes
        (``between_fe_deg``, ``between_aa_deg``; NaN with one); each repetition's own errors;
        the verdict and its codes; and the calibrated cone's half-angles.
    """
    reps = fit.repetitions
    nan = float("nan")
    row: dict[str, Any] = {
        "fe_err_deg": float(line_angle_deg(fit.model.fe_axis, truth["fe_axis"])),
        "aa_err_deg": float(line_angle_deg(fit.model.aa_axis, truth["aa_axis"])),
        "d_err_mm": fit.model.d_mm - truth["d_mm"],
        "skew_err_deg": fit.skew_deg - truth["skew_deg"],
        "rms_mm": fit.rms_mm, "rom_fe_deg": fit.rom_deg.fe, "rom_aa_deg": fit.rom_deg.aa,
        "rom_ps_deg": fit.rom_deg.ps, "n_samples": fit.n_samples, "n_repetitions": len(reps),
        "between_fe_deg": (float(line_angle_deg(reps[0].fe_axis, reps[1].fe_axis))
                           if len(reps) > 1 else nan),
        "between_aa_deg": (float(line_angle_deg(reps[0].aa_axis, reps[1].aa_axis))
                           if len(reps) > 1 else nan),
    }
    for k, rep in enumerate(reps[:2], start=1):
        row[f"rep{k}_fe_err_deg"] = float(line_angle_deg(rep.fe_axis, truth["fe_axis"]))
        row[f"rep{k}_aa_err_deg"] = float(line_angle_deg(rep.aa_axis, truth["aa_axis"]))
        row[f"rep{k}_rms_mm"] = rep.rms_mm
    checks = fit.joint.checks if fit.joint is not None else None
    row["aa_to_two_dof_deg"] = checks.aa_to_two_dof_deg if checks is not None else nan
    row["fe_to_two_dof_deg"] = checks.fe_to_two_dof_deg if checks is not None else nan
    if other is not None:
        row["other_fe_deg"] = float(line_angle_deg(fit.model.fe_axis, other.fe_axis))
        row["other_aa_deg"] = float(line_angle_deg(fit.model.aa_axis, other.aa_axis))
    q = fit.quality
    row["verdict"] = q.verdict if q is not None else ""
    row["codes"] = " ".join(dict.fromkeys(q.codes)) if q is not None else ""
    cone = fit.cone
    row["cone_fe_deg"] = cone.fe_deg if cone is not None else nan
    row["cone_aa_deg"] = cone.aa_deg if cone is not None else nan
    seen = cone.observed if cone is not None else {}
    row["two_dof_fe_deg"] = float(seen.get("two_dof_fe_deg", nan))
    row["two_dof_aa_deg"] = float(seen.get("two_dof_aa_deg", nan))
    return row


def _task(args: tuple) -> list[dict]:
    level, i, seed, n_samples, methods = args
    return hand_errors(level, i, seed=seed, n_samples=n_samples, methods=methods)


@dataclass(frozen=True)
class ValidationResult:
    """Per-hand rows, the summary table and how long it took."""

    rows: tuple[dict, ...]
    summary: tuple[dict, ...]
    hands: int
    n_samples: int
    seed: int
    levels: tuple[Level, ...]
    wall_s: float = field(default=0.0, compare=False)
    cpu_s: float = field(default=0.0, compare=False)


def summary_rows(rows: Sequence[dict]) -> list[dict]:
    """The summary table: per level and approach, means (and maxima of the axis errors)."""
    out = []
    keys = []
    for r in rows:
        k = (r["level"], r["approach"])
        if k not in keys:
            keys.append(k)
    for level, method in keys:
        sel = [r for r in rows if r["level"] == level and r["approach"] == method]

        def col(name: str, sel: list[dict] = sel) -> np.ndarray:
            return np.array([r[name] for r in sel], dtype=float)

        out.append(dict(zip(COLUMNS, (
            level, sel[0]["sta_mm"], sel[0]["noise_mm"], method, len(sel),
            col("fe_axis_err_deg").mean(), col("fe_axis_err_deg").max(),
            col("aa_axis_err_deg").mean(), col("aa_axis_err_deg").max(),
            col("d_err_mm").mean(), np.abs(col("d_err_mm")).mean(),
            col("skew_err_deg").mean(), np.abs(col("skew_err_deg")).mean(),
            col("rom_fe_err_deg").mean(), col("rom_aa_err_deg").mean(),
            col("rom_ps_err_deg").mean(), _sd(col("fe_axis_err_deg")),
            _sd(col("aa_axis_err_deg")),
            col("aa_skew_err_deg").mean() / max(col("aa_axis_err_deg").mean(), 1e-12)))))
    return out


def _sd(x: np.ndarray) -> float:
    return float(x.std(ddof=1)) if x.size > 1 else 0.0


def paired_rows(rows: Sequence[dict], published: Sequence[str] = PAPER_METHODS) -> list[dict]:
    """Per level, each approach beyond ``published`` against the best published approach of the
    level on each axis (lowest mean error): the mean per-hand difference of the axis error and
    its 95 % bootstrap interval (10 000 resamples of the hands, seed 0), degrees; negative: the
    approach is closer to the truth."""
    out = []
    levels = list(dict.fromkeys(r["level"] for r in rows))
    for level in levels:
        here = [r for r in rows if r["level"] == level]
        approaches = list(dict.fromkeys(r["approach"] for r in here))
        pub = [a for a in approaches if a in published]
        if not pub:
            continue

        def col(a: str, key: str, here: list[dict] = here) -> np.ndarray:
            sel = sorted((r for r in here if r["approach"] == a), key=lambda r: r["hand"])
            return np.array([r[key] for r in sel], dtype=float)

        for a in approaches:
            if a in published:
                continue
            cells: list = [level, a]
            for key in ("fe_axis_err_deg", "aa_axis_err_deg"):
                means = {p: float(col(p, key).mean()) for p in pub}
                best = min(pub, key=means.__getitem__)
                d = col(a, key) - col(best, key)
                lo, hi = mean_interval(d)
                cells += [best, float(d.mean()), f"[{lo:+.1f}, {hi:+.1f}]"]
            out.append(dict(zip(PAIRED_COLUMNS, cells)))
    return out


def run_validation(*, hands: int = ValidationOptions.hands,
                   n_samples: int = ValidationOptions.n_samples, seed: int = 0,
                   levels: Sequence[Level] = LEVELS, methods: Sequence[str] = METHODS,
                   workers: int | None = None,
                   executor: cf.Executor | None = None,
                   on_done: Callable[[int, int], None] | None = None) -> ValidationResult:
    """Every approach on ``hands`` phantom hands at each level (see the module docstring).

    Parameters
    ----------
    hands : int
        Hands per level (the same hands at every level).
    n_samples : int
        Samples per repetition (including 1 s of static pose at each end).
    seed : int
    levels : sequence of Level
    methods : sequence of str
        Approaches (default: all four).
    workers : int, optional
        Processes of the default pool (None: all cores; 1: run here).
    executor : concurrent.futures.Executor, optional
        Where the hands run instead of the default pool.
    on_done : callable, optional
        ``on_done(n_done, n_total)`` as each hand of a level is done (for progress).
    """
    t0, c0 = time.perf_counter(), cpu_time_s()
    tasks = [(lv, i, int(seed), int(n_samples), tuple(methods)) for lv in levels
             for i in range(hands)]
    parts = map_jobs(_task, tasks, executor=executor, workers=workers, on_done=on_done)
    rows = tuple(r for p in parts for r in p)
    return ValidationResult(rows=rows, summary=tuple(summary_rows(rows)), hands=hands,
                            n_samples=n_samples, seed=seed, levels=tuple(levels),
                            wall_s=time.perf_counter() - t0, cpu_s=cpu_time_s() - c0)


def markdown_table(summary: Sequence[dict], columns: Sequence[str] = COLUMNS) -> str:
    """The summary as a Markdown table (columns :data:`COLUMNS`, or ``columns``; a NaN as
    ``nan``)."""
    from cmcfit.trust import table

    return table(summary, columns, missing="nan")


def write_validation(result: ValidationResult, outdir: str | os.PathLike, *,
                     figures: bool = True) -> list[Path]:
    """Write validation.csv (per hand), validation_summary.csv, validation.md and the figure
    (validation_axes.png and .svg).

    Every file is written to a temporary name first and renamed, so a failure leaves no
    half-written file.
    """
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    written = []

    def csv_file(name: str, cols: Sequence[str], rows: Sequence[dict]) -> None:
        tmp = out / f".{name}.tmp"
        with tmp.open("w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=list(cols))
            w.writeheader()
            for r in rows:
                w.writerow({c: (f"{r[c]:.6g}" if isinstance(r[c], float) else r[c])
                            for c in cols if c in r})
        tmp.replace(out / name)
        written.append(out / name)

    csv_file("validation.csv", list(dict.fromkeys(k for r in result.rows for k in r)),
             result.rows)
    csv_file("validation_summary.csv", COLUMNS, result.summary)
    md = (f"Validation against ground truth: {result.hands} phantom hands per level, "
          f"{result.n_samples} samples per repetition, seed {result.seed}; errors are fitted "
          f"minus true (axis errors: angle between lines). Wall {result.wall_s:.0f} s, CPU "
          f"{result.cpu_s:.0f} s.\n\n" + markdown_table(result.summary))
    paired = paired_rows(result.rows)
    if paired:
        md += ("\nPaired comparison: per hand, the approach's axis error minus that of the best "
               "published approach of the level (lowest mean), mean and 95 % bootstrap interval "
               "(hands resampled), degrees; negative is closer to the truth.\n\n"
               + markdown_table(paired, PAIRED_COLUMNS))
    from cmcfit.trust import trust_markdown

    md += "\n" + trust_markdown(result.rows)
    tmp = out / ".validation.md.tmp"
    tmp.write_text(md, encoding="utf-8")
    tmp.replace(out / "validation.md")
    written.append(out / "validation.md")
    if figures:
        from cmcfit.report.validation_figures import axis_error_figure

        written.extend(axis_error_figure(result.rows, out / "validation_axes.png"))
    return written
