"""One next step per fit, chosen from its reasons by one decision table (docs/verdict.md, "The
next step").

The reasons of a verdict (:mod:`cmcfit.fitting.verdict`) each say what is wrong and what would
fix it; :func:`next_step` picks the one thing to do first: the first row of :data:`TABLE` whose
codes the verdict has. What the step does is an :class:`NextStep` ``action``:

``use``
    The fit is ok: use the model.
``accept``
    A warning that no new recording removes (the literal problem, a d on its prior, a two-stage
    check): use the model with the caveat said.
``refit``
    The same trials with a corrected input (``changes``: the side, a swap of two markers, the
    order of T1–T3), then fit again; or by the default method (``changes``: ``method``) when a
    fit's only doubt is a calibrated cone as wide as its method's own error (``wide_cone``
    whose widest term is the method's bias, docs/validation.md).
``fit_alone``
    Two repetitions disagree and the reported answer is one repetition's: fit that one alone
    (``repetition``, 1-based; the step names the command). It never leaves out the repetition
    whose answer was reported: when that one is the doubtful one, the step is ``record``.
``relabel``
    Label swaps at named samples: edit the labels in the capture software, then fit again.
``record``
    Record again, and the step says what the new recording needs (markers, movement, samples,
    repetitions), with every need of the verdict's reasons in one sentence.

Each step leads away from its reasons: a ``refit`` removes the input mistake it names, a
``fit_alone`` leaves one repetition (whose next step is ``record``, a second repetition of the
same movement, never "fit a pair" again), and ``record`` and the others end the advice. The
advice graph has no loop (``tests/test_advice.py`` walks it on the lab-mistake cases).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from cmcfit.fitting.verdict import advised_term, methods_own, thumb_order, widest_axis
from cmcfit.names import DEFAULT_METHOD
from cmcfit.results import Quality, QualityThresholds, Reason

if TYPE_CHECKING:
    from cmcfit.model import FitResult

__all__ = ["ACTIONS", "CONE_NEEDS", "TABLE", "NextStep", "fit_command", "next_step", "with_next_step"]

#: What a next step does (module docstring).
ACTIONS = ("use", "accept", "refit", "fit_alone", "relabel", "record")

#: What a new recording needs to narrow a calibrated cone, by the cone's widest term (the
#: method's own bias is narrowed by the default method, not by a recording).
CONE_NEEDS = {
    "artifact": "the markers on bony landmarks and firmly attached (the rms says they move on "
                "the skin)",
    "between": "the same movement in both repetitions (their own axes were far apart)",
    "two_dof": "a circumduction covering FE and AA together (the 2-DOF check moved away from "
               "the answer)",
    "bootstrap": "a longer recording or a larger movement (the answer moved with its own "
                 "samples)",
}

#: The decision table: (codes, action), the first row whose codes the verdict has wins.
TABLE: tuple[tuple[frozenset[str], str], ...] = (
    (frozenset({"very_high_rms"}), "record"),
    (frozenset({"identical_repetitions"}), "record"),
    (frozenset({"frame_convention"}), "refit"),
    (frozenset({"thumb_marker_order"}), "refit"),
    (frozenset({"non_rigid_segment", "thin_triangle", "degenerate_triangle"}), "record"),
    (frozenset({"many_frame_jumps"}), "record"),
    (frozenset({"inadmissible", "on_boundary", "unidentified_dof"}), "record"),
    (frozenset({"repetitions_disagree", "cv_mismatch"}), "fit_alone"),
    (frozenset({"frame_jumps"}), "relabel"),
    (frozenset({"few_samples", "high_rms", "ambiguous"}), "record"),
    (frozenset({"single_repetition"}), "record"),
    (frozenset({"wide_cone"}), "record"),
    (frozenset({"on_prior", "two_dof_apart", "literal_degenerate"}), "accept"),
)


@dataclass(frozen=True)
class NextStep:
    """The one thing to do after a fit.

    Attributes
    ----------
    action : str
        One of :data:`ACTIONS`.
    text : str
        The sentence printed as ``next step: …`` (model file ``quality.next_step``).
    changes : dict
        ``refit``: ``side`` (the other hand), ``swap`` (two protocol markers to exchange in the
        map) or ``order`` (the protocol names of the markers now mapped to T1, T2, T3).
    repetition : int or None
        ``fit_alone``: the repetition to fit alone (1-based).
    """

    action: str
    text: str
    changes: dict[str, Any] = field(default_factory=dict)
    repetition: int | None = None


def fit_command(result: FitResult, files: list[str], *, side: str | None = None,
                labels: dict[str, str] | None = None, method: str | None = None) -> str:
    """``cmcfit fit FILES --map MAP --side SIDE [--method M]``: the command that fits ``files``
    as this fit was run (the map as given, when the model remembers it; ``--method`` unless the
    fit's method is the default, :data:`cmcfit.names.DEFAULT_METHOD`), or with another ``side``
    or map ``labels`` (written inline), or by another ``method``."""
    m = result.model
    method = method or m.method
    remembered = m.marker_map or {}
    given = remembered.get("given")
    if labels is not None:
        given = ",".join(f"{k}={v}" for k, v in labels.items())
        if remembered.get("h3_side", "radial") != "radial":
            given += f",h3_side={remembered['h3_side']}"
    parts = ["cmcfit fit", *files]
    if given:
        parts += ["--map", f"'{given}'" if "," in given or " " in given else given]
    parts += ["--side", side or m.side]
    if method != DEFAULT_METHOD:  # the CLI's default needs no flag; every other method one
        parts += ["--method", method]
    return " ".join(parts)


def _corrected(result: FitResult, files: list[str], changes: dict[str, Any]) -> str:
    """The command with the corrections of a ``refit`` step."""
    labels = dict((result.model.marker_map or {}).get("labels") or {})
    if labels and "swap" in changes:
        a, b = changes["swap"]
        labels[a], labels[b] = labels[b], labels[a]
    if labels and "order" in changes:
        old = dict(labels)
        for have, want in zip(("T1", "T2", "T3"), changes["order"]):
            labels[want] = old[have]
    new_map = labels if labels and {"swap", "order"} & set(changes) else None
    return fit_command(result, files, side=changes.get("side"), labels=new_map,
                       method=changes.get("method"))


def _by_code(q: Quality) -> dict[str, list[Reason]]:
    out: dict[str, list[Reason]] = {}
    for r in q.reasons:
        out.setdefault(r.code, []).append(r)
    return out


def _needs(by: dict[str, list[Reason]], result: FitResult, th: QualityThresholds) -> list[str]:
    """What a new recording needs, from every reason a recording fixes."""
    need: list[str] = []
    if "very_high_rms" in by:
        need.append("the six markers of the protocol (H1–H3 on the dorsum of the 2nd/3rd "
                    "metacarpals, T1–T3 on the thumb metacarpal of the same hand; if the map "
                    "is wrong, check it against `cmcfit markers FILE` first)")
    segs = {"thumb" if "the thumb segment" in r.message else "hand"
            for r in by.get("non_rigid_segment", [])}
    if "thumb" in segs:
        need.append("all three thumb markers on the thumb metacarpal (base, head radial, head "
                    "ulnar), none on a phalanx")
    if "hand" in segs:
        need.append("the hand markers on bony landmarks of the 2nd and 3rd metacarpals, "
                    "fingers still")
    if {"thin_triangle", "degenerate_triangle", "many_frame_jumps"} & set(by):
        need.append("each segment's third marker at least 10 mm off the line of the other two "
                    f"(a smallest triangle angle of {th.thin_triangle_deg:g}° or more)")
    moves = {"inadmissible", "on_boundary", "unidentified_dof", "ambiguous", "high_rms"}
    if moves & set(by):
        rom = result.rom_deg
        more = "".join(f", at least {th.min_range_deg:g}° of {name} ({name} moved {v:.0f}° here)"
                       for name, v in (("FE", rom.fe), ("AA", rom.aa)) if v < th.min_range_deg)
        need.append("a circumduction of the thumb, FE and AA together in one movement, not an "
                    "isolated flexion or abduction" + more)
    if "few_samples" in by:
        need.append(f"at least {th.min_samples} samples with all six markers (record longer or "
                    "fill the gaps)")
    if "wide_cone" in by and result.cone is not None:
        for term in dict.fromkeys(advised_term(result.cone, a) for a in ("fe", "aa")):
            if term in CONE_NEEDS and not methods_own(result.cone, term):
                need.append(CONE_NEEDS[term])
    if len(result.repetitions) == 1 or "identical_repetitions" in by:
        need.append("two separate repetitions of the movement, fitted together")
    return need


def _cone_is_the_methods(result: FitResult, th: QualityThresholds) -> bool:
    """Whether the widest term of the fit's widest calibrated cone is the method's own (its
    bias, or its distance to the default method's criterion: :func:`verdict.methods_own`)."""
    cone = result.cone
    if cone is None:
        return False
    return methods_own(cone, cone.widest_term(widest_axis(cone, th)))


def _frame_fix(result: FitResult) -> tuple[dict[str, Any], str]:
    """The input correction that ``frame_convention`` points to, from the FE axis location."""
    y, z = float(result.model.p_h[1]), float(result.model.p_h[2])
    other = "left" if result.model.side == "right" else "right"
    if y <= 0 and z >= 0:
        return {"swap": ("H2", "H3")}, ("exchange H2 and H3 in the map (or set h3_side=ulnar "
                                        "for a marker set whose H3 sits ulnar of the H1–H2 line)")
    if y > 0 and z >= 0:
        return {"side": other}, f"fit it as a {other} hand (--side {other})"
    if y <= 0 and z < 0:
        return ({"side": other, "swap": ("H2", "H3")},
                f"fit it as a {other} hand (--side {other}) with H2 and H3 exchanged")
    return {}, ("check that T1–T3 are the thumb's markers and H1–H3 the hand's "
                "(`cmcfit markers FILE`)")


def _order_fix(result: FitResult) -> tuple[dict[str, Any], str]:
    t = result.model.thumb_markers_mm
    order = None
    if t is not None:
        t = np.asarray(t, dtype=float)
        d12, d13, d23 = (float(np.linalg.norm(t[j] - t[i])) for i, j in ((0, 1), (0, 2), (1, 2)))
        order = thumb_order(d12, d13, d23, QualityThresholds().marker_order_mm)
    if order is None:
        return {}, "check T1–T3 in the map (T1 base, T2 distal radial, T3 distal ulnar)"
    fix = ", ".join(f"{want} = the marker now mapped to {have}"
                    for have, want in zip(("T1", "T2", "T3"), order) if have != want)
    return {"order": order}, f"correct the thumb markers of the map ({fix})"


def next_step(result: FitResult, quality: Quality | None = None,
              thresholds: QualityThresholds | None = None) -> NextStep:
    """The next step of a fit: the first row of :data:`TABLE` that the verdict's codes meet.

    Parameters
    ----------
    result : FitResult
        The fit (its repetitions, cross-validation choice, joint search, model: side, map,
        thumb markers, FE axis location).
    quality : Quality, optional
        Default ``result.quality``.
    thresholds : QualityThresholds, optional
        The thresholds quoted (only where the data fell short of them).

    Returns
    -------
    NextStep
    """
    q = quality if quality is not None else result.quality
    th = thresholds or QualityThresholds()
    if q is None or q.verdict == "ok" and not q.reasons:
        return NextStep("use", "none: the model can be used (cmcfit angles MODEL TRIAL)")
    by = _by_code(q)
    files = [r.source for r in result.repetitions]
    action = next((a for codes, a in TABLE if codes & set(by)), "accept")
    if (action == "record" and set(by) <= {"wide_cone", "on_prior", "literal_degenerate"}
            and _cone_is_the_methods(result, th) and result.model.method != DEFAULT_METHOD):
        changes = {"method": DEFAULT_METHOD}
        return NextStep("refit", f"fit with the default method, whose calibrated cone is "
                                 f"narrower than this method's own error: "
                                 f"{_corrected(result, files, changes)}", changes=changes)
    check = "check the new recording with `cmcfit check TRIAL --map MAP` before fitting it"
    if action == "record":
        return NextStep("record", f"record again, with {'; '.join(_needs(by, result, th))}; "
                                  f"{check} (docs/protocol.md)")
    if action == "refit":
        changes, what = (_frame_fix(result) if "frame_convention" in by
                         else _order_fix(result))
        return NextStep("refit", f"{what}, then fit again: {_corrected(result, files, changes)}",
                        changes=changes)
    if action == "fit_alone":
        doubted = next((r.repetition for c in ("repetitions_disagree", "cv_mismatch")
                        for r in by.get(c, []) if r.repetition is not None), None)
        kept = result.cross_validation.choice + 1 if result.joint is None else None
        if doubted is None or doubted == kept:
            return NextStep("record", "record both repetitions again, with the same map, side "
                                      "and movement (a circumduction covering FE and AA "
                                      f"together): the reported answer is the doubtful one; "
                                      f"{check}")
        keep = 3 - doubted
        return NextStep("fit_alone",
                        f"fit repetition {keep} alone, leaving out repetition {doubted} (the "
                        f"doubtful one): {fit_command(result, [files[keep - 1]])}; or record "
                        "both again", repetition=keep)
    if action == "relabel":
        where = by["frame_jumps"][0].advice
        return NextStep("relabel", f"{where}")
    caveat = {"on_prior": "report d as not determined by this trial (the prior sets it)",
              "two_dof_apart": "compare with --method anatomy and --method recon2 on the same "
                               "trials before relying on the AA axis",
              "literal_degenerate": "nothing to change: the admissible answer is the one "
                                    "reported"}
    said = [caveat[c] for c in caveat if c in by]
    return NextStep("accept", "use the model with the caveat: " + "; ".join(said or
                    [r.advice for r in q.reasons[:1]]))


def with_next_step(result: FitResult, thresholds: QualityThresholds | None = None) -> FitResult:
    """The fit with ``quality.next_step`` set from its reasons (nothing for a fit without a
    verdict)."""
    if result.quality is None:
        return result
    step = next_step(result, thresholds=thresholds)
    return replace(result, quality=replace(result.quality, next_step=step.text))
