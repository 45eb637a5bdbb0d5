"""What the report shows, gathered from model files and trials: plain, JSON-ready numbers.

Nothing here draws. :func:`hand_data` gathers one hand (its models under each approach, its
trials, its truth if known); :func:`study_data` a whole study output folder. The page
(:mod:`cmcfit.report.html`) and the static figures (:mod:`cmcfit.report.figures`) are both drawn
from these dictionaries, so they show the same numbers.

Conventions of the gathered data (docs/conventions.md): degrees and mm; geometry in the hand TCS
(left hands mirrored into the right-hand frame). An axis that lives in the thumb TCS (the AA axis)
is shown at the hand's **reference pose**, the thumb TCS pose that the model gives for
θ = (0, mean θ2, 0): the canonical zero of FE and AA (the mode pose) with the PS angle at the
skew. Time series are downsampled by a constant stride to at most :data:`MAX_POINTS_PER_REP`
points per repetition (gaps stay gaps: ``None``).

Examples
--------
>>> stride_for(4500, 600), stride_for(300, 600)
(8, 1)
>>> primary_method(["constant", "anatomy", "hybrid"]), primary_method(["recon2", "anatomy"])
('hybrid', 'anatomy')
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cmcfit.errors import CmcfitError, InputError
from cmcfit.fitting.motion import relative_motion
from cmcfit.io import MarkerMap, Trial, read_trial
from cmcfit.io.results import read_json
from cmcfit.joint import dh_rotation
from cmcfit.model import FitResult, JointModel
from cmcfit.names import DEFAULT_METHOD
from cmcfit.results import TRUTH_SCHEMA
from cmcfit.stats import fold_to_hemisphere, line_angle_deg, spherical_mean

__all__ = [
    "AXIS_HALF_LENGTH_MM",
    "DISTRIBUTIONS",
    "MAX_POINTS_PER_REP",
    "METHOD_COLORS",
    "REPEATABILITY",
    "HandJob",
    "StudyInputs",
    "assemble_study_data",
    "cohort_data",
    "hand_data",
    "hand_job_data",
    "primary_method",
    "reference_pose",
    "stride_for",
    "study_data",
    "study_inputs",
    "truth_comparison",
]

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.tables import HandRow

log = logging.getLogger(__name__)

#: Most points of one repetition's time series on the page (per trace and repetition).
MAX_POINTS_PER_REP = 600
#: Most points per repetition of the PS angle under each approach (the comparison plot).
MAX_POINTS_PS_BY_METHOD = 300
#: Half length of a drawn axis, mm (the axis is drawn from point − L·dir to point + L·dir).
AXIS_HALF_LENGTH_MM = 35.0

#: Colour of each approach (and of the truth) on the page and in the figures.
METHOD_COLORS = {
    "constant": "#7f7f7f",
    "anatomy": "#1f77b4",
    "recon3": "#d62728",
    "recon2": "#ff7f0e",
    "anatomy-robust": "#9467bd",
    "hybrid": "#8c564b",
    "truth": "#2ca02c",
}

#: Distributions per approach: (key, label, unit, published value or None).
DISTRIBUTIONS = (
    ("rom_fe_deg", "FE range of motion", "deg", 76.0),
    ("rom_aa_deg", "AA range of motion", "deg", 43.0),
    ("rom_ps_deg", "PS range of motion", "deg", 23.0),
    ("d_mm", "FE–AA separation d", "mm", 4.6),
    ("skew_deg", "Skew (mean θ2)", "deg", 87.0),
    ("rms_mm", "Marker reconstruction rms", "mm", None),
)

#: Repeatability per approach: (key, label, unit).
REPEATABILITY = (
    ("diff_fe_deg", "FE axis, repetition 1 vs 2", "deg"),
    ("diff_aa_deg", "AA axis, repetition 1 vs 2", "deg"),
    ("diff_d_mm", "|d1 − d2|", "mm"),
    ("diff_skew_deg", "|skew1 − skew2|", "deg"),
)

#: The study's tables in the order the page shows them (the summary first).
_TABLE_ORDER = ("summary", "table2_axes", "table3_rom", "table4_repeatability")


# ------------------------------------------------------------------------------------ helpers


def primary_method(methods: Sequence[str]) -> str:
    """The approach a report shows first (its angles, its verdict, its cones drawn): the default
    method (:data:`cmcfit.names.DEFAULT_METHOD`) when the hand was fitted with it, else the
    published ``anatomy``, else the first of ``methods``.

    Raises
    ------
    ValueError
        If ``methods`` is empty.
    """
    if not methods:
        raise ValueError("Expected at least one method, got none")
    return next((m for m in (DEFAULT_METHOD, "anatomy") if m in methods), methods[0])


def stride_for(n: int, max_points: int) -> int:
    """Smallest stride that leaves at most ``max_points`` of ``n`` samples."""
    return max(1, -(-int(n) // int(max_points)))


def _r(a: Any, nd: int = 2) -> Any:
    """JSON-ready copy of numbers, rounded to ``nd`` decimals; NaN → None."""
    if isinstance(a, np.ndarray):
        a = a.tolist()
    if isinstance(a, (list, tuple)):
        return [_r(v, nd) for v in a]
    if isinstance(a, (float, np.floating)):
        v = float(a)
        return round(v, nd) if math.isfinite(v) else None
    if isinstance(a, (int, np.integer)) and not isinstance(a, bool):
        return int(a)
    return a


def _vec(d: dict, key: str) -> np.ndarray:
    return np.asarray(d[key], dtype=float)


def _label(subject: str, side: str) -> str:
    return f"{subject} {side}"


def reference_pose(model: JointModel, skew_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Thumb TCS pose in the hand TCS at θ = (0, skew, 0).

    Parameters
    ----------
    model : JointModel
    skew_deg : float
        Mean θ2 of the model on its data, degrees.

    Returns
    -------
    R_hand_thumb : ndarray, shape (3, 3)
    p_hand : ndarray, shape (3,)
        Thumb TCS origin (T1) in the hand TCS, mm.
    """
    theta = np.array([[0.0, np.deg2rad(skew_deg), 0.0]])
    R, p = model.thumb_pose(theta)
    return R[0], p[0]


