"""The paper's tables from fitted hands: one row per hand and approach, Tables II–IV, the summary,
and the published values they are held against (Chang & Pollard 2008, §III).

Pure functions of :class:`~cmcfit.model.FitResult` objects and of rows; nothing here reads or
writes files (the study writes them: :func:`cmcfit.study.build_tables`), so that the report uses
the same functions without the study's orchestration.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cmcfit.model import FitResult
from cmcfit.presets import COONEY
from cmcfit.stats import describe, fold_to_hemisphere, line_angle_deg, spherical_mean

__all__ = [
    "PAPER",
    "REPEATABILITY_THRESHOLDS",
    "VERDICT_NOTE",
    "hand_rows",
    "methods_present",
    "summary_rows",
    "table2_axes",
    "table3_rom",
    "table4_repeatability",
    "verdict_counts",
]

#: How the tables treat flagged hands (docs/verdict.md, "Verdicts in a study").
VERDICT_NOTE = ("Tables II-IV and the summary are over all hands, as in the paper, whatever "
                "their verdict; the summary's n_warning and n_unreliable columns count the "
                "hands flagged per approach (hands.csv: verdict and reasons of each).")

#: Thresholds of Table IV: (quantity, unit, strict, loose).
REPEATABILITY_THRESHOLDS = (("fe", "deg", 5.0, 10.0), ("aa", "deg", 5.0, 10.0),
                            ("skew", "deg", 1.0, 5.0), ("d", "mm", 0.5, 1.0))

#: Published values (Chang & Pollard 2008) set beside the tables in summary.md.
PAPER = {
    "rom_deg": "FE 76, AA 43, PS 23 (PS at most 34 with the anatomy cost; mean >= 28 and "
               "max >= 49 with the other approaches)",
    "d_mm": "4.6 ± 1.2 (anatomy)",
    "skew_deg": "87 ± 17 (anatomy)",
    "rms_mm": "anatomy 2.4, constant 2.2, recon3 1.9, recon2 2.0",
    "fe_distal": "FE axis distal to the AA axis in 0 % of hands with the anatomy cost, against "
                 "10 %, 35 % and 67 % with the other approaches",
    "deviation_deg": "mean axis deviation 9 (FE) and 22 (AA) with the anatomy cost",
}


def hand_rows(models: list[FitResult]) -> list[dict]:
    """One row per hand and approach (``hands.csv``); the models are of a study (with
    :attr:`~cmcfit.model.FitResult.study`)."""
    rows = []
    for m in models:
        jm = m.model
        fe, aa = jm.fe_axis, jm.aa_axis
        subject = m.study.subject if m.study is not None else ""
        row = {"subject": subject, "side": jm.side, "method": jm.method,
               "fe_x": fe[0], "fe_y": fe[1], "fe_z": fe[2],
               "aa_x": aa[0], "aa_y": aa[1], "aa_z": aa[2],
               "d_mm": jm.d_mm, "skew_deg": m.skew_deg,
               "rom_fe_deg": m.rom_deg.fe, "rom_aa_deg": m.rom_deg.aa,
               "rom_ps_deg": m.rom_deg.ps, "rms_mm": m.rms_mm,
               "rms_2dof_mm": m.rms_2dof_mm, "cost_total": m.cost["total"],
               "cost_ps": m.cost["ps"], "cost_rom": m.cost["rom"],
               "cost_d": m.cost["d"], "n_samples": m.n_samples,
               "cv_choice": m.cross_validation.choice + 1,
               "verdict": m.quality.verdict if m.quality is not None else "",
               "reasons": ";".join(m.quality.codes) if m.quality is not None else ""}
        reps = m.repetitions
        for i, r in enumerate(reps[:2], start=1):
            for k, v in zip("xyz", r.fe_axis):
                row[f"rep{i}_fe_{k}"] = v
            for k, v in zip("xyz", r.aa_axis):
                row[f"rep{i}_aa_{k}"] = v
            row[f"rep{i}_d_mm"] = r.d_mm
            row[f"rep{i}_skew_deg"] = r.skew_deg
            row[f"rep{i}_cost_total"] = r.cost["total"]
        if len(reps) == 2:
            a, b = reps
            row["diff_fe_deg"] = float(line_angle_deg(np.asarray(a.fe_axis),
                                                      np.asarray(b.fe_axis)))
            row["diff_aa_deg"] = float(line_angle_deg(np.asarray(a.aa_axis),
                                                      np.asarray(b.aa_axis)))
            row["diff_skew_deg"] = abs(a.skew_deg - b.skew_deg)
            row["diff_d_mm"] = abs(a.d_mm - b.d_mm)
        rows.append(row)
    return rows


def methods_present(methods: Sequence[str], rows: list[dict]) -> list[str]:
    """The approaches of ``methods`` that have a row, in that order."""
    have = {r["method"] for r in rows}
    return [m for m in methods if m in have]


def table2_axes(rows: list[dict], methods: list[str]) -> list[dict]:
    """Per approach and axis: the spherical mean, its angle to the constant preset, deviations."""
    out = []
    for method in methods:
        sel = [r for r in rows if r["method"] == method]
        for axis, ref in (("FE", COONEY.fe_hand), ("AA", COONEY.aa_thumb)):
            k = axis.lower()
            v = fold_to_hemisphere(np.array([[r[f"{k}_x"], r[f"{k}_y"], r[f"{k}_z"]]
                                             for r in sel]), ref)
            mean = spherical_mean(v)
            dev = line_angle_deg(v, mean)
            out.append({"method": method, "axis": axis, "n": len(sel),
                        "mean_x": mean[0], "mean_y": mean[1], "mean_z": mean[2],
                        "angle_to_constant_deg": float(line_angle_deg(mean, ref)),
                        "mean_deviation_deg": float(dev.mean()),
                        "max_deviation_deg": float(dev.max())})
    return out


def table3_rom(rows: list[dict], methods: list[str]) -> list[dict]:
    """Per approach: FE, AA, PS range of motion (mean, SD, min, max), degrees."""
    out = []
    for method in methods:
        sel = [r for r in rows if r["method"] == method]
        row: dict = {"method": method, "n": len(sel)}
        for dof in ("fe", "aa", "ps"):
            s = describe(np.array([r[f"rom_{dof}_deg"] for r in sel]))
            for stat in ("mean", "sd", "min", "max"):
                row[f"{dof}_{stat}_deg"] = s[stat]
        out.append(row)
    return out


def table4_repeatability(rows: list[dict], methods: list[str]) -> list[dict]:
    """Per approach: share of hands whose repetitions agree within thresholds; mean |diff|."""
    out = []
    for method in methods:
        sel = [r for r in rows if r["method"] == method and "diff_fe_deg" in r]
        row: dict = {"method": method, "n": len(sel)}
        for q, unit, strict, loose in REPEATABILITY_THRESHOLDS:
            diffs = np.array([r[f"diff_{q}_{unit}"] for r in sel])
            for thr in (strict, loose):
                row[f"{q}_within_{thr:g}{unit}"] = float(np.mean(diffs <= thr)) if sel else np.nan
            row[f"{q}_mean_abs_diff_{unit}"] = float(diffs.mean()) if sel else np.nan
        out.append(row)
    return out


def verdict_counts(rows: list[dict], methods: list[str]) -> dict[str, dict[str, int]]:
    """Per approach: how many hands have each verdict (``ok``, ``warning``, ``unreliable``;
    ``none`` for a model written before verdicts existed)."""
    out: dict[str, dict[str, int]] = {}
    for method in methods:
        counts = {"ok": 0, "warning": 0, "unreliable": 0}
        for r in rows:
            if r["method"] == method:
                v = r.get("verdict") or "none"
                counts[v] = counts.get(v, 0) + 1
        out[method] = counts
    return out


def summary_rows(rows: list[dict], methods: list[str]) -> list[dict]:
    """Per approach: hands, how many were flagged (``warning``) or ``unreliable``, share with
    the FE axis distal to the AA axis (d < 0), means (over all hands)."""
    out = []
    for method in methods:
        sel = [r for r in rows if r["method"] == method]
        d = np.array([r["d_mm"] for r in sel])
        skew = describe(np.array([r["skew_deg"] for r in sel]))
        dd = describe(d)
        verdicts = [r.get("verdict", "") for r in sel]
        out.append({"method": method, "n": len(sel),
                    "n_warning": verdicts.count("warning"),
                    "n_unreliable": verdicts.count("unreliable"),
                    "fe_distal_share": float(np.mean(d < 0)),
                    "rms_mean_mm": float(np.mean([r["rms_mm"] for r in sel])),
                    "rms_2dof_mean_mm": float(np.mean([r["rms_2dof_mm"] for r in sel])),
                    "d_mean_mm": dd["mean"], "d_sd_mm": dd["sd"],
                    "skew_mean_deg": skew["mean"], "skew_sd_deg": skew["sd"],
                    "cost_mean": float(np.mean([r["cost_total"] for r in sel]))})
    return out
