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
    Marker reconstruction rms above ``max_rms_mm`` (the paper's rms:
    :data:`~cmcfit.results.PUBLISHED_RMS_MM`); value: the rms.
``very_high_rms`` (unreliable)
    Marker reconstruction rms above ``unreliable_rms_mm`` (about 4× the paper's): not a thumb
    CMC motion under this map; value: the rms.
``single_repetition`` (warning)
    One repetition: nothing cross-checks the answer; value: 1.
``on_prior`` (warning)
    A parameter sits on its prior: the d term of the cost is below ``prior_cost`` and d within
    ``prior_d_mm`` of µd; value: |d − µd|, mm.
``frame_convention`` (unreliable)
    The FE axis's location is not radial and palmar of the hand markers, or the thumb markers
    are not radial of them, in the hand TCS (x distal, y radial, z dorsal): a wrong ``--side``,
    H2/H3 swapped or H3 on the other side of the H1–H2 line; value: the location's y, mm.
``thumb_marker_order`` (warning)
    T2 sits farther from T1 than T3 does (the protocol's T3 is the distal ulnar marker, on the
    diagonal): T2/T3 swapped?; value: the difference, mm.
``non_rigid_segment`` (warning)
    An inter-marker distance of a segment spreads by more than ``max_spread_mm``, or the map
    puts a marker on another bone; value: the largest spread, mm.
``thin_triangle`` (warning) / ``degenerate_triangle`` (unreliable)
    A segment's smallest triangle angle (median over the samples) below ``thin_triangle_deg``
    / ``degenerate_triangle_deg``: its frame rolls with marker noise; value: the angle, degrees.
``frame_jumps`` (warning) / ``many_frame_jumps`` (unreliable)
    The thumb frame turns by more than ``max_turn_deg`` between consecutive samples (label
    swaps, flips) in some / more than ``max_turn_share`` of the samples, or the flipped runs
    dropped from the fit hold more than ``max_dropped_share`` of them; value: the count.
``two_dof_apart`` (warning)
    A two-stage (``hybrid``) fit's AA axis more than ``two_dof_apart_deg`` from the AA axis of
    the 2-DOF reconstruction over both axes (docs/hybrid.md); value: the angle. The other check
    of a two-stage fit, its repetitions' own two-stage answers too far apart, is
    ``repetitions_disagree`` (its repetitions are those answers).

Every reason carries an ``advice`` sentence: what to do about it, with its numbers. The table
of every code, its severity, threshold and advice is in docs/verdict.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from cmcfit.names import DEFAULT_METHOD
from cmcfit.results import (
    CODES,
    PUBLISHED_RMS_MM,
    VERDICTS,
    Admissible,
    Feasibility,
    LiteralMinimum,
    Quality,
    QualityThresholds,
    RangeOfMotion,
    Reason,
    RepetitionFit,
)
from cmcfit.stats import line_angle_deg

if TYPE_CHECKING:
    from cmcfit.fitting.motion import RelativeMotion

__all__ = [
    "CODES",
    "CONE_ADVICE",
    "VERDICTS",
    "Quality",
    "QualityThresholds",
    "Reason",
    "RepetitionFacts",
    "advised_term",
    "assess",
    "assess_fit",
    "bootstrap_prior_reasons",
    "cone_reasons",
    "frame_reasons",
    "methods_own",
    "prior_reasons",
    "repetition_difference_mm",
    "segment_reasons",
    "thumb_order",
    "widest_axis",
]

def _record(th: QualityThresholds, rom: RangeOfMotion | None = None) -> str:
    """What to record to identify both axes (the advice of the range reasons): a circumduction,
    FE and AA in one movement; the threshold ``min_range_deg`` is quoted only for a range of
    ``rom`` that fell short of it."""
    short = [(name, v) for name, v in (("FE", rom.fe if rom is not None else None),
                                        ("AA", rom.aa if rom is not None else None))
             if v is not None and v < th.min_range_deg]
    more = "".join(f", at least {th.min_range_deg:g}° of {name} ({name} moved {v:.0f}° here)"
                   for name, v in short)
    return f"record a circumduction covering FE and AA together{more}"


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
    rom_deg : RangeOfMotion or None
        Ranges at the answer (shortest arcs), degrees; None when the feasibility is not known.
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
    rom_deg: RangeOfMotion | None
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
        rom = f.rom() if f is not None else None
        others = tuple((float(o.cost), np.asarray(o.zh, dtype=float),
                        np.asarray(o.zt, dtype=float)) for o in rep.optima[1:])
        return cls(source=rep.source, cost=float(rep.search_cost),
                   zh=np.asarray(rep.fe_axis, dtype=float),
                   zt=np.asarray(rep.aa_axis, dtype=float), feasibility=f, rom_deg=rom,
                   n_samples=int(rep.n_samples), rms_mm=float(rep.rms_mm), others=others,
                   literal=rep.literal_minimum, admissible=admissible)


def _fmt_axis(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:.2f}" for x in v) + ")"