def model_axes(model: JointModel, skew_deg: float) -> dict[str, np.ndarray]:
    """Both axes of a model in the hand TCS at the reference pose.

    Returns
    -------
    dict
        ``fe_point``, ``fe_dir`` (the FE axis through the hand FCS origin), ``aa_point``,
        ``aa_dir`` (the AA axis through the thumb FCS origin, at θ = (0, skew, 0)); points mm,
        directions unit, hand TCS.
    """
    theta = np.array([[0.0, np.deg2rad(skew_deg), 0.0]])
    Rj = dh_rotation(theta)[0]
    return {
        "fe_point": model.p_h.copy(),
        "fe_dir": model.R_h[:, 2].copy(),
        "aa_point": model.p_h + model.dh_d_mm * model.R_h[:, 1],
        "aa_dir": model.R_h @ Rj[:, 2],
    }


# ----------------------------------------------------------------------------------- one hand


def _trial(t: Trial | str | os.PathLike) -> Trial:
    return t if isinstance(t, Trial) else read_trial(t)


def _measured(trial: Trial, mm: MarkerMap, mirrored: bool) -> dict:
    """Relative motion of one repetition, and the marker geometry in the segment frames."""
    from cmcfit.frames import hand_tcs, mirror_lab, points_in_frame

    markers = mm.apply(trial)
    motion = relative_motion(markers, mirror=mirrored, source=trial.source, min_samples=1,
                             h3_side=mm.h3_side)
    m = mirror_lab(markers) if mirrored else markers
    k = motion.keep
    R_lab_hand, o_hand, _ = hand_tcs(m[k, 0], m[k, 1], m[k, 2], h3_side=mm.h3_side)
    hand = points_in_frame(R_lab_hand, o_hand, m[k, 0:3]).mean(axis=0)
    rel = motion.p - motion.p[:, :1, :]  # T1..T3 relative to T1 (the thumb TCS origin)
    q = np.einsum("nji,nmj->nmi", motion.R, rel).mean(axis=0)  # in the thumb TCS
    return {"motion": motion, "hand_markers": hand, "thumb_tcs_markers": q,
            "time_s": np.asarray(trial.time_s, dtype=float), "n": trial.n_samples,
            "source": trial.source}


def _full(keep: np.ndarray, values: np.ndarray) -> np.ndarray:
    out = np.full((keep.size,) + values.shape[1:], np.nan)
    out[keep] = values
    return out


def _hull(fe: np.ndarray, aa: np.ndarray) -> list:
    pts = np.column_stack([fe, aa])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 3:
        return [[], []]
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(pts)
    except QhullError:
        return [[], []]
    v = np.append(hull.vertices, hull.vertices[0])
    return [_r(pts[v, 0], 1), _r(pts[v, 1], 1)]


def _as_result(m: FitResult | dict, source: str) -> FitResult:
    """A model as a :class:`~cmcfit.model.FitResult` (a model-file dictionary is read)."""
    return m if isinstance(m, FitResult) else FitResult.from_dict(m, source=source)


def _verdict(m: FitResult) -> dict:
    """The verdict on a model for the page: ``verdict`` (``none`` for a model file written
    before verdicts existed) and ``reasons`` (code, severity, value, message)."""
    if m.quality is None:
        return {"verdict": "none", "reasons": []}
    return _r(m.quality.to_dict(), 4)


def _model_numbers(method: str, m: FitResult, truth: dict | None) -> list:
    jm, rom = m.model, m.rom_deg
    row = [method, _r(jm.fe_axis, 3), _r(jm.aa_axis, 3), jm.d_mm, m.skew_deg,
           rom.fe, rom.aa, rom.ps, m.rms_mm, m.rms_2dof_mm, m.cost.get("total"), m.n_samples]
    if truth is not None:
        row += [float(line_angle_deg(jm.fe_axis, _vec(truth, "fe_axis"))),
                float(line_angle_deg(jm.aa_axis, _vec(truth, "aa_axis")))]
    return _r(row, 4)


def _agreement(method: str, m: FitResult) -> list | None:
    if len(m.repetitions) != 2:
        return None
    a, b = m.repetitions
    return _r([method,
               float(line_angle_deg(np.asarray(a.fe_axis), np.asarray(b.fe_axis))),
               float(line_angle_deg(np.asarray(a.aa_axis), np.asarray(b.aa_axis))),
               a.d_mm, b.d_mm, a.skew_deg, b.skew_deg, a.cost["total"], b.cost["total"]], 4)


