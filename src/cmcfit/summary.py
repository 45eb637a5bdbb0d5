"""Plain-text summaries for the terminal: one fit, and a phantom cohort against its truth.

The command line prints these lines as they are; nothing here prints or writes files.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from cmcfit.model import FitResult
from cmcfit.studyfolder import StudyFolder

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.results import Quality
    from cmcfit.tables import HandRow

__all__ = ["count", "fit_summary_lines", "study_verdict_lines", "truth_lines", "verdict_count_lines",
           "verdict_lines"]


def count(n: int, noun: str) -> str:
    """``1 subject``, ``2 subjects``: a count with its noun in the right number."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _fmt_vec(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:+.4f}" for x in v) + "]"


def _where(r) -> str:
    if r.repetition is not None:
        return f"repetition {r.repetition}"
    return "the reported model" if r.message.startswith("the reported model") else "the fit"


def verdict_lines(q: Quality | None, *, verbose: bool = False) -> list[str]:
    """The verdict on a fit (:attr:`FitResult.quality`): each reason code once, the worst
    first (``WARNING`` and ``UNRELIABLE`` in capitals, so that they are seen without reading
    the numbers), the repetitions it was found in listed inside it, and ``next step: …`` last.
    ``verbose``: every reason's line and its advice."""
    if q is None:
        return ["  verdict: none (a model file written before verdicts existed)"]
    step = [f"  next step: {q.next_step}"] if q.next_step else []
    if q.verdict == "ok" and not q.reasons:
        return ["  verdict: ok", *(step if verbose else [])]
    groups = q.grouped()
    n = len(groups)
    lines = [(f"  verdict: {q.verdict.upper()} ({n} reason{'s' if n != 1 else ''}; "
              "docs/verdict.md)")]
    for code, rs in groups:
        severity = rs[0].severity.upper()
        if verbose:
            for r in rs:
                lines.append(f"    {severity} {code}: {r.message}")
                if r.advice:
                    lines.append(f"      advice: {r.advice}")
            continue
        where = list(dict.fromkeys(_where(r) for r in rs))
        inside = f" ({', '.join(where)})" if len(rs) > 1 else ""
        lines.append(f"    {severity} {code}{inside}: {rs[0].message}")
    return lines + step


def verdict_count_lines(rows: list[HandRow], methods: Sequence[str]) -> list[str]:
    """Per approach, how many hands are ok, flagged (warning) or unreliable (rows:
    :func:`cmcfit.tables.hand_rows`), and how the tables treat them."""
    from cmcfit.tables import VERDICT_NOTE, verdict_counts

    counts = verdict_counts(rows, list(methods))
    lines = ["Verdicts (hands per approach):"]
    width = max([9, *(len(m) + 1 for m in counts)])  # the names in one column
    for method, c in counts.items():
        extra = f", {c['none']} without a verdict" if c.get("none") else ""
        lines.append(f"  {method:<{width}} {c['ok']} ok, {c['warning']} warning, "
                     f"{c['unreliable']} unreliable{extra}")
    lines.append(f"  {VERDICT_NOTE}")
    return lines


def study_verdict_lines(study_dir: Path, methods: Sequence[str]) -> list[str]:
    """:func:`verdict_count_lines` of a study output folder (its ``models/``)."""
    from cmcfit.io.results import read_json
    from cmcfit.tables import hand_rows

    models = [FitResult.from_dict(read_json(p), source=str(p))
              for p in sorted(StudyFolder(study_dir).models.glob("*.json"))]
    return verdict_count_lines(hand_rows(models), methods)


def _joint_lines(result: FitResult) -> list[str]:
    """A joint fit's lines: one search over both repetitions; a two-stage fit's checks."""
    j = result.joint
    if j is None:
        return []
    out = [(f"  {result.model.method}: one search over both repetitions' samples; each "
           "repetition's own fit kept as a diagnostic")]
    c = j.checks
    if c is not None:
        out.append(f"  two-stage checks: AA axis {c.aa_to_two_dof_deg:.1f} deg from the 2-DOF "
                   f"reconstruction over both axes; the repetitions' own answers FE "
                   f"{c.fe_apart_deg:.1f} deg, AA {c.aa_apart_deg:.1f} deg apart")
    return out


def _cone_lines(result: FitResult) -> list[str]:
    """The calibrated cones: how far from the truth the axes can be (docs/validation.md)."""
    cone = result.cone
    if cone is None:
        return []
    widest = {a: cone.widest_term(a) for a in ("fe", "aa")}
    return [(f"  calibrated {100 * cone.level:g} % cones ({cone.basis}): FE {cone.fe_deg:.1f} "
             f"deg (widest term: {widest['fe']}), AA {cone.aa_deg:.1f} deg (widest term: "
             f"{widest['aa']})")]