def _repetition_reasons(i: int, r: RepetitionFacts, th: QualityThresholds,
                        label: bool, who: str | None = None) -> list[Reason]:
    """The reasons of one search's facts; ``label``: name repetition ``i`` in the sentences and
    the reasons (two repetitions); ``who`` replaces the name (the reported model)."""
    if who is None:
        who = f"repetition {i + 1} ({r.source}): " if label else ""
    number = i + 1 if label else None
    found: list[Reason] = []
    out = _Tagged(found, number)
    lit = r.literal
    if lit is not None and lit.degenerate and lit.below_by > th.literal_rel * abs(r.cost):
        pct = 100.0 * lit.below_by / abs(r.cost)
        out.append(Reason("literal_degenerate", pct,
                          f"{who}the literal published cost has a lower minimum ({lit.cost:.4f} "
                          f"vs {r.cost:.4f}, {pct:.1f} % lower) at FE {_fmt_axis(lit.zh)}, AA "
                          f"{_fmt_axis(lit.zt)} (RoM FE {lit.rom_deg.fe:.0f}°, AA "
                          f"{lit.rom_deg.aa:.0f}°), rejected: {lit.reason}",
                          f"{who}nothing to change in this fit (the admissible answer is the one "
                          f"reported); to make the literal problem agree too, "
                          f"{_record(th, r.rom_deg)}"))
    f = r.feasibility
    if f is not None and r.admissible.enabled and not f.admissible(r.admissible):
        dist = f.boundary_distance_deg(r.admissible)
        viol = ", ".join(f"{k} by {np.rad2deg(v):.1f}°"
                         for k, v in f.violations(r.admissible).items())
        out.append(Reason("inadmissible", -dist,
                          f"{who}no admissible axes: the least inadmissible answer violates "
                          f"{viol} (FE range {np.rad2deg(f.fe_arc):.1f}°, AA range "
                          f"{np.rad2deg(f.aa_arc):.1f}°, θ2 {np.rad2deg(f.theta2_min):.1f}–"
                          f"{np.rad2deg(f.theta2_max):.1f}°): the data do not fit the joint model",
                          f"{who}check --map and --side against `cmcfit markers FILE`, look for "
                          "label swaps (frame_jumps) and markers off the metacarpals "
                          f"(non_rigid_segment); then {_record(th, r.rom_deg)}"))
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
                              "so these data do not determine the axes",
                              f"{who}{_record(th, r.rom_deg)}: an isolated FE or AA movement "
                              f"reaches the boundary ({'; '.join(which)} here)"))
    for cost, zh, zt in r.others:
        if cost <= r.cost + th.ambiguity_rel * abs(r.cost):
            ang = max(float(line_angle_deg(zh, r.zh)), float(line_angle_deg(zt, r.zt)))
            if ang > th.ambiguity_deg:
                out.append(Reason("ambiguous", ang,
                                  f"{who}another basin costs {cost:.4f} against {r.cost:.4f} "
                                  f"({100 * (cost - r.cost) / abs(r.cost):.2f} % more) with axes "
                                  f"{ang:.1f}° away: FE {_fmt_axis(r.zh)} / {_fmt_axis(zh)}, AA "
                                  f"{_fmt_axis(r.zt)} / {_fmt_axis(zt)}",
                                  f"{who}do not use either basin's axes alone: "
                                  f"{_record(th, r.rom_deg)}"
                                  + ("" if label else ", or add a second repetition so that "
                                     "the cross-validation decides")))
                break
    for dof, name in (("fe", "FE"), ("aa", "AA")):
        v = getattr(r.rom_deg, dof) if r.rom_deg is not None else None
        if v is not None and v < th.min_range_deg:
            out.append(Reason("unidentified_dof", float(v),
                              f"{who}{name} moved over {v:.1f}° only (< {th.min_range_deg:g}°): "
                              f"too little to identify the {name} axis",
                              f"{who}record a movement with more {name}: "
                              f"{_record(th, r.rom_deg)}"))
    if r.n_samples < th.min_samples:
        out.append(Reason("few_samples", float(r.n_samples),
                          f"{who}{r.n_samples} usable samples (< {th.min_samples})",
                          f"{who}record longer or fill the gaps: at least {th.min_samples} "
                          f"samples with all six markers ({r.n_samples} here)"))
    paper_rms = PUBLISHED_RMS_MM["anatomy"]
    if r.rms_mm > th.unreliable_rms_mm:
        out.append(Reason("very_high_rms", float(r.rms_mm),
                          f"{who}marker reconstruction rms {r.rms_mm:.2f} mm (> "
                          f"{th.unreliable_rms_mm:g} mm, {r.rms_mm / paper_rms:.0f}× the "
                          f"paper's {paper_rms:.1f} mm): the markers do not move like a thumb "
                          "on a hand",
                          f"{who}check --map against `cmcfit markers FILE`: H1–H3 on the "
                          "dorsum of the 2nd/3rd metacarpals, T1–T3 on the thumb metacarpal "
                          "of the same hand, and --side"))
    elif r.rms_mm > th.max_rms_mm:
        out.append(Reason("high_rms", float(r.rms_mm),
                          f"{who}marker reconstruction rms {r.rms_mm:.2f} mm (> "
                          f"{th.max_rms_mm:g} mm; the paper reports {paper_rms:.1f} mm)",
                          f"{who}check the labels (frame_jumps) and the markers' bones "
                          "(non_rigid_segment): a marker on skin that slides, or on another "
                          "bone, raises the rms; a thumb on a moving hand needs all six "
                          "markers tracked"))
    return found