def _diagnostics(method: str, m: FitResult) -> tuple[list, list, dict]:
    opt, reps, cv = m.optimizer, m.repetitions, m.cross_validation
    costs = [[r.cost for r in rep.restarts] for rep in reps]
    agree = " / ".join(f"{rep.restarts_agreeing} of {len(rep.restarts)}"
                       for rep in reps if rep.restarts)
    row = _r([method, opt.search, opt.evaluations, agree or "–",
              " / ".join(str(b) for b in opt.basins_within_1pct) or "–",
              (cv.choice + 1) if cv.cost else None, m.elapsed_s], 4)
    return row, _r(costs, 6), {"cost": _r([list(r) for r in cv.cost], 6), "choice": cv.choice,
                               "function": cv.cost_function}


NUMBER_COLUMNS = [
    {"name": "approach"}, {"name": "FE axis (hand TCS)", "fmt": 3},
    {"name": "AA axis (thumb TCS)", "fmt": 3}, {"name": "d (mm)", "fmt": 2},
    {"name": "skew (deg)", "fmt": 1}, {"name": "RoM FE (deg)", "fmt": 1},
    {"name": "RoM AA (deg)", "fmt": 1}, {"name": "RoM PS (deg)", "fmt": 1},
    {"name": "rms (mm)", "fmt": 2}, {"name": "rms 2-DOF (mm)", "fmt": 2},
    {"name": "cost", "fmt": 3}, {"name": "samples", "fmt": 0},
]
TRUTH_COLUMNS = [{"name": "FE axis error (deg)", "fmt": 1}, {"name": "AA axis error (deg)",
                                                              "fmt": 1}]
AGREEMENT_COLUMNS = [
    {"name": "approach"}, {"name": "FE axes apart (deg)", "fmt": 1},
    {"name": "AA axes apart (deg)", "fmt": 1}, {"name": "d rep 1 (mm)", "fmt": 2},
    {"name": "d rep 2 (mm)", "fmt": 2}, {"name": "skew rep 1 (deg)", "fmt": 1},
    {"name": "skew rep 2 (deg)", "fmt": 1}, {"name": "cost rep 1", "fmt": 3},
    {"name": "cost rep 2", "fmt": 3},
]
DIAGNOSTIC_COLUMNS = [
    {"name": "approach"}, {"name": "search"}, {"name": "cost evaluations", "fmt": 0},
    {"name": "restarts at the best cost (rep 1 / rep 2)"},
    {"name": "distinct optima within 1 %"}, {"name": "kept solution of rep", "fmt": 0},
    {"name": "fit time (s)", "fmt": 1},
]


