"""A verdict on a fit: is the answer trustworthy? Pure functions of plain, typed inputs.

:func:`assess` takes the facts of each repetition's search (:class:`RepetitionFacts`, built from a
fit's :class:`~cmcfit.results.RepetitionFit` by :meth:`RepetitionFacts.from_repetition`), the
two-fold cross-validation matrix and a near-identity measure of the two repetitions' data
(:func:`repetition_difference_mm`), and returns a :class:`Quality`: a verdict ``ok``, ``warning``
or ``unreliable`` and the reasons for it, each a :class:`Reason` with a code, a number and a
sentence. The codes, what they measure and their thresholds (:class:`QualityThresholds`) are in
docs/verdict.md.

Codes (severity):

``literal_degenerate`` (warning)
    The literal published cost has a lower minimum outside the admissible set; value: how far
    below the admissible minimum, % of it.
``inadmissible`` (unreliable)
    No admissible axes were found: the answer is the least inadmissible candidate; value: its
    distance outside the set, degrees.
``on_boundary`` (unreliable)
    The answer lies on the admissible set's boundary (an FE or AA range at its limit, or θ2 at
    the singularity margin); value: distance from the boundary, degrees.
``ambiguous`` (warning)
    Another basin within ``ambiguity_rel`` of the cost whose axes lie more than
    ``ambiguity_deg`` away; value: the angle, degrees.
``unidentified_dof`` (unreliable)
    An FE or AA range below ``min_range_deg``: that axis is not determined; value: the range.
``repetitions_disagree`` (warning)
    The two repetitions' FE axes more than ``fe_disagree_deg`` apart, or their AA axes more than
    ``aa_disagree_deg``; value: the larger angle.
``cv_mismatch`` (warning)
    A repetition's solution costs more than ``cv_ratio`` times the other's own on the other's
    data; value: the ratio.
``identical_repetitions`` (unreliable)
    The repetitions' thumb-marker trajectories agree to ``identical_mm``: one movement, not two;
    value: the rms difference, mm.
``few_samples`` (warning)
    Fewer than ``min_samples`` usable samples in a repetition; value: the count.
``high_rms`` (warning)
    Marker reconstruction rms above ``max_rms_mm`` (the paper reports 2.4 mm); value: the rms.
``two_dof_apart`` (warning)
    A two-stage (``hybrid``) fit's AA axis more than ``two_dof_apart_deg`` from the AA axis of
    the 2-DOF reconstruction over both axes (docs/hybrid.md); value: the angle. The other check
    of a two-stage fit, its repetitions' own two-stage answers too far apart, is
    ``repetitions_disagree`` (its repetitions are those answers).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from cmcfit.results import (
    CODES,
    VERDICTS,
    Admissible,
    Feasibility,
    LiteralMinimum,
    Quality,
    QualityThresholds,
    Reason,
    RepetitionFit,
)

if TYPE_CHECKING:
    from cmcfit.fitting.motion import RelativeMotion

__all__ = [
    "CODES",
    "VERDICTS",
    "Quality",
    "QualityThresholds",
    "Reason",
    "RepetitionFacts",
    "assess",
    "assess_fit",
    "repetition_difference_mm",
]


@dataclass(frozen=True)
class RepetitionFacts:
    """What the verdict needs to know about one repetition's search (radians inside, degrees in
    ``rom_deg``).

    Attributes
    ----------
    source : str
        Where the repetition came from (for the sentences).
    cost : float
        Best cost of the search.
    zh, zt : ndarray, shape (3,)
        Its axes (FE in the hand TCS, AA in the thumb TCS, unit).
    feasibility : Feasibility or None
        Arcs and θ2 extremes at the answer (None: not known, e.g. the ``constant`` method).
    rom_deg : dict
        ``fe``, ``aa``, ``ps`` ranges at the answer, degrees.
    n_samples : int
    rms_mm : float
        Marker reconstruction rms at the answer, mm.
    others : tuple of (float, ndarray (3,), ndarray (3,))
        Other polished optima: cost, FE axis, AA axis.
    literal : LiteralMinimum or None
        The literal minimum when it is below the answer.
    admissible : Admissible
        The set the search ran over.
    """

    source: str
    cost: float
    zh: np.ndarray
    zt: np.ndarray
    feasibility: Feasibility | None
    rom_deg: dict
    n_samples: int
    rms_mm: float
    others: tuple = ()
    literal: LiteralMinimum | None = None
    admissible: Admissible = field(default_factory=Admissible)

    @classmethod
    def from_repetition(cls, rep: RepetitionFit, admissible: Admissible) -> RepetitionFacts:
        """Facts of one repetition of a fit (:class:`~cmcfit.results.RepetitionFit`): the
        search's own numbers (``search_cost``, feasibility, optima, literal minimum)."""
        f = rep.feasibility
        rom = {}
        if f is not None:
            rom = {"fe": float(np.rad2deg(f.fe_arc)), "aa": float(np.rad2deg(f.aa_arc)),
                   "ps": float(np.rad2deg(f.theta2_max - f.theta2_min))}
        others = tuple((float(o.cost), np.asarray(o.zh, dtype=float),
                        np.asarray(o.zt, dtype=float)) for o in rep.optima[1:])
        return cls(source=rep.source, cost=float(rep.search_cost),
                   zh=np.asarray(rep.fe_axis, dtype=float),
                   zt=np.asarray(rep.aa_axis, dtype=float), feasibility=f, rom_deg=rom,
                   n_samples=int(rep.n_samples), rms_mm=float(rep.rms_mm), others=others,
                   literal=rep.literal_minimum, admissible=admissible)