def fit_summary_lines(result: FitResult, *, label: str = "", verbose: bool = False) -> list[str]:
    """Human summary of a fit: the verdict first, then axes, separation, skew, ranges, cost,
    search, warnings."""
    from cmcfit.fitting.conditioning import describe  # light: numpy and fitting.motion only

    m = result.model
    rom = result.rom_deg
    c = result.cost
    where = "distal to" if m.d_mm >= 0 else "proximal to"
    reps = result.repetitions
    opt = result.optimizer
    agree = ", ".join(f"{r.restarts_agreeing}/{len(r.restarts)}" for r in reps)
    basins = ", ".join(str(b) for b in opt.basins_within_1pct)
    flipped = sum(int(((r.conditioning.segments if r.conditioning is not None else None) or {})
                      .get("jumps", {}).get("n_dropped", 0)) for r in reps)
    damaged = sum(len(r.conditioning.damaged_rows) if r.conditioning is not None else 0
                  for r in reps)
    parts = [f"{result.n_dropped - flipped - damaged} for missing markers"]
    if flipped:
        parts.append(f"{flipped} in flipped runs of the thumb frame")
    if damaged:
        parts.append(f"{count(damaged, 'damaged row')} of the file")
    why = "for missing markers" if len(parts) == 1 else f"({', '.join(parts)})"
    lines = [
        (f"{label}{m.side} hand{' (mirrored)' if m.mirrored else ''}: {result.n_samples} "
         f"samples from {count(len(reps), 'repetition')}, {result.n_dropped} dropped {why}"),
        *verdict_lines(result.quality, verbose=verbose),
        f"  FE axis (hand TCS):  {_fmt_vec(m.fe_axis)}",
        f"  AA axis (thumb TCS): {_fmt_vec(m.aa_axis)}",
        *_cone_lines(result),
        f"  d = {m.d_mm:.2f} mm (AA axis {where} the FE axis), skew = {result.skew_deg:.1f} deg",
        f"  RoM: FE {rom.fe:.1f} deg, AA {rom.aa:.1f} deg, PS {rom.ps:.1f} deg",
        (f"  rms = {result.rms_mm:.3f} mm; cost = {c['total']:.4f} (ps {c['ps']:.4f}, "
         f"rom {c['rom']:.4f}, d {c['d']:.4f})"),
        f"  search: {opt.search}, {opt.evaluations} evaluations; best reached by {agree} "
        f"runs; distinct basins within 1 %: {basins}"
        + (f"; cross-validation kept repetition {result.cross_validation.choice + 1}"
           if len(reps) == 2 and result.joint is None else ""),
        *_joint_lines(result),
        f"  time: {result.elapsed_s:.1f} s",
    ]
    notes: list[str] = []
    for i, rep in enumerate(reps):
        cond = rep.conditioning
        if cond is None:
            continue
        lines.append(f"  conditioning, repetition {i + 1}: {describe(cond.to_dict())}")
        notes.extend(f"  warning: repetition {i + 1}: {w}" for w in cond.warnings)
    return lines + notes


def truth_lines(study_dir: Path, truth: dict, methods: Sequence[str]) -> list[str]:
    """Every approach of a phantom study against the truth (mean over hands).

    Parameters
    ----------
    study_dir : Path
        Output folder of the study (``models/`` in it).
    truth : dict
        The phantom's ``truth.json`` (:func:`cmcfit.simulate.simulate_cohort`).
    methods : sequence of str
        Approaches, in the order of the lines.
    """
    from cmcfit.io.results import read_json
    from cmcfit.report.data import truth_comparison

    models: dict[str, dict[str, FitResult]] = {}
    true = {f"{h['subject']}_{h['side']}": h for h in truth["hands"]}
    folder = StudyFolder(study_dir)
    for key, h in true.items():
        for m in methods:
            p = folder.model(h["subject"], h["side"], m)
            if p.is_file():
                models.setdefault(key, {})[m] = FitResult.from_dict(read_json(p), source=str(p))
    table = truth_comparison(models, true)
    names = [c["name"] for c in table["columns"]]
    ps_true = np.mean([h["rom_deg"]["ps"] for h in truth["hands"]])
    lines = [(f"Against the truth ({count(len(true), 'hand')}; mean over hands; true PS range "
              f"{ps_true:.1f} deg):"),
             (f"  {'approach':<9} {'FE axis':>8} {'AA axis':>8} {'|d err|':>8} "
              f"{'|skew err|':>10} {'PS RoM':>7}"),
             f"  {'':<9} {'deg':>8} {'deg':>8} {'mm':>8} {'deg':>10} {'deg':>7}"]
    for cells in table["rows"]:
        row = dict(zip(names, cells))
        method = row["approach"]
        ps = np.mean([by[method].rom_deg.ps for by in models.values() if method in by])
        lines.append(f"  {method:<9} {row['FE axis error, mean (deg)']:8.1f} "
                     f"{row['AA axis error, mean (deg)']:8.1f} "
                     f"{row['|d error|, mean (mm)']:8.2f} "
                     f"{row['|skew error|, mean (deg)']:10.1f} {ps:7.1f}")
    return lines