def hand_data(
    models: Mapping[str, FitResult | dict],
    trials: Sequence[Trial | str | os.PathLike],
    marker_map: MarkerMap,
    *,
    subject: str = "",
    side: str | None = None,
    truth: dict | None = None,
    max_points: int = MAX_POINTS_PER_REP,
) -> dict:
    """Gather one hand: its models, angles over time, marker paths, geometry and diagnostics.

    Parameters
    ----------
    models : dict of str to FitResult (or model-file dictionary)
        Approach → fitted model, all of the same hand.
    trials : sequence of Trial or path
        The hand's repetitions, in order. A trial that cannot be read is left out with a note.
    marker_map : MarkerMap
        The file labels of the six protocol markers.
    subject : str
    side : {"right", "left"}, optional
        Default: the models' side.
    truth : dict, optional
        The hand's true model (a ``truth.json`` entry), shown beside the fitted ones.
    max_points : int
        Most points per repetition of a time series.

    Returns
    -------
    dict
        JSON-ready: ``key``, ``label``, ``methods``, ``primary`` (the approach whose angles are
        plotted: :func:`primary_method`), ``numbers``, ``agreement``, ``diagnostics`` (tables:
        ``columns``, ``rows``), ``restarts`` (approach → cost of each restart per repetition),
        ``cv`` (approach → cross-validation matrix and choice), ``reps`` (per repetition:
        display start ``t0`` and step ``dt`` in s, ``fe``, ``ps``, ``aa`` in degrees, ``t2``
        (T2 in the hand TCS, mm, as x, y, z lists), ``clip`` (clipped time ranges) and ``ps_by``
        (θ2 under each approach)), ``envelope`` (convex hull of the θ1–θ3 samples, degrees),
        ``geometry`` (markers at the reference pose and each approach's axes, hand TCS, mm),
        ``verdicts`` (approach → verdict and reasons) and ``notes``.

    Raises
    ------
    InputError
        If ``models`` is empty.
    """
    if not models:
        raise InputError(subject or None, "no models to report")
    results = {k: _as_result(v, f"{subject} {side or ''} {k}".strip())
               for k, v in models.items()}
    methods = list(results)
    primary = primary_method(methods)
    first = results[primary]
    side = side or first.model.side
    mirrored = bool(first.model.mirrored)
    jm = {k: v.model for k, v in results.items()}
    notes: list[str] = []

    measured = []
    for t in trials:
        try:
            measured.append(_measured(_trial(t), marker_map, mirrored))
        except CmcfitError as exc:
            notes.append(f"trial left out: {exc}")
            log.warning("report: %s", exc)

    columns = NUMBER_COLUMNS + (TRUTH_COLUMNS if truth is not None else [])
    numbers = [_model_numbers(k, v, truth) for k, v in results.items()]
    if truth is not None:
        numbers.append(_r(["truth", _r(truth["fe_axis"], 3), _r(truth["aa_axis"], 3),
                           truth["d_mm"], truth["skew_deg"], truth["rom_deg"]["fe"],
                           truth["rom_deg"]["aa"], truth["rom_deg"]["ps"], None, None, None,
                           truth.get("n_samples"), 0.0, 0.0], 4))
    agreement = [row for row in (_agreement(k, v) for k, v in results.items()) if row]
    diag_rows, restarts, cv = [], {}, {}
    for k, v in results.items():
        row, costs, matrix = _diagnostics(k, v)
        diag_rows.append(row)
        restarts[k] = costs
        cv[k] = matrix

    reps = []
    fe_all, aa_all = [], []
    t_start = 0.0
    for i, meas in enumerate(measured):
        motion = meas["motion"]
        keep = motion.keep
        theta = {k: _full(keep, np.rad2deg(m.angles(motion))) for k, m in jm.items()}
        th = theta[primary]
        fe_all.append(th[:, 0])
        aa_all.append(th[:, 2])
        t = meas["time_s"]
        dt0 = float(np.median(np.diff(t))) if t.size > 1 else 0.01
        s = stride_for(meas["n"], max_points)
        s_ps = stride_for(meas["n"], MAX_POINTS_PS_BY_METHOD)
        t2 = _full(keep, motion.p[:, 1, :])
        offset = t_start - float(t[0])
        clip = []
        rep_info = first.repetitions
        cond = rep_info[i].conditioning if i < len(rep_info) else None
        if cond is not None:
            a, b = cond.start, cond.stop
            if a > 0:
                clip.append([t_start, float(t[min(a, t.size - 1)]) + offset])
            if b < t.size:
                clip.append([float(t[min(b, t.size - 1)]) + offset, float(t[-1]) + offset])
        reps.append({
            "name": Path(meas["source"]).name,
            "t0": round(t_start, 4), "dt": round(dt0 * s, 6), "dt_ps": round(dt0 * s_ps, 6),
            "n": int(meas["n"]), "usable": int(motion.n),
            "fe": _r(th[::s, 0], 1), "ps": _r(th[::s, 1], 1), "aa": _r(th[::s, 2], 1),
            "t2": [_r(t2[::s, j], 1) for j in range(3)],
            "ps_by": {k: _r(v[::s_ps, 1], 1) for k, v in theta.items()},
            "clip": _r(clip, 3),
        })
        t_start = float(t[-1]) + offset + 1.0  # a second's gap between repetitions

    geometry: dict[str, Any] = {"hand_markers": None, "thumb_markers": None, "axes": []}
    for k, m in jm.items():
        ax = model_axes(m, results[k].skew_deg)
        geometry["axes"].append({"method": k, "fe_point": _r(ax["fe_point"]),
                                 "fe_dir": _r(ax["fe_dir"], 4), "aa_point": _r(ax["aa_point"]),
                                 "aa_dir": _r(ax["aa_dir"], 4), "d_mm": _r(m.d_mm, 3)})
    ref_R, ref_p = reference_pose(jm[primary], first.skew_deg)
    geometry["reference_R"] = _r(ref_R, 6)
    if measured:
        hand = np.mean([m["hand_markers"] for m in measured], axis=0)
        q = np.mean([m["thumb_tcs_markers"] for m in measured], axis=0)
        geometry["hand_markers"] = _r(hand)
        geometry["thumb_markers"] = _r(ref_p + q @ ref_R.T)

    envelope = _hull(np.concatenate(fe_all), np.concatenate(aa_all)) if fe_all else [[], []]
    return {
        "key": f"{subject}_{side}" if subject else side,
        "subject": subject, "side": side, "mirrored": mirrored,
        "label": _label(subject, side) if subject else f"{side} hand",
        "methods": methods, "primary": primary,
        "numbers": {"columns": columns, "rows": numbers},
        "agreement": {"columns": AGREEMENT_COLUMNS, "rows": agreement},
        "diagnostics": {"columns": DIAGNOSTIC_COLUMNS, "rows": diag_rows},
        "restarts": restarts, "cv": cv, "reps": reps, "envelope": envelope,
        "geometry": geometry, "notes": notes,
        "summary": _r({"d_mm": first.model.d_mm, "skew_deg": first.skew_deg,
                       "rom_deg": first.rom_deg.to_dict(), "rms_mm": first.rms_mm}, 2),
        "verdicts": {k: _verdict(m) for k, m in results.items()},
        "truth": None if truth is None else _r({
            "fe_axis": truth["fe_axis"], "aa_axis": truth["aa_axis"], "d_mm": truth["d_mm"],
            "skew_deg": truth["skew_deg"], "rom_deg": truth["rom_deg"]}, 4),
    }


# ---------------------------------------------------------------------------------- the study


