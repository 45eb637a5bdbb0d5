"""The paper's tables from fitted hands: one row per hand and approach, Tables II–IV, the summary,
and the published values they are held against (Chang & Pollard 2008, §III).

Pure functions of :class:`~cmcfit.model.FitResult` objects and of rows; nothing here reads or
writes files (the study writes them: :func:`cmcfit.study.build_tables`), so that the report uses
the same functions without the study's orchestration.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from cmcfit.model import FitResult
from cmcfit.presets import COONEY
from cmcfit.results import PUBLISHED_RMS_MM, RangeOfMotion
from cmcfit.stats import describe, fold_to_hemisphere, line_angle_deg, spherical_mean

__all__ = [
    "PAPER",
    "REPEATABILITY_THRESHOLDS",
    "TABLE_BUILDERS",
    "VERDICT_NOTE",
    "HandRow",
    "axis_columns",
    "hand_rows",
    "methods_present",
    "rom_columns",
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
    "rms_mm": ", ".join(f"{k} {v:.1f}" for k, v in PUBLISHED_RMS_MM.items()),
    "fe_distal": "FE axis distal to the AA axis in 0 % of hands with the anatomy cost, against "
                 "10 %, 35 % and 67 % with the other approaches",
    "deviation_deg": "mean axis deviation 9 (FE) and 22 (AA) with the anatomy cost",
}


def axis_columns(fe: Sequence[float] | np.ndarray, aa: Sequence[float] | np.ndarray,
                 prefix: str = "") -> dict[str, float]:
    """The columns of two axes: ``fe_x`` … ``aa_z`` (with ``prefix``, e.g. ``rep1_``)."""
    return {f"{prefix}{name}_{k}": v for name, axis in (("fe", fe), ("aa", aa))
            for k, v in zip("xyz", axis)}


def rom_columns(rom: RangeOfMotion) -> dict[str, float]:
    """The columns of a range of motion: ``rom_fe_deg``, ``rom_aa_deg``, ``rom_ps_deg``."""
    return {"rom_fe_deg": rom.fe, "rom_aa_deg": rom.aa, "rom_ps_deg": rom.ps}


@dataclass(frozen=True)
class HandRow:
    """One hand fitted with one approach: the one definition of the columns of ``hands.csv``
    (the fields, in order), which the tables, the report and the summaries read.

    Axes are unit vectors (FE in the hand TCS, AA in the thumb TCS); the ``rep1_`` and
    ``rep2_`` columns are those of each repetition fitted alone, the ``diff_`` columns how far
    the two repetitions are apart (None, and not written, for a hand with fewer repetitions).
    """

    subject: str
    side: str
    method: str
    fe_x: float
    fe_y: float
    fe_z: float
    aa_x: float
    aa_y: float
    aa_z: float
    d_mm: float
    skew_deg: float
    rom_fe_deg: float
    rom_aa_deg: float
    rom_ps_deg: float
    rms_mm: float
    rms_2dof_mm: float
    cost_total: float
    cost_ps: float
    cost_rom: float
    cost_d: float
    n_samples: int
    cv_choice: int
    verdict: str
    reasons: str
    rep1_fe_x: float | None = None
    rep1_fe_y: float | None = None
    rep1_fe_z: float | None = None
    rep1_aa_x: float | None = None
    rep1_aa_y: float | None = None
    rep1_aa_z: float | None = None
    rep1_d_mm: float | None = None
    rep1_skew_deg: float | None = None
    rep1_cost_total: float | None = None
    rep2_fe_x: float | None = None
    rep2_fe_y: float | None = None
    rep2_fe_z: float | None = None
    rep2_aa_x: float | None = None
    rep2_aa_y: float | None = None
    rep2_aa_z: float | None = None
    rep2_d_mm: float | None = None
    rep2_skew_deg: float | None = None
    rep2_cost_total: float | None = None
    diff_fe_deg: float | None = None
    diff_aa_deg: float | None = None
    diff_skew_deg: float | None = None
    diff_d_mm: float | None = None

    @classmethod
    def from_result(cls, m: FitResult) -> HandRow:
        """The row of a fitted hand (of a study: with :attr:`~cmcfit.model.FitResult.study`)."""
        jm = m.model
        row: dict[str, Any] = {
            "subject": m.study.subject if m.study is not None else "", "side": jm.side,
            "method": jm.method, **axis_columns(jm.fe_axis, jm.aa_axis), "d_mm": jm.d_mm,
            "skew_deg": m.skew_deg, **rom_columns(m.rom_deg), "rms_mm": m.rms_mm,
            "rms_2dof_mm": m.rms_2dof_mm, "cost_total": m.cost["total"],
            "cost_ps": m.cost["ps"], "cost_rom": m.cost["rom"], "cost_d": m.cost["d"],
            "n_samples": m.n_samples, "cv_choice": m.cross_validation.choice + 1,
            "verdict": m.quality.verdict if m.quality is not None else "",
            "reasons": ";".join(m.quality.codes) if m.quality is not None else ""}
        reps = m.repetitions
        for i, r in enumerate(reps[:2], start=1):
            row |= axis_columns(r.fe_axis, r.aa_axis, prefix=f"rep{i}_")
            row |= {f"rep{i}_d_mm": r.d_mm, f"rep{i}_skew_deg": r.skew_deg,
                    f"rep{i}_cost_total": r.cost["total"]}
        if len(reps) == 2:
            a, b = reps
            row["diff_fe_deg"] = float(line_angle_deg(np.asarray(a.fe_axis),
                                                      np.asarray(b.fe_axis)))
            row["diff_aa_deg"] = float(line_angle_deg(np.asarray(a.aa_axis),
                                                      np.asarray(b.aa_axis)))
            row["diff_skew_deg"] = abs(a.skew_deg - b.skew_deg)
            row["diff_d_mm"] = abs(a.d_mm - b.d_mm)
        return cls(**row)

    @property
    def repeatable(self) -> bool:
        """Both repetitions were fitted (the ``diff_`` columns are set)."""
        return self.diff_fe_deg is not None

    def axis(self, name: str) -> np.ndarray:
        """The ``fe`` or ``aa`` axis, shape (3,)."""
        return np.array([getattr(self, f"{name}_{k}") for k in "xyz"])

    def to_dict(self) -> dict[str, Any]:
        """The row of ``hands.csv`` (the repetitions' columns only where they are set)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        return {k: v for k, v in out.items()
                if v is not None or not k.startswith(("rep1_", "rep2_", "diff_"))}