def _line_deg(u: np.ndarray, v: np.ndarray) -> float:
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    c = min(1.0, abs(float(u @ v)) / float(np.linalg.norm(u) * np.linalg.norm(v)))
    return float(np.degrees(np.arccos(c)))


def _fmt_axis(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:.2f}" for x in v) + ")"


def _repetition_reasons(i: int, r: RepetitionFacts, th: QualityThresholds,
                        label: bool) -> list[Reason]:
    who = f"repetition {i + 1} ({r.source}): " if label else ""
    out: list[Reason] = []
    lit = r.literal
    if lit is not None and lit.degenerate and lit.below_by > th.literal_rel * abs(r.cost):
        pct = 100.0 * lit.below_by / abs(r.cost)
        out.append(Reason("literal_degenerate", pct,
                          f"{who}the literal published cost has a lower minimum ({lit.cost:.4f} "
                          f"vs {r.cost:.4f}, {pct:.1f} % lower) at FE {_fmt_axis(lit.zh)}, AA "
                          f"{_fmt_axis(lit.zt)} (RoM FE {lit.rom_deg['fe']:.0f}°, AA "
                          f"{lit.rom_deg['aa']:.0f}°), rejected: {lit.reason}"))
    f = r.feasibility
    if f is not None and r.admissible.enabled and not f.admissible(r.admissible):
        dist = f.boundary_distance_deg(r.admissible)
        viol = ", ".join(f"{k} by {np.rad2deg(v):.1f}°"
                         for k, v in f.violations(r.admissible).items())
        out.append(Reason("inadmissible", -dist,
                          f"{who}no admissible axes: the least inadmissible answer violates "
                          f"{viol} (FE range {np.rad2deg(f.fe_arc):.1f}°, AA range "
                          f"{np.rad2deg(f.aa_arc):.1f}°, θ2 {np.rad2deg(f.theta2_min):.1f}–"
                          f"{np.rad2deg(f.theta2_max):.1f}°): the data do not fit the joint model"))
    elif f is not None and r.admissible.enabled:
        dist = f.boundary_distance_deg(r.admissible)
        if dist < th.boundary_deg:
            adm = r.admissible
            which = []
            if np.rad2deg(f.fe_arc) > adm.max_range_deg - th.boundary_deg:
                which.append(f"FE range {np.rad2deg(f.fe_arc):.1f}° of at most "
                             f"{adm.max_range_deg:g}°")
            if np.rad2deg(f.aa_arc) > adm.max_range_deg - th.boundary_deg:
                which.append(f"AA range {np.rad2deg(f.aa_arc):.1f}° of at most "
                             f"{adm.max_range_deg:g}°")
            if np.rad2deg(f.theta2_min) < adm.singularity_margin_deg + th.boundary_deg:
                which.append(f"θ2 down to {np.rad2deg(f.theta2_min):.1f}° (margin "
                             f"{adm.singularity_margin_deg:g}°)")
            if np.rad2deg(f.theta2_max) > 180 - adm.singularity_margin_deg - th.boundary_deg:
                which.append(f"θ2 up to {np.rad2deg(f.theta2_max):.1f}° (margin "
                             f"{adm.singularity_margin_deg:g}° from 180°)")
            out.append(Reason("on_boundary", dist,
                              f"{who}the answer sits on the admissible boundary ("
                              f"{'; '.join(which)}): the cost would go lower outside the set, "
                              "so these data do not determine the axes"))
    for cost, zh, zt in r.others:
        if cost <= r.cost + th.ambiguity_rel * abs(r.cost):
            ang = max(_line_deg(zh, r.zh), _line_deg(zt, r.zt))
            if ang > th.ambiguity_deg:
                out.append(Reason("ambiguous", ang,
                                  f"{who}another basin costs {cost:.4f} against {r.cost:.4f} "
                                  f"({100 * (cost - r.cost) / abs(r.cost):.2f} % more) with axes "
                                  f"{ang:.1f}° away: FE {_fmt_axis(r.zh)} / {_fmt_axis(zh)}, AA "
                                  f"{_fmt_axis(r.zt)} / {_fmt_axis(zt)}"))
                break
    for dof, name in (("fe", "FE"), ("aa", "AA")):
        v = r.rom_deg.get(dof)
        if v is not None and v < th.min_range_deg:
            out.append(Reason("unidentified_dof", float(v),
                              f"{who}{name} moved over {v:.1f}° only (< {th.min_range_deg:g}°): "
                              f"too little to identify the {name} axis"))
    if r.n_samples < th.min_samples:
        out.append(Reason("few_samples", float(r.n_samples),
                          f"{who}{r.n_samples} usable samples (< {th.min_samples})"))
    if r.rms_mm > th.max_rms_mm:
        out.append(Reason("high_rms", float(r.rms_mm),
                          f"{who}marker reconstruction rms {r.rms_mm:.2f} mm (> "
                          f"{th.max_rms_mm:g} mm; the paper reports 2.4 mm)"))
    return out