def _dict_table(rows: list[dict], title: str, table_id: str) -> dict | None:
    """Rows of dicts (as the study writes them to CSV) as a page table."""
    if not rows:
        return None
    names: list[str] = []
    for r in rows:
        names.extend(k for k in r if k not in names)
    cells = [[r.get(c) for c in names] for r in rows]
    cols = []
    for j, name in enumerate(names):
        vals = [row[j] for row in cells if row[j] is not None]
        if vals and all(isinstance(v, (int, np.integer)) and not isinstance(v, bool)
                        for v in vals):
            cols.append({"name": name, "fmt": 0})
        elif vals and all(isinstance(v, (int, float, np.number)) for v in vals):
            cols.append({"name": name, "fmt": 3})
        else:
            cols.append({"name": name})
    return {"id": table_id, "title": title, "columns": cols, "rows": _r(cells, 6),
            "source": f"{table_id}.csv"}


def _read_truth(manifest: Path) -> dict[str, dict]:
    """Truth per hand key, from ``truth.json`` beside the manifest (a phantom study), or {}."""
    path = manifest.parent / "truth.json"
    if not path.is_file():
        return {}
    try:
        data = read_json(path)
    except InputError as exc:
        log.warning("report: truth left out: %s", exc)
        return {}
    if data.get("schema") != TRUTH_SCHEMA:
        return {}
    return {f"{h['subject']}_{h['side']}": h for h in data.get("hands", [])}


def truth_comparison(models: Mapping[str, Mapping[str, FitResult]],
                     truth: dict[str, dict]) -> dict:
    """Fitted against true models, per approach.

    Parameters
    ----------
    models : dict
        Hand key → approach → fitted model.
    truth : dict
        Hand key → true model (``truth.json`` entry).

    Returns
    -------
    dict
        A table (``columns``, ``rows``): per approach, hands compared, mean and max angle
        between fitted and true FE axis and AA axis (deg), mean |error| of d (mm), of the skew
        (deg) and of the FE, AA and PS ranges of motion (deg). Empty rows without a truth.
    """
    per: dict[str, list[dict]] = {}
    for key, by_method in models.items():
        t = truth.get(key)
        if t is None:
            continue
        for method, m in by_method.items():
            per.setdefault(method, []).append({
                "fe": float(line_angle_deg(m.model.fe_axis, _vec(t, "fe_axis"))),
                "aa": float(line_angle_deg(m.model.aa_axis, _vec(t, "aa_axis"))),
                "d": abs(m.model.d_mm - t["d_mm"]), "skew": abs(m.skew_deg - t["skew_deg"]),
                "rfe": abs(m.rom_deg.fe - t["rom_deg"]["fe"]),
                "raa": abs(m.rom_deg.aa - t["rom_deg"]["aa"]),
                "rps": abs(m.rom_deg.ps - t["rom_deg"]["ps"]),
            })
    columns = [{"name": "approach"}, {"name": "hands", "fmt": 0},
               {"name": "FE axis error, mean (deg)", "fmt": 1},
               {"name": "FE axis error, max (deg)", "fmt": 1},
               {"name": "AA axis error, mean (deg)", "fmt": 1},
               {"name": "AA axis error, max (deg)", "fmt": 1},
               {"name": "|d error|, mean (mm)", "fmt": 2},
               {"name": "|skew error|, mean (deg)", "fmt": 1},
               {"name": "|RoM FE error|, mean (deg)", "fmt": 1},
               {"name": "|RoM AA error|, mean (deg)", "fmt": 1},
               {"name": "|RoM PS error|, mean (deg)", "fmt": 1}]
    rows = []
    for method, errs in per.items():
        def col(k: str) -> np.ndarray:
            return np.array([e[k] for e in errs])  # noqa: B023 - used at once
        rows.append(_r([method, len(errs), col("fe").mean(), col("fe").max(), col("aa").mean(),
                        col("aa").max(), col("d").mean(), col("skew").mean(), col("rfe").mean(),
                        col("raa").mean(), col("rps").mean()], 4))
    return {"id": "truth", "title": "Against the truth (phantom)", "columns": columns,
            "rows": rows}


def _cohort(hands: list[dict], models: dict[str, dict[str, FitResult]], methods: list[str],
            table2: dict | None) -> dict:
    """Mean axes per approach in the hand TCS, with cones, and the cohort's reference markers."""
    from scipy.spatial.transform import Rotation

    from cmcfit.presets import COONEY

    hm = [h["geometry"]["hand_markers"] for h in hands if h["geometry"]["hand_markers"]]
    tm = [h["geometry"]["thumb_markers"] for h in hands if h["geometry"]["thumb_markers"]]
    means = []
    t2 = {}
    if table2 is not None:
        names = [c["name"] for c in table2["columns"]]
        for row in table2["rows"]:
            r = dict(zip(names, row))
            t2[(r["method"], r["axis"])] = r
    for method in methods:
        sel = [(key, by[method]) for key, by in models.items() if method in by]
        if not sel:
            continue
        jms = [m.model for _, m in sel]
        refs = [reference_pose(j, m.skew_deg)[0] for j, (_, m) in zip(jms, sel)]
        R_mean = Rotation.from_matrix(np.array(refs)).mean().as_matrix()
        axes = [model_axes(j, m.skew_deg) for j, (_, m) in zip(jms, sel)]
        for axis, ref in (("FE", COONEY.fe_hand), ("AA", COONEY.aa_thumb)):
            key = axis.lower()
            vecs = fold_to_hemisphere(np.array([getattr(m.model, f"{key}_axis")
                                                for _, m in sel]), ref)
            row = t2.get((method, axis))
            if row is not None and row.get("mean_x") is not None:
                mean = np.array([row["mean_x"], row["mean_y"], row["mean_z"]], dtype=float)
                dev = float(row["mean_deviation_deg"])
            else:
                mean = spherical_mean(vecs)
                dev = float(line_angle_deg(vecs, mean).mean())
            direction = mean if axis == "FE" else R_mean @ mean
            point = np.mean([a[f"{key}_point"] for a in axes], axis=0)
            means.append({"method": method, "axis": axis, "n": len(sel), "point": _r(point),
                          "dir": _r(direction, 4), "half_angle_deg": _r(dev, 2),
                          "frame": "hand TCS" if axis == "FE" else
                          "thumb TCS, shown at the mean reference pose"})
    return {"hand_markers": _r(np.mean(hm, axis=0)) if hm else None,
            "thumb_markers": _r(np.mean(tm, axis=0)) if tm else None, "means": means}