def hand_rows(models: list[FitResult]) -> list[HandRow]:
    """One row per hand and approach (``hands.csv``); the models are of a study (with
    :attr:`~cmcfit.model.FitResult.study`)."""
    return [HandRow.from_result(m) for m in models]


def methods_present(methods: Sequence[str], rows: list[HandRow]) -> list[str]:
    """The approaches of ``methods`` that have a row, in that order."""
    have = {r.method for r in rows}
    return [m for m in methods if m in have]


def table2_axes(rows: list[HandRow], methods: list[str]) -> list[dict]:
    """Per approach and axis: the spherical mean, its angle to the constant preset, deviations."""
    out = []
    for method in methods:
        sel = [r for r in rows if r.method == method]
        for axis, ref in (("FE", COONEY.fe_hand), ("AA", COONEY.aa_thumb)):
            v = fold_to_hemisphere(np.array([r.axis(axis.lower()) for r in sel]), ref)
            mean = spherical_mean(v)
            dev = line_angle_deg(v, mean)
            out.append({"method": method, "axis": axis, "n": len(sel),
                        "mean_x": mean[0], "mean_y": mean[1], "mean_z": mean[2],
                        "angle_to_constant_deg": float(line_angle_deg(mean, ref)),
                        "mean_deviation_deg": float(dev.mean()),
                        "max_deviation_deg": float(dev.max())})
    return out


def table3_rom(rows: list[HandRow], methods: list[str]) -> list[dict]:
    """Per approach: FE, AA, PS range of motion (mean, SD, min, max), degrees."""
    out = []
    for method in methods:
        sel = [r for r in rows if r.method == method]
        row: dict = {"method": method, "n": len(sel)}
        for dof in ("fe", "aa", "ps"):
            s = describe(np.array([getattr(r, f"rom_{dof}_deg") for r in sel]))
            for stat in ("mean", "sd", "min", "max"):
                row[f"{dof}_{stat}_deg"] = s[stat]
        out.append(row)
    return out


def table4_repeatability(rows: list[HandRow], methods: list[str]) -> list[dict]:
    """Per approach: share of hands whose repetitions agree within thresholds; mean |diff|."""
    out = []
    for method in methods:
        sel = [r for r in rows if r.method == method and r.repeatable]
        row: dict = {"method": method, "n": len(sel)}
        for q, unit, strict, loose in REPEATABILITY_THRESHOLDS:
            diffs = np.array([getattr(r, f"diff_{q}_{unit}") for r in sel])
            for thr in (strict, loose):
                row[f"{q}_within_{thr:g}{unit}"] = float(np.mean(diffs <= thr)) if sel else np.nan
            row[f"{q}_mean_abs_diff_{unit}"] = float(diffs.mean()) if sel else np.nan
        out.append(row)
    return out


def verdict_counts(rows: list[HandRow], methods: list[str]) -> dict[str, dict[str, int]]:
    """Per approach: how many hands have each verdict (``ok``, ``warning``, ``unreliable``;
    ``none`` for a model written before verdicts existed)."""
    out: dict[str, dict[str, int]] = {}
    for method in methods:
        counts = {"ok": 0, "warning": 0, "unreliable": 0}
        for r in rows:
            if r.method == method:
                v = r.verdict or "none"
                counts[v] = counts.get(v, 0) + 1
        out[method] = counts
    return out


def summary_rows(rows: list[HandRow], methods: list[str]) -> list[dict]:
    """Per approach: hands, how many were flagged (``warning``) or ``unreliable``, share with
    the FE axis distal to the AA axis (d < 0), means (over all hands)."""
    out = []
    for method in methods:
        sel = [r for r in rows if r.method == method]
        d = np.array([r.d_mm for r in sel])
        skew = describe(np.array([r.skew_deg for r in sel]))
        dd = describe(d)
        verdicts = [r.verdict for r in sel]
        out.append({"method": method, "n": len(sel),
                    "n_warning": verdicts.count("warning"),
                    "n_unreliable": verdicts.count("unreliable"),
                    "fe_distal_share": float(np.mean(d < 0)),
                    "rms_mean_mm": float(np.mean([r.rms_mm for r in sel])),
                    "rms_2dof_mean_mm": float(np.mean([r.rms_2dof_mm for r in sel])),
                    "d_mean_mm": dd["mean"], "d_sd_mm": dd["sd"],
                    "skew_mean_deg": skew["mean"], "skew_sd_deg": skew["sd"],
                    "cost_mean": float(np.mean([r.cost_total for r in sel]))})
    return out


#: The function that builds each table of :data:`cmcfit.studyfolder.TABLES` from the rows.
TABLE_BUILDERS = {"table2_axes": table2_axes, "table3_rom": table3_rom,
                  "table4_repeatability": table4_repeatability, "summary": summary_rows}