def assess(
    repetitions: list[RepetitionFacts],
    *,
    cross_validation: np.ndarray | None = None,
    difference_mm: float | None = None,
    final: Feasibility | None = None,
    thresholds: QualityThresholds | None = None,
) -> Quality:
    """The verdict on a fit of one or two repetitions.

    Parameters
    ----------
    repetitions : list of RepetitionFacts
        One or two repetitions' search facts.
    cross_validation : ndarray, shape (2, 2), optional
        ``cv[i, j]`` = cost of repetition i's solution on repetition j's data.
    difference_mm : float, optional
        :func:`repetition_difference_mm` of the two repetitions' data, mm.
    final : Feasibility, optional
        The final model's facts on all repetitions together (two repetitions: the chosen axes
        on both); not admissible → ``inadmissible``.
    thresholds : QualityThresholds, optional

    Returns
    -------
    Quality
    """
    th = thresholds or QualityThresholds()
    if not 1 <= len(repetitions) <= 2:
        raise ValueError(f"Expected one or two repetitions, got {len(repetitions)}")
    two = len(repetitions) == 2
    reasons: list[Reason] = []
    for i, r in enumerate(repetitions):
        reasons += _repetition_reasons(i, r, th, two)
    adm = repetitions[0].admissible
    if two and final is not None and adm.enabled and not final.admissible(adm):
        viol = ", ".join(f"{k} by {np.rad2deg(v):.1f}°" for k, v in final.violations(adm).items())
        reasons.append(Reason("inadmissible", -final.boundary_distance_deg(adm),
                              f"the final model is not admissible on both repetitions together "
                              f"({viol}; FE range {np.rad2deg(final.fe_arc):.1f}°, AA range "
                              f"{np.rad2deg(final.aa_arc):.1f}°)"))
    if two:
        a, b = repetitions
        fe_ang, aa_ang = _line_deg(a.zh, b.zh), _line_deg(a.zt, b.zt)
        if difference_mm is not None and difference_mm < th.identical_mm:
            reasons.append(Reason("identical_repetitions", float(difference_mm),
                                  f"the two repetitions' thumb markers differ by "
                                  f"{difference_mm:.3f} mm rms (< {th.identical_mm:g} mm): one "
                                  "movement given twice, so the cross-validation says nothing"))
        elif fe_ang > th.fe_disagree_deg or aa_ang > th.aa_disagree_deg:
            reasons.append(Reason("repetitions_disagree", max(fe_ang, aa_ang),
                                  f"the repetitions' axes disagree: FE {fe_ang:.1f}° apart "
                                  f"(limit {th.fe_disagree_deg:g}°), AA {aa_ang:.1f}° apart "
                                  f"(limit {th.aa_disagree_deg:g}°): FE {_fmt_axis(a.zh)} / "
                                  f"{_fmt_axis(b.zh)}, AA {_fmt_axis(a.zt)} / {_fmt_axis(b.zt)}"))
        if cross_validation is not None:
            cv = np.asarray(cross_validation, dtype=float)
            ratios = [cv[i, 1 - i] / cv[1 - i, 1 - i] for i in range(2)
                      if np.isfinite(cv[i, 1 - i]) and cv[1 - i, 1 - i] > 0]
            if ratios and max(ratios) > th.cv_ratio:
                i = int(np.argmax(ratios))
                j = 1 - i
                reasons.append(Reason("cv_mismatch", float(max(ratios)),
                                      f"repetition {i + 1}'s solution costs {cv[i, j]:.2f} on "
                                      f"repetition {j + 1}, whose own solution costs "
                                      f"{cv[j, j]:.2f} ({max(ratios):.2f}×): the repetitions do "
                                      "not look like one joint"))
    return Quality.of(reasons)