def _hand_table(rows: list[HandRow], methods: list[str]) -> dict:
    """Compact one-row-per-hand-and-approach table (the page's hand overview)."""
    cols = [("subject", None), ("side", None), ("method", None), ("d_mm", 2),
            ("skew_deg", 1), ("rom_fe_deg", 1), ("rom_aa_deg", 1), ("rom_ps_deg", 1),
            ("rms_mm", 2), ("cost_total", 3), ("diff_fe_deg", 1), ("diff_aa_deg", 1),
            ("cv_choice", 0), ("n_samples", 0), ("verdict", None), ("reasons", None)]
    order = {m: i for i, m in enumerate(methods)}
    rows = sorted(rows, key=lambda r: order.get(r.method, 99))
    return {"id": "hands", "title": "Every hand and approach", "source": "hands.csv",
            "columns": [{"name": c} if f is None else {"name": c, "fmt": f} for c, f in cols],
            "rows": [_r([getattr(r, c) for c, _ in cols], 4) for r in rows]}


def _series(values: dict[str, dict[str, list]], keys: Sequence[str]) -> dict:
    return {m: {k: _r(v.get(k, []), 4) for k in keys} for m, v in values.items()}


@dataclass(frozen=True)
class HandJob:
    """One hand of a study report, to gather on any worker (picklable): what
    :func:`hand_data` takes.

    Attributes
    ----------
    subject, side : str
    trials : tuple of str
        The hand's repetitions (paths, as the study recorded them).
    labels : dict
        The marker map's labels.
    models : dict of str to FitResult
        Approach → model, in the study's order of approaches.
    truth : dict or None
        The hand's true model (a phantom study).
    max_points : int
    """

    subject: str
    side: str
    trials: tuple[str, ...]
    labels: dict
    models: dict
    truth: dict | None
    max_points: int = MAX_POINTS_PER_REP

    @property
    def key(self) -> str:
        return f"{self.subject}_{self.side}"


def hand_job_data(job: HandJob) -> dict:
    """:func:`hand_data` of one :class:`HandJob` (what a worker runs)."""
    return hand_data(job.models, list(job.trials), MarkerMap(labels=job.labels),
                     subject=job.subject, side=job.side, truth=job.truth,
                     max_points=job.max_points)


@dataclass(frozen=True)
class StudyInputs:
    """What a study report is gathered from, read once (:func:`study_inputs`).

    Attributes
    ----------
    out : Path
        The study output folder.
    spec : dict
        ``study.json``.
    methods : list of str
        The study's approaches that have a model.
    manifest : Path
    truth : dict
        Hand key → true model (empty unless a phantom study).
    jobs : list of HandJob
        One per hand with a model, in manifest order.
    """

    out: Path
    spec: dict
    methods: list[str]
    manifest: Path
    truth: dict[str, dict]
    jobs: list[HandJob]

    @property
    def models(self) -> dict[str, dict[str, FitResult]]:
        """Hand key → approach → model."""
        return {j.key: j.models for j in self.jobs}


def study_inputs(outdir: str | os.PathLike, *,
                 max_points: int = MAX_POINTS_PER_REP) -> StudyInputs:
    """Read a study output folder for its report: ``study.json``, the models, the truth.

    Raises
    ------
    InputError
        If the folder holds no ``study.json`` or no model of any hand.
    """
    from cmcfit.studyfolder import StudyFolder

    out = Path(outdir)
    folder = StudyFolder(out)
    spec_path = folder.spec
    if not spec_path.is_file():
        raise InputError(out, "not a study output (no study.json); run `cmcfit study` first")
    spec = read_json(spec_path)
    methods = list(spec.get("methods", []))
    manifest = Path(spec.get("manifest", out / "study.toml"))
    truth = _read_truth(manifest)
    jobs = []
    for h in spec.get("hands", []):
        key = f"{h['subject']}_{h['side']}"
        by_method = {}
        for method in methods:
            p = folder.model(h["subject"], h["side"], method)
            if p.is_file():
                by_method[method] = FitResult.from_dict(read_json(p), source=str(p))
        if not by_method:
            log.warning("report: no model of %s in %s", key, folder.models)
            continue
        jobs.append(HandJob(subject=h["subject"], side=h["side"],
                            trials=tuple(h.get("trials", [])), labels=h.get("map", {}),
                            models=by_method, truth=truth.get(key), max_points=max_points))
    if not jobs:
        raise InputError(folder.models, "no fitted hand to report (the study has no models)")
    methods = [m for m in methods if any(m in j.models for j in jobs)]
    return StudyInputs(out=out, spec=spec, methods=methods, manifest=manifest, truth=truth,
                       jobs=jobs)