class _Tagged:
    """A list's ``append`` that sets each reason's ``repetition``."""

    def __init__(self, target: list[Reason], repetition: int | None) -> None:
        self.target, self.repetition = target, repetition

    def append(self, reason: Reason) -> None:
        self.target.append(replace(reason, repetition=self.repetition))


#: The checks of a search's facts that judge its answer as a model (and so the reported model
#: too): the admissible set, the ranges, the rms.
MODEL_CODES = frozenset({"inadmissible", "on_boundary", "unidentified_dof", "high_rms",
                         "very_high_rms"})


def assess(
    repetitions: list[RepetitionFacts],
    *,
    cross_validation: np.ndarray | None = None,
    difference_mm: float | None = None,
    final: Feasibility | None = None,
    thresholds: QualityThresholds | None = None,
    model: RepetitionFacts | None = None,
    kept: int | None = None,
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
        on both); not admissible → ``inadmissible``. Ignored with ``model``, whose feasibility
        it is.
    thresholds : QualityThresholds, optional
    model : RepetitionFacts, optional
        The reported model on all the data (its feasibility, ranges, rms, samples): judged as a
        model by the checks of :data:`MODEL_CODES`, in every mode. With one repetition fitted
        alone the model is that repetition's answer, and only what its own checks did not say
        is added.
    kept : int, optional
        The repetition whose answer was reported (0-based: the cross-validation's choice);
        None when the answer comes from both (a joint search) or with one repetition. The
        advice never leaves out the repetition whose answer was reported.

    Returns
    -------
    Quality
    """
    th = thresholds or QualityThresholds()
    if not 1 <= len(repetitions) <= 2:
        raise ValueError(f"Expected one or two repetitions, got {len(repetitions)}")
    two = len(repetitions) == 2
    reasons: list[Reason] = []
    own: list[list[Reason]] = []
    for i, r in enumerate(repetitions):
        own.append(_repetition_reasons(i, r, th, two))
        reasons += own[-1]
    if model is None and final is not None:
        model = replace(repetitions[0], feasibility=final, rom_deg=final.rom(),
                        rms_mm=-np.inf, n_samples=th.min_samples, others=(), literal=None)
    if model is not None:
        said = {r.code for r in reasons}
        for found in _repetition_reasons(0, replace(model, others=(), literal=None), th, False,
                                         who="the reported model (the final model on all the "
                                             "data): "):
            if found.code in MODEL_CODES and (two or found.code not in said):
                reasons.append(found)
    if two:
        a, b = repetitions
        fe_ang, aa_ang = float(line_angle_deg(a.zh, b.zh)), float(line_angle_deg(a.zt, b.zt))
        drop, drop_why = _repetition_to_drop(own, cross_validation, kept)
        leave_out = _leave_out_advice(drop, drop_why, kept, repetitions, th)
        if difference_mm is not None and difference_mm < th.identical_mm:
            reasons.append(Reason("identical_repetitions", float(difference_mm),
                                  f"the two repetitions' thumb markers differ by "
                                  f"{difference_mm:.3f} mm rms (< {th.identical_mm:g} mm): one "
                                  "movement given twice, so the cross-validation says nothing",
                                  "give two separate recordings of the calibration movement (not "
                                  "one file, or one take, twice)"))
        elif fe_ang > th.fe_disagree_deg or aa_ang > th.aa_disagree_deg:
            reasons.append(Reason("repetitions_disagree", max(fe_ang, aa_ang),
                                  f"the repetitions' axes disagree: FE {fe_ang:.1f}° apart "
                                  f"(limit {th.fe_disagree_deg:g}°), AA {aa_ang:.1f}° apart "
                                  f"(limit {th.aa_disagree_deg:g}°): FE {_fmt_axis(a.zh)} / "
                                  f"{_fmt_axis(b.zh)}, AA {_fmt_axis(a.zt)} / {_fmt_axis(b.zt)}",
                                  leave_out, repetition=drop + 1))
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
                                      "not look like one joint",
                                      f"{leave_out}; check that both use the same map and side",
                                      repetition=drop + 1))
    if not two:
        reasons.append(Reason("single_repetition", 1.0,
                              "one repetition: nothing cross-checks the answer",
                              "record a second repetition of the same calibration movement and "
                              "fit both (cmcfit fit REP1 REP2)"))
    return Quality.of(reasons)


def _leave_out_advice(drop: int, why: str, kept: int | None, reps: list[RepetitionFacts],
                      th: QualityThresholds) -> str:
    """The advice of two repetitions that disagree: leave out the doubtful one (never the one
    whose answer was reported), or record both again."""
    again = f"record both again with the same map, side and movement ({_record(th)})"
    other = 1 - drop
    if kept is not None and drop == kept:
        return (f"the reported answer is repetition {kept + 1}'s, and it is the doubtful one "
                f"({why}): do not use it; {again}")
    if kept is not None:
        return (f"the reported answer is repetition {kept + 1}'s; repetition {drop + 1} is the "
                f"doubtful one ({why}): to leave it out, fit repetition {kept + 1} alone "
                f"(cmcfit fit {reps[kept].source}), or {again}")
    return (f"repetition {drop + 1} is the doubtful one ({why}): to leave it out, fit "
            f"repetition {other + 1} alone (cmcfit fit {reps[other].source}), or {again}")


def _repetition_to_drop(own: list[list[Reason]], cross_validation: np.ndarray | None,
                        kept: int | None = None) -> tuple[int, str]:
    """Which of two repetitions to drop first, and why: the one whose own search has the worse
    reasons (worst severity, then how many); on a tie, the one the cross-validation did not
    keep (``kept``), else the one whose solution fits the other's data worse relative to that
    repetition's own solution (the cross-validation ratio)."""
    def score(rs: list[Reason]) -> tuple[int, int]:
        worst = max((VERDICTS.index(r.severity) for r in rs), default=0)
        return worst, sum(VERDICTS.index(r.severity) == worst for r in rs) if rs else 0

    a, b = score(own[0]), score(own[1])
    if a != b:
        i = 0 if a > b else 1
        worst = VERDICTS[max(a, b)[0]]
        codes = ", ".join(dict.fromkeys(r.code for r in own[i] if r.severity == worst))
        return i, f"its own search is {worst}: {codes}"
    if kept is not None:
        return 1 - kept, "the cross-validation kept the other's solution"
    if cross_validation is not None:
        cv = np.asarray(cross_validation, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratios = [cv[k, 1 - k] / cv[1 - k, 1 - k] for k in range(2)]
        if all(np.isfinite(ratios)):
            i = int(np.argmax(ratios))
            return i, (f"its solution costs {ratios[i]:.2f}× the other's own on the other's "
                       "data")
    return 1, "no repetition is worse on its own: the later one"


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
    from cmcfit.fitting.methods import method_of

    how = method_of(result.model.method)
    adm = result.optimizer.options.admissible if how.checks_search else Admissible(enabled=False)
    reps = [RepetitionFacts.from_repetition(r, adm) for r in result.repetitions]
    cv = result.cross_validation.cost
    diff = None
    if motions is not None and len(motions) == 2:
        diff = repetition_difference_mm(motions[0], motions[1])
    q = assess(reps, cross_validation=None if cv is None or len(reps) < 2 else np.array(cv),
               difference_mm=diff, model=_model_facts(result, adm), thresholds=thresholds,
               kept=(result.cross_validation.choice
                     if len(reps) == 2 and result.joint is None else None))
    extra: list[Reason] = []
    if motions:
        thumb = np.concatenate([np.asarray(m.p, dtype=float) for m in motions])
        extra += frame_reasons(result.model.p_h, thumb, mirrored=result.model.mirrored,
                               thresholds=thresholds)
    if how.checks_prior:
        extra += prior_reasons(result.model.d_mm, result.cost.get("d", float("nan")),
                               result.weights.mu_d_mm, thresholds)
    checks = getattr(result.joint, "checks", None)
    th = thresholds or QualityThresholds()
    if checks is not None and checks.aa_to_two_dof_deg > th.two_dof_apart_deg:
        extra.append(Reason(
            "two_dof_apart", float(checks.aa_to_two_dof_deg),
            f"the two-stage AA axis is {checks.aa_to_two_dof_deg:.1f}° from the AA axis of the "
            f"2-DOF reconstruction over both axes (limit {th.two_dof_apart_deg:g}°): the FE "
            "axis of stage 1 and the 2-DOF criterion do not agree on this hand",
            advice="compare with --method anatomy and --method recon2 on the same trials and "
                   "with --bootstrap; record a circumduction covering FE and AA"))
    extra += cone_reasons(result.cone, th)
    return q.with_reasons(extra) if extra else q


#: What narrows a cone, by the term that widens it most (cmcfit.fitting.cone).
CONE_ADVICE = {
    "bias": "this method's own error is that large on phantoms: fit with --method "
            + DEFAULT_METHOD + " (the default), whose cone is narrower",
    "method_two_dof": "this method's answer is {two_dof:.0f}° from the 2-DOF reconstruction, "
                      "the criterion the default method takes the AA axis from: fit with "
                      "--method " + DEFAULT_METHOD + " (the default)",
    "artifact": "the markers move on the skin (rms {rms:.1f} mm): place them on bony "
                "landmarks (docs/protocol.md) and record again",
    "between": "the two repetitions' own axes are {between:.0f}° apart: record both again with "
               "the same movement, a circumduction covering FE and AA together",
    "two_dof": "the 2-DOF reconstruction moves {two_dof:.0f}° away from this answer: record a "
               "circumduction covering FE and AA together (docs/protocol.md)",
    "bootstrap": "the answer moves that much when its own samples are resampled: record longer "
                 "or a larger movement",
}


def methods_own(cone: Any, term: str) -> bool:
    """Whether ``term`` of ``cone`` is narrowed by the default method rather than by a new
    recording: the method's own bias, or, for a method other than the default, its distance to
    the 2-DOF reconstruction (the default method's criterion for the AA axis)."""
    return term == "bias" or (term == "two_dof" and cone.method != DEFAULT_METHOD)


def advised_term(cone: Any, axis: str) -> str:
    """The term whose advice a wide cone gets: its widest (:meth:`CalibratedCone.widest_term`),
    but for the default method not its own bias, which no step narrows: then the widest of the
    terms a new recording narrows."""
    term = cone.widest_term(axis)
    if term == "bias" and cone.method == DEFAULT_METHOD:
        rest = {k: v for k, v in cone.parts.get(axis, {}).items()
                if k not in ("bias", "bootstrap") and v > 0}
        if rest:
            return max(rest, key=rest.__getitem__)
    return term


def widest_axis(cone: Any, thresholds: QualityThresholds) -> str:
    """The axis (``fe`` or ``aa``) whose calibrated cone is furthest over its limit
    (``max_cone_fe_deg``, ``max_cone_aa_deg``), relative to the limit."""
    fe = cone.fe_deg / max(thresholds.max_cone_fe_deg, 1e-9)
    aa = cone.aa_deg / max(thresholds.max_cone_aa_deg, 1e-9)
    return "fe" if fe >= aa else "aa"


def cone_reasons(cone: Any, thresholds: QualityThresholds | None = None) -> list[Reason]:
    """``wide_cone`` when a calibrated cone (:class:`~cmcfit.results.CalibratedCone`) is wider
    than ``max_cone_fe_deg`` / ``max_cone_aa_deg``: the truth can be further than an ``ok``
    fit's bound. The advice follows the term that widens the cone most."""
    if cone is None:
        return []
    th = thresholds or QualityThresholds()
    wide = [(a, h, lim) for a, h, lim in (("FE", cone.fe_deg, th.max_cone_fe_deg),
                                          ("AA", cone.aa_deg, th.max_cone_aa_deg)) if h > lim]
    if not wide:
        return []
    axis = widest_axis(cone, th)
    parts = cone.parts.get(axis, {})
    term = cone.widest_term(axis)
    seen = {k: float(v) for k, v in cone.observed.items()}
    advised = advised_term(cone, axis)
    key = "method_two_dof" if advised == "two_dof" and methods_own(cone, advised) else advised
    say = CONE_ADVICE.get(key, CONE_ADVICE["bias"]).format(
        rms=seen.get("rms_mm", float("nan")),
        between=seen.get(f"between_{axis}_deg", float("nan")),
        two_dof=seen.get(f"two_dof_{axis}_deg", float("nan")))
    what = ", ".join(f"{a} {h:.1f}° (limit {lim:g}°)" for a, h, lim in wide)
    return [Reason("wide_cone", max(h for _, h, _ in wide),
                   f"the calibrated 95 % cone is wide: {what}; the widest term of the "
                   f"{axis.upper()} cone is {term} ({parts.get(term, float('nan')):.1f}°), so "
                   "the axis may be that far from the truth", say)]


def _model_facts(result, adm: Admissible) -> RepetitionFacts | None:
    """The reported model's facts on all the data (None for a result read from a file, which
    has no evaluation)."""
    ev = result.evaluation
    if ev is None:
        return None
    f = ev.feasibility
    return RepetitionFacts(source="all the data", cost=float(result.objective.value),
                           zh=np.asarray(result.model.fe_axis, dtype=float),
                           zt=np.asarray(result.model.aa_axis, dtype=float), feasibility=f,
                           rom_deg=f.rom() if f is not None else result.rom_deg,
                           n_samples=int(result.n_samples), rms_mm=float(result.rms_mm),
                           admissible=adm)


def frame_reasons(fe_location_mm: np.ndarray, thumb_markers_mm: np.ndarray, *,
                  mirrored: bool = False,
                  thresholds: QualityThresholds | None = None) -> list[Reason]:
    """Check the hand TCS convention (x distal, y radial, z dorsal, right-hand frame after
    mirroring; docs/conventions.md) from the data: a thumb's CMC joint lies radial and palmar
    of the hand markers, and the thumb markers radial of them.

    Parameters
    ----------
    fe_location_mm : ndarray, shape (3,)
        The FE axis's location ``A_h[:3, 3]`` in the hand TCS, mm.
    thumb_markers_mm : ndarray, shape (n, 3, 3)
        T1, T2, T3 in the hand TCS, mm (``RelativeMotion.p``).
    mirrored : bool
        The lab was mirrored (``--side left``): named in the message.
    thresholds : QualityThresholds, optional
        ``marker_order_mm``: by how much T2 must sit farther from T1 than T3.

    Returns
    -------
    list of Reason
        ``frame_convention`` when the location is not at y > 0, z < 0 or the thumb markers' mean
        not at y > 0, with the likely cause; ``thumb_marker_order`` when T2 sits farther from
        T1 than T3 by more than ``marker_order_mm`` (median distances).
    """
    th = thresholds or QualityThresholds()
    loc = np.asarray(fe_location_mm, dtype=float)
    p = np.asarray(thumb_markers_mm, dtype=float).reshape(-1, 3, 3)
    out: list[Reason] = []
    y, z = float(loc[1]), float(loc[2])
    thumb_y = float(np.mean(p[:, :, 1]))
    side = "left (mirrored)" if mirrored else "right"
    if y <= 0 or z >= 0 or thumb_y <= 0:
        if y <= 0 and z >= 0:
            cause = ("the hand frame is turned 180° about its x axis: H3 lies on the other side "
                     "of the H1–H2 line than the protocol's (radial) one")
            advice = ("check H2 and H3 (H2/H3 swapped?); a marker set whose H3 sits ulnar of "
                      "the H1–H2 line needs `h3_side = \"ulnar\"` in its protocol file (or "
                      "`h3_side=ulnar` in an inline --map)")
        elif y > 0 and z >= 0:
            cause = (f"the hand frame is mirrored: the hand was fitted as a {side} hand and is "
                     "probably the other one")
            advice = ("check --side (or the protocol file's side): fit it with --side "
                      f"{'right' if mirrored else 'left'}")
        elif y <= 0 and z < 0:
            cause = ("the hand frame is mirrored and turned: wrong --side and H3 on the other "
                     "side of the H1–H2 line")
            advice = ("check --side and H2/H3 (or `h3_side` in the protocol file)")
        else:
            cause = "the thumb markers lie ulnar of the hand markers"
            advice = ("check that T1–T3 are the thumb's markers and H1–H3 the hand's "
                      "(`cmcfit markers FILE`), and --side")
        out.append(Reason("frame_convention", y,
                          f"the FE axis lies at y = {y:+.1f} mm, z = {z:+.1f} mm and the thumb "
                          f"markers at y = {thumb_y:+.1f} mm in the hand TCS, where a thumb's "
                          "CMC joint lies radial and palmar (y > 0, z < 0) and the thumb radial "
                          f"(y > 0): {cause}; every axis, angle and export is in a wrong frame",
                          advice))
    dist = {(i, j): float(np.median(np.linalg.norm(p[:, j] - p[:, i], axis=1)))
            for i, j in ((0, 1), (0, 2), (1, 2))}
    order = thumb_order(dist[0, 1], dist[0, 2], dist[1, 2], th.marker_order_mm)
    if order is not None:
        labels = ("T1", "T2", "T3")
        wrong = [f"the marker mapped to {have} is the protocol's {want}"
                 for have, want in zip(labels, order) if have != want]
        fix = ", ".join(f"{want} = the marker now mapped to {have}"
                        for have, want in zip(labels, order) if have != want)
        out.append(Reason("thumb_marker_order", abs(dist[0, 1] - dist[0, 2]),
                          f"T1–T2 {dist[0, 1]:.1f} mm, T1–T3 {dist[0, 2]:.1f} mm, T2–T3 "
                          f"{dist[1, 2]:.1f} mm: the protocol's T1 (base) is opposite the "
                          "shortest side, T3 (distal ulnar) on the long diagonal from it, so "
                          f"{'; '.join(wrong)}",
                          f"correct the map ({fix}; T1 base, T2 distal radial, T3 distal ulnar "
                          "on the thumb metacarpal) and fit again: the order turns the thumb "
                          "frame and the AA axis's sign"))
    return out


def thumb_order(d12: float, d13: float, d23: float,
                margin_mm: float) -> tuple[str, str, str] | None:
    """The protocol's names of the markers mapped to T1, T2, T3, from their distances (mm),
    when they are not T1, T2, T3: the protocol's T1 (base) is the marker opposite the shortest
    side (T2–T3, across the metacarpal head), and T3 (distal ulnar) the one farther from it
    (the diagonal). Each comparison must clear ``margin_mm``; without a clear shortest side
    only T2/T3 are compared. None when the order is the protocol's (or the distances do not
    say).

    >>> thumb_order(40.0, 30.0, 15.0, 2.0)
    ('T1', 'T3', 'T2')
    >>> thumb_order(40.0, 15.0, 43.0, 2.0)
    ('T2', 'T1', 'T3')
    >>> thumb_order(40.0, 43.0, 15.0, 2.0) is None
    True
    """
    d = {(0, 1): d12, (0, 2): d13, (1, 2): d23}
    edges = sorted(d, key=d.__getitem__)
    names = ["T1", "T2", "T3"]
    if d[edges[1]] - d[edges[0]] > margin_mm:
        first = ({0, 1, 2} - set(edges[0])).pop()
        a, b = sorted(edges[0])
        da, db = d[min(first, a), max(first, a)], d[min(first, b), max(first, b)]
        near, far = (a, b) if abs(da - db) <= margin_mm or da < db else (b, a)
        names = [""] * 3
        names[first], names[near], names[far] = "T1", "T2", "T3"
    elif d12 > d13 + margin_mm:
        names = ["T1", "T3", "T2"]
    out = (names[0], names[1], names[2])
    return None if out == ("T1", "T2", "T3") else out


def prior_reasons(d_mm: float, cost_d: float, mu_d_mm: float,
                  thresholds: QualityThresholds | None = None) -> list[Reason]:
    """``on_prior`` when d sits on its prior: the cost's d term below ``prior_cost`` and |d|
    within ``prior_d_mm`` of µd (mm)."""
    th = thresholds or QualityThresholds()
    off = abs(abs(float(d_mm)) - float(mu_d_mm))
    if np.isfinite(cost_d) and cost_d < th.prior_cost and off < th.prior_d_mm:
        return [Reason("on_prior", off,
                       f"d = {abs(d_mm):.2f} mm is the prior µd = {mu_d_mm:g} mm (d term of the "
                       f"cost {cost_d:.1e}): the data do not pull d, the prior sets it, and a "
                       "bootstrap interval of d then reflects the prior's pull, not the data",
                       f"report d as not determined by this trial; {_record(th)} to identify it")]
    return []


def bootstrap_prior_reasons(d_interval_mm: tuple[float, float], mu_d_mm: float,
                            sigma_d_mm: float, cost_d: float,
                            thresholds: QualityThresholds | None = None) -> list[Reason]:
    """``on_prior`` for a bootstrap interval of d that the prior explains: it holds µd (within
    ``prior_d_mm``), the fit's d term is below ``prior_cost``, and it is narrower than
    ``prior_width_share`` of σd (a tenth by default: the data would have to pin d to a tenth of
    the prior's own width, with no pull on it).

    Parameters
    ----------
    d_interval_mm : (float, float)
        The bootstrap interval of d, mm.
    mu_d_mm, sigma_d_mm : float
        The prior (the anatomy cost's weights), mm.
    cost_d : float
        The fit's d term of the cost.
    thresholds : QualityThresholds, optional
    """
    th = thresholds or QualityThresholds()
    lo, hi = (float(v) for v in d_interval_mm)
    if not (np.isfinite(lo) and np.isfinite(hi) and np.isfinite(cost_d)):
        return []
    near = lo - th.prior_d_mm <= mu_d_mm <= hi + th.prior_d_mm
    if near and cost_d < th.prior_cost and hi - lo < th.prior_width_share * sigma_d_mm:
        return [Reason("on_prior", hi - lo,
                       f"the bootstrap interval of d, {lo:.2f} to {hi:.2f} mm, sits on the "
                       f"prior µd = {mu_d_mm:g} mm and is {hi - lo:.2f} mm wide (σd = "
                       f"{sigma_d_mm:g} mm) with no pull of the data on d: it is the prior's "
                       "interval, not the data's",
                       f"do not quote this interval as the uncertainty of d; {_record(th)} to "
                       "identify d")]
    return []


def segment_reasons(checks: list[dict], thresholds: QualityThresholds | None = None,
                    borrowed: list[str] | None = None) -> list[Reason]:
    """Reasons from the segment checks of each repetition (the ``segments`` entry of its
    conditioning report, :func:`cmcfit.fitting.conditioning.segment_checks`).

    Parameters
    ----------
    checks : list of dict
        One per repetition: ``source``, ``spread_mm`` {segment: {pair: mm}},
        ``triangle_deg`` {segment: degrees}, ``roll_deg_per_mm`` {segment: degrees},
        ``jumps`` {``count``, ``n``, ``ranges`` [[first, last, t_s], ...], ``max_deg``}.
    thresholds : QualityThresholds, optional
    borrowed : list of str, optional
        The marker map's messages about markers on another bone
        (:meth:`cmcfit.io.markermap.MarkerMap.borrowed`).

    Returns
    -------
    list of Reason
    """
    th = thresholds or QualityThresholds()
    two = len(checks) == 2
    found: list[Reason] = []
    for i, c in enumerate(checks):
        who = f"repetition {i + 1} ({c['source']}): " if two else ""
        out = _Tagged(found, i + 1 if two else None)
        for seg, pairs in c["spread_mm"].items():
            if not pairs:
                continue
            pair, worst = max(pairs.items(), key=lambda kv: kv[1])
            on_bone = [b for b in (borrowed or []) if b.startswith(f"the {seg} segment")]
            if worst > th.max_spread_mm or on_bone:
                effect = ("the 'metacarpal' frame follows the joint beyond it, which passes "
                          "into PS and tilts the AA axis" if seg == "thumb" else
                          "the hand frame moves with the fingers, which passes into every axis")
                advice = (f"{who}put all three thumb markers on the thumb metacarpal (base, "
                          "head radial, head ulnar), or keep the MCP joint still during the "
                          "calibration" if seg == "thumb" else
                          f"{who}put the hand markers on bony landmarks of the 2nd and 3rd "
                          "metacarpals and keep the fingers still during the calibration")
                why = f" ({on_bone[0].removeprefix(f'the {seg} segment ')})" if on_bone else ""
                out.append(Reason("non_rigid_segment", float(worst),
                                  f"{who}the {seg} segment is not rigid: the distance {pair} "
                                  f"spreads by {worst:.1f} mm over the trial (limit "
                                  f"{th.max_spread_mm:g} mm){why}; {effect}", advice))
        for seg, ang in c["triangle_deg"].items():
            roll = c["roll_deg_per_mm"][seg]
            if ang < th.thin_triangle_deg:
                code = "degenerate_triangle" if ang < th.degenerate_triangle_deg else \
                    "thin_triangle"
                out.append(Reason(code, float(ang),
                                  f"{who}the {seg} markers are nearly collinear: smallest "
                                  f"triangle angle {ang:.1f}° (limit {th.thin_triangle_deg:g}°; "
                                  f"{th.degenerate_triangle_deg:g}° degenerate), so 1 mm of "
                                  f"marker noise rolls the {seg} frame by {roll:.1f}°",
                                  f"{who}move the third {seg} marker away from the line of the "
                                  "other two (at least 10 mm off it, a smallest angle of "
                                  f"{th.thin_triangle_deg:g}° or more)"))
        j = c["jumps"]
        if j["count"]:
            dropped = j.get("dropped") or []
            n_drop = int(j.get("n_dropped", 0))
            many = (j["count"] > th.max_turn_share * max(j["n"], 1)
                    or n_drop > th.max_dropped_share * max(j["n"], 1))
            spans = ", ".join(f"{a}–{b} ({t:.2f} s)" for a, b, t in j["ranges"][:6])
            more = f" and {len(j['ranges']) - 6} more" if len(j["ranges"]) > 6 else ""
            gone = ""
            if dropped:
                runs = ", ".join(f"{a}–{b} ({ta:.2f}–{tb:.2f} s)" for a, b, ta, tb in dropped)
                gone = (f"; the thumb frame between a jump and the jump back, samples {runs}, "
                        f"is flipped: those {n_drop} samples were dropped from the fit")
            out.append(Reason("many_frame_jumps" if many else "frame_jumps", float(j["count"]),
                              f"{who}the thumb frame turns by more than {th.max_turn_deg:g}° "
                              f"between consecutive samples {j['count']} times (up to "
                              f"{j['max_deg']:.0f}°) at samples {spans}{more}: label swaps or a "
                              f"flipping marker triangle{gone}",
                              f"{who}re-label the markers at samples {spans}{more} in the "
                              "capture software (or cut them out), then fit again"))
    return found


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