def assess_fit(result, motions: list[RelativeMotion] | None = None,
               thresholds: QualityThresholds | None = None) -> Quality:
    """The verdict on a :class:`~cmcfit.model.FitResult` (its ``repetitions``,
    ``cross_validation`` and the admissible set its search ran with); with the prepared
    ``motions``, the near-identity check of two repetitions too.

    The ``constant`` method searches nothing, so the codes about a search (``literal_degenerate``,
    ``inadmissible``, ``on_boundary``, ``ambiguous``) do not apply to it; its verdict comes from
    the ranges its axes give (``unidentified_dof``), the samples, the rms, the near-identity of
    the repetitions and the cross-validation (``repetitions_disagree`` cannot occur: both
    repetitions have the same axes).
    """
    adm = result.optimizer.options.admissible
    if result.model.method == "constant":
        adm = Admissible(enabled=False)
    reps = [RepetitionFacts.from_repetition(r, adm) for r in result.repetitions]
    cv = result.cross_validation.cost
    diff = None
    if motions is not None and len(motions) == 2:
        diff = repetition_difference_mm(motions[0], motions[1])
    final = result.evaluation.feasibility if result.evaluation is not None else None
    q = assess(reps, cross_validation=None if cv is None or len(reps) < 2 else np.array(cv),
               difference_mm=diff, final=final, thresholds=thresholds)
    checks = getattr(result.joint, "checks", None)
    th = thresholds or QualityThresholds()
    if checks is not None and checks.aa_to_two_dof_deg > th.two_dof_apart_deg:
        q = Quality.of([*q.reasons, Reason(
            "two_dof_apart", float(checks.aa_to_two_dof_deg),
            f"the two-stage AA axis is {checks.aa_to_two_dof_deg:.1f}° from the AA axis of the "
            f"2-DOF reconstruction over both axes (limit {th.two_dof_apart_deg:g}°): the FE "
            "axis of stage 1 and the 2-DOF criterion do not agree on this hand")])
    return q


def repetition_difference_mm(a: RelativeMotion, b: RelativeMotion, max_lag: int = 100) -> float:
    """How alike two repetitions' data are: rms difference of the thumb markers in the hand TCS,
    mm, at the best alignment of the samples (lag at most ``max_lag`` samples beyond the length
    difference). ``inf`` when the lengths differ by more than ``max_lag``.

    Parameters
    ----------
    a, b : RelativeMotion
    max_lag : int

    Returns
    -------
    float
    """
    pa = np.asarray(a.p, dtype=float).reshape(a.n, 9)
    pb = np.asarray(b.p, dtype=float).reshape(b.n, 9)
    if len(pa) > len(pb):
        pa, pb = pb, pa
    extra = len(pb) - len(pa)
    if extra > max_lag:
        return float("inf")
    best = np.inf
    for lag in range(extra + 1):
        d = pa - pb[lag:lag + len(pa)]
        best = min(best, float(np.sqrt(np.mean(np.sum(d * d, axis=1) / 3.0))))
    return best