def study_data(outdir: str | os.PathLike, *, max_points: int = MAX_POINTS_PER_REP) -> dict:
    """Gather a study output folder for the report.

    Parameters
    ----------
    outdir : path-like
        A ``cmcfit study`` output: ``study.json``, ``models/``, the tables.
    max_points : int
        Most points per repetition of a time series.

    Returns
    -------
    dict
        JSON-ready: ``kind`` ("study"), ``title``, ``meta``, ``methods``, ``primary`` (the
        approach shown first, :func:`primary_method`), ``colors``,
        ``tables`` (summary, Tables II–IV, every hand, and the truth comparison of a phantom
        study), ``verdict_counts`` (approach → hands per verdict) and ``verdict_note`` (how
        the tables treat flagged hands), ``cohort`` (mean axes with cone half-angles, reference markers),
        ``distributions`` and ``repeatability`` (values per approach and hand), ``hands`` (one
        :func:`hand_data` per hand, manifest order).

    Raises
    ------
    InputError
        If the folder holds no ``study.json`` or no model of any hand.

    Notes
    -----
    The same as :func:`study_inputs`, :func:`hand_job_data` of each job (the per-hand work,
    which the report runs on workers) and :func:`assemble_study_data`.
    """
    inputs = study_inputs(outdir, max_points=max_points)
    return assemble_study_data(inputs, [hand_job_data(j) for j in inputs.jobs])


def cohort_data(inputs: StudyInputs) -> dict:
    """The part of :func:`study_data` that needs the models only (not the hands' trials):
    ``kind``, ``title``, ``meta``, ``methods``, ``primary``, ``colors``, ``tables``,
    ``verdict_counts``, ``verdict_note``, ``distributions``, ``repeatability``."""
    from cmcfit.studyfolder import TABLES
    from cmcfit.tables import TABLE_BUILDERS, VERDICT_NOTE, hand_rows, verdict_counts

    out, spec, methods, truth = inputs.out, inputs.spec, inputs.methods, inputs.truth
    models = inputs.models
    all_models = [m for by in models.values() for m in by.values()]
    # the tables are built from the model files by the study's own functions (the same numbers
    # as the CSV and Markdown files of the study)
    rows = hand_rows(all_models)
    tables = [t for t in (_dict_table(TABLE_BUILDERS[stem](rows, methods), TABLES[stem], stem)
                          for stem in _TABLE_ORDER) if t is not None]
    tables.append(_hand_table(rows, methods))
    if truth:
        tables.append(truth_comparison(models, truth))

    dist: dict[str, dict[str, list]] = {}
    rep: dict[str, dict[str, list]] = {}
    labels: dict[str, list[str]] = {}
    for r in rows:
        d = dist.setdefault(r.method, {})
        for k, *_ in DISTRIBUTIONS:
            d.setdefault(k, []).append(getattr(r, k))
        labels.setdefault(r.method, []).append(_label(r.subject, r.side))
        e = rep.setdefault(r.method, {})
        for k, *_ in REPEATABILITY:
            e.setdefault(k, []).append(getattr(r, k))
    if truth:
        tvals: dict[str, list] = {k: [] for k, *_ in DISTRIBUTIONS}
        for key in models:
            t = truth.get(key)
            if t is None:
                continue
            tvals["rom_fe_deg"].append(t["rom_deg"]["fe"])
            tvals["rom_aa_deg"].append(t["rom_deg"]["aa"])
            tvals["rom_ps_deg"].append(t["rom_deg"]["ps"])
            tvals["d_mm"].append(t["d_mm"])
            tvals["skew_deg"].append(t["skew_deg"])
            labels.setdefault("truth", []).append(_label(t["subject"], t["side"]))
        tvals["rms_mm"] = []
        dist["truth"] = tvals

    return {
        "kind": "study",
        "title": f"cmcfit study: {len(inputs.jobs)} hands, {len(methods)} approaches",
        "meta": {"outdir": str(out.resolve()), "manifest": str(inputs.manifest),
                 "search": spec.get("search"), "seed": spec.get("seed"),
                 "weights": spec.get("weights"), "phantom": bool(truth),
                 "version": _version()},
        "methods": methods, "primary": primary_method(methods) if methods else None,
        "colors": METHOD_COLORS,
        "tables": tables,
        "verdict_counts": verdict_counts(rows, methods), "verdict_note": VERDICT_NOTE,
        "distributions": {"quantities": [list(q) for q in DISTRIBUTIONS],
                          "series": _series(dist, [k for k, *_ in DISTRIBUTIONS]),
                          "labels": labels},
        "repeatability": {"quantities": [list(q) for q in REPEATABILITY],
                          "series": _series(rep, [k for k, *_ in REPEATABILITY])},
    }


def assemble_study_data(inputs: StudyInputs, hands: list[dict],
                        cohort: dict | None = None) -> dict:
    """:func:`study_data` from its inputs and the gathered hands (:func:`hand_job_data` of
    each of ``inputs.jobs``, in order); ``cohort`` is :func:`cohort_data` when already made."""
    part = cohort if cohort is not None else cohort_data(inputs)
    table2 = next((t for t in part["tables"] if t["id"] == "table2_axes"), None)
    data = {k: part[k] for k in ("kind", "title", "meta", "methods", "primary", "colors",
                                 "tables", "verdict_counts", "verdict_note")}
    data["cohort"] = _cohort(hands, inputs.models, inputs.methods, table2)
    data["distributions"] = part["distributions"]
    data["repeatability"] = part["repeatability"]
    data["hands"] = hands
    return data


def single_hand_data(result: FitResult | dict, trials: Sequence[Trial | str | os.PathLike],
                     marker_map: MarkerMap, *, side: str | None = None) -> dict:
    """The page data of one fitted hand (``cmcfit fit --report``); see :func:`study_data`."""
    result = _as_result(result, "the fitted hand")
    method = result.model.method
    hand = hand_data({method: result}, trials, marker_map, side=side)
    u = result.uncertainty
    cone = result.cone

    def half(a: str) -> float:
        if cone is not None:  # the calibrated cones (cmcfit.fitting.cone)
            return _r(cone.half_angle_deg(a.lower()), 2)
        return 0.0 if u is None else _r(getattr(u, a.lower()).half_angle_deg, 2)

    axes = [{"method": method, "axis": a, "n": 1,
             "point": hand["geometry"]["axes"][0][f"{a.lower()}_point"],
             "dir": hand["geometry"]["axes"][0][f"{a.lower()}_dir"],
             "half_angle_deg": half(a), "frame": "hand TCS"} for a in ("FE", "AA")]
    if cone is not None or u is not None:  # drawn about the estimate
        what = (f"calibrated {100 * cone.level:g} % cones" if cone is not None
                else f"bootstrap {100 * u.level:g} % cones")  # type: ignore[union-attr]
        for a in axes:
            a["cone"] = what
    names = [Path(t.source if isinstance(t, Trial) else t).name for t in trials]
    return {
        "kind": "hand",
        "title": f"cmcfit: {hand['label']} ({method}), {' + '.join(names)}",
        "meta": {"trials": [str(getattr(t, "source", t)) for t in trials],
                 "version": _version(), "phantom": False},
        "methods": [method], "primary": method, "colors": METHOD_COLORS,
        "tables": ([] if cone is None else [_cone_table(cone)])
                  + ([] if u is None else [_uncertainty_table(u)]),
        "cohort": {"hand_markers": hand["geometry"]["hand_markers"],
                   "thumb_markers": hand["geometry"]["thumb_markers"], "means": axes},
        "distributions": None, "repeatability": None,
        "hands": [hand],
    }


def _cone_table(cone: Any) -> dict:
    """The calibrated cones of one fit as a page table: each axis's half-angle and its terms."""
    names = ("bias", "artifact", "between", "two_dof", "bootstrap")
    cols = [n for n in names if any(n in cone.parts.get(a, {}) for a in ("fe", "aa"))]
    label = {"bias": "method bias", "artifact": "artifact (rms)",
             "between": "between repetitions", "two_dof": "2-DOF check",
             "bootstrap": "bootstrap"}
    return {"id": "cone",
            "title": f"Calibrated {100 * cone.level:g} % cones ({cone.method}, "
                     f"{cone.basis}): measured against the true axis of phantom hands "
                     "(docs/validation.md has the share they hold per method and level); "
                     "half-angle and the terms it is made of, deg",
            "columns": [{"name": "axis"}, {"name": "half-angle (deg)", "fmt": 1},
                        *({"name": label[n], "fmt": 1} for n in cols)],
            "rows": [[a.upper(), _r(cone.half_angle_deg(a), 2),
                      *(_r(cone.parts.get(a, {}).get(n, float("nan")), 2) for n in cols)]
                     for a in ("fe", "aa")]}


def _uncertainty_table(u: Any) -> dict:
    """The bootstrap of one fit as a page table (cone half-angles and intervals)."""
    rows = [("FE axis cone half-angle (deg)", u.fe.half_angle_deg, None),
            ("AA axis cone half-angle (deg)", u.aa.half_angle_deg, None),
            ("d (mm)", *u.d_mm), ("skew (deg)", *u.skew_deg),
            *((f"RoM {k.upper()} (deg)", *u.rom_deg[k]) for k in ("fe", "aa", "ps")),
            ("replicates in a different basin (share)", u.other_basin, None)]
    pct = f"{100 * u.level:g} %"
    return {"id": "uncertainty",
            "title": f"Bootstrap ({u.n - u.n_failed} moving-block replicates, {u.block_s:g} s "
                     f"blocks): {pct} cones and intervals",
            "columns": [{"name": "quantity"}, {"name": f"value or {pct} low", "fmt": 2},
                        {"name": f"{pct} high", "fmt": 2}],
            "rows": [[q, _r(lo, 4), None if hi is None else _r(hi, 4)] for q, lo, hi in rows]}


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("cmcfit")
    except PackageNotFoundError:  # pragma: no cover - running from a source tree
        return "unknown"


def to_json(data: dict) -> str:
    """Compact JSON for embedding in a page (``</`` escaped so it cannot end the script)."""
    text = json.dumps(data, separators=(",", ":"), allow_nan=False, ensure_ascii=False)
    return text.replace("</", "<\\/")
