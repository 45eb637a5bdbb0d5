"""The calibrated 95 % cone of a fit's axes: how far the truth can be (docs/validation.md,
"Calibrated cones").

A bootstrap of one recording sees only that recording's sampling variability: neither the
difference between two recordings of the same hand (the soft-tissue artifact is drawn anew each
time) nor the estimator's own bias. The calibrated cone is built from what a fit can observe
and was measured against the truth on phantom hands of two independent generators:

* ``bias``: the method's error floor, a constant per method and axis (the anatomy cost's AA axis
  is ~19° off even on exact data);
* ``artifact``: a term proportional to the fit's marker reconstruction rms (mm), which grows
  with the soft-tissue artifact and the noise;
* ``between``: a multiple of the angle between the two repetitions' own axes, the
  random-effect term of two recordings. A fit of one repetition has its own constants, and is
  charged with the spread two repetitions of its method typically show
  (:attr:`MethodTerms.typical_between`): its cone is never narrower than the two-repetition
  cone at that spread;
* ``two_dof``: a multiple of the angle between the fit's axis and the 2-DOF reconstruction
  over both axes polished from the fit's answer on all the data, beyond a free part (what the
  two criteria disagree by on exact data): a second criterion that moves away from an answer
  the data do not hold (for ``hybrid`` its own check, for the other search methods one
  polish, about a quarter of a second);
* ``bootstrap``: the moving-block bootstrap's cone, when one was run: the half-angle is the
  wider of the two (the ``between`` term already holds the sampling variability of a
  recording, so adding the two would count it twice).

The half-angle is the root sum of squares of the other terms, at most 90° (an axis is a line). The
constants (:data:`CALIBRATION`) were searched on 36 hands a level of each generator at the
exact, default and moderate levels: the most hands inside the cone in the worst generator and
level, with the median half-angle at most three times the median true error + 2° in each
(benchmarks/calibration.py; docs/validation.md has what they reach, method by method).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from cmcfit.results import LEVEL, CalibratedCone
from cmcfit.stats import line_angle_deg

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.fitting.motion import RelativeMotion
    from cmcfit.model import FitResult
    from cmcfit.results import Uncertainty

__all__ = ["CALIBRATION", "AxisTerms", "MethodTerms", "Observed", "calibrated_cone", "cone_of_fit",
           "observe", "widened"]

#: Largest half-angle of a cone about a line, degrees.
MAX_HALF_ANGLE_DEG = 90.0


@dataclass(frozen=True)
class AxisTerms:
    """The constants of one axis's cone for one method: ``bias`` (degrees), ``artifact``
    (degrees per mm of rms), ``between`` (a factor on the repetitions' angle), ``two_dof`` (a
    factor on the distance to the 2-DOF reconstruction beyond ``two_dof_free`` degrees, what
    the two criteria disagree by without a fault of the fit). Every term grows with what it
    reads, so more of any observation never narrows the cone."""

    bias: float
    artifact: float
    between: float
    two_dof: float
    two_dof_free: float = 0.0


@dataclass(frozen=True)
class MethodTerms:
    """One method's constants: with two repetitions and with one (``single``), and the angle
    two repetitions of this method are typically apart (``typical_between``: per axis, degrees
    at zero rms and per mm of rms; the median line over both generators), which a fit of one
    repetition is charged with: its cone is never narrower than a two-repetition fit's with
    that spread."""

    fe: AxisTerms
    aa: AxisTerms
    single_fe: AxisTerms
    single_aa: AxisTerms
    typical_between: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 0.0), (0.0, 0.0))

    def axis(self, axis: str, repetitions: int) -> AxisTerms:
        if repetitions >= 2:
            return self.fe if axis == "fe" else self.aa
        return self.single_fe if axis == "fe" else self.single_aa


def _t(bias: float, artifact: float, between: float, two_dof: float,
       two_dof_free: float = 0.0) -> AxisTerms:
    return AxisTerms(bias, artifact, between, two_dof, two_dof_free)


#: The measured constants per method, from ``python benchmarks/calibration.py --from-csv ROWS
#: --fit`` on 36 hands a level of both generators (seeds 0, 1 and 2; docs/validation.md
#: "Calibrated cones"): two repetitions held in 90 % of the hands of every cell where they can
#: be, then with errors 15 % larger than measured, the median half-angle at most 0.9 of the
#: sharpness limit; one repetition with the errors as measured; ``typical_between`` the
#: least-squares line through the cells' medians.
CALIBRATION: dict[str, MethodTerms] = {
    "anatomy": MethodTerms(fe=_t(6.5, 1, 1, 1.25), aa=_t(21, 8, 0, 1.5, 8),
                           single_fe=_t(5, 4, 0, 1), single_aa=_t(13.5, 10, 0, 1),
                           typical_between=((3.0, 1.5), (3.5, 3.0))),
    "recon3": MethodTerms(fe=_t(0.5, 25, 0.5, 1.25, 8), aa=_t(0.5, 12, 0.5, 1.5, 8),
                          single_fe=_t(0.5, 20, 0, 3, 8), single_aa=_t(0.5, 15, 0, 3, 8),
                          typical_between=((8.5, 8.0), (7.0, 8.5))),
    # recon2's AA errors are the 2-DOF criterion's own: its check cannot see them, and its
    # cone holds the truth in 78 % of the hands of the worst generator and level
    "recon2": MethodTerms(fe=_t(6.5, 6, 1, 3, 2), aa=_t(6, 0, 1.25, 1.5, 6),
                          single_fe=_t(7.5, 10, 0, 0), single_aa=_t(6.5, 10, 0, 0),
                          typical_between=((2.0, 4.0), (5.0, 5.0))),
    "anatomy-robust": MethodTerms(fe=_t(5.5, 3, 1.25, 1.5, 4), aa=_t(23.5, 8, 0, 2.5, 8),
                                  single_fe=_t(6.5, 3, 0, 1), single_aa=_t(28.5, 8, 0, 0.75),
                                  typical_between=((3.5, 1.5), (5.0, 3.5))),
    "hybrid": MethodTerms(fe=_t(5.5, 0, 0.5, 1.5), aa=_t(6.5, 6, 1, 2.5),
                          single_fe=_t(6, 1, 0, 1.25), single_aa=_t(6.5, 8, 0, 3),
                          typical_between=((3.5, 1.5), (5.5, 5.0))),
    # the literature's axes do not come from the data: their distance to a hand is the
    # spread of hands about them (the 95th percentile of the errors of either generator,
    # 23.4° and 31.6°, times 1.15), the same with one repetition
    "constant": MethodTerms(fe=_t(27, 0, 0, 0), aa=_t(36.5, 0, 0, 0),
                            single_fe=_t(27, 0, 0, 0), single_aa=_t(36.5, 0, 0, 0)),
}


@dataclass(frozen=True)
class Observed:
    """What a fit shows that the cone reads (degrees, mm).

    Attributes
    ----------
    rms_mm : float
        The fit's marker reconstruction rms.
    repetitions : int
        Repetitions fitted.
    between_fe_deg, between_aa_deg : float
        Angles between the two repetitions' own axes (NaN with one repetition).
    two_dof_fe_deg, two_dof_aa_deg : float
        Angles between the fit's axes and the 2-DOF reconstruction polished from them.
    """

    rms_mm: float
    repetitions: int
    between_fe_deg: float
    between_aa_deg: float
    two_dof_fe_deg: float
    two_dof_aa_deg: float

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Observed:
        """Inverse of :meth:`to_dict` (a cone's ``observed``, or a row of benchmarks)."""
        return cls(rms_mm=float(data["rms_mm"]), repetitions=int(data["repetitions"]),
                   between_fe_deg=float(data["between_fe_deg"]),
                   between_aa_deg=float(data["between_aa_deg"]),
                   two_dof_fe_deg=float(data["two_dof_fe_deg"]),
                   two_dof_aa_deg=float(data["two_dof_aa_deg"]))

    def to_dict(self) -> dict[str, float]:
        return {"rms_mm": float(self.rms_mm), "repetitions": int(self.repetitions),
                "between_fe_deg": float(self.between_fe_deg),
                "between_aa_deg": float(self.between_aa_deg),
                "two_dof_fe_deg": float(self.two_dof_fe_deg),
                "two_dof_aa_deg": float(self.two_dof_aa_deg)}


def calibrated_cone(method: str, observed: Observed,
                    bootstrap: Uncertainty | None = None, *,
                    calibration: Mapping[str, MethodTerms] | None = None
                    ) -> CalibratedCone | None:
    """The calibrated cone of a fit by ``method`` from what it shows.

    Parameters
    ----------
    method : str
        A method of :data:`CALIBRATION`.
    observed : Observed
    bootstrap : Uncertainty, optional
        The fit's bootstrap: its cones are a term too.
    calibration : mapping of str to MethodTerms, optional
        Other constants than :data:`CALIBRATION` (benchmarks/calibration.py holds constants
        searched on some rows against others).

    Returns
    -------
    CalibratedCone or None
        None for a method without constants.
    """
    terms = (CALIBRATION if calibration is None else calibration).get(method)
    if terms is None:
        return None
    halves: dict[str, float] = {}
    parts: dict[str, dict[str, float]] = {}
    for k, axis in enumerate(("fe", "aa")):
        p = _terms(terms.axis(axis, observed.repetitions), observed, axis)
        if observed.repetitions < 2:  # never narrower than two repetitions typically apart
            a, b = terms.typical_between[k]
            spread = a + b * max(observed.rms_mm, 0.0)
            typical = (replace(observed, between_fe_deg=spread) if axis == "fe"
                       else replace(observed, between_aa_deg=spread))
            two = _terms(terms.axis(axis, 2), typical, axis)
            if _rss(two) > _rss(p):
                p = two
        half = _rss(p)
        if bootstrap is not None:  # the bootstrap's own cone, where it is the wider
            p["bootstrap"] = float(getattr(bootstrap, axis).half_angle_deg)
            half = max(half, p["bootstrap"])
        parts[axis] = p
        halves[axis] = min(MAX_HALF_ANGLE_DEG, half)
    basis = "two repetitions" if observed.repetitions >= 2 else "one repetition"
    return CalibratedCone(fe_deg=halves["fe"], aa_deg=halves["aa"], level=LEVEL, method=method,
                          basis=basis, parts=parts, observed=observed.to_dict())


def _terms(t: AxisTerms, observed: Observed, axis: str) -> dict[str, float]:
    """The terms of one axis's cone, degrees."""
    between = getattr(observed, f"between_{axis}_deg")
    rms = max(observed.rms_mm, 0.0)
    return {"bias": t.bias, "artifact": t.artifact * rms,
            "between": t.between * (between if np.isfinite(between) else 0.0),
            "two_dof": t.two_dof * max(0.0, _finite(getattr(observed, f"two_dof_{axis}_deg"))
                                       - t.two_dof_free)}


def _rss(parts: dict[str, float]) -> float:
    return float(np.sqrt(sum(v * v for v in parts.values())))


def _finite(v: float) -> float:
    return float(v) if np.isfinite(v) else 0.0


def observe(result: FitResult, everything: RelativeMotion) -> Observed:
    """What ``result`` shows: its rms, its repetitions' spread and its distance from the 2-DOF
    reconstruction polished from its answer on ``everything`` (the fit's repetitions joined;
    a ``hybrid`` fit's own check when it has one)."""
    reps = result.repetitions
    nan = float("nan")
    two = len(reps) >= 2
    checks = getattr(result.joint, "checks", None)
    terms = CALIBRATION.get(result.model.method)
    reads = terms is not None and any(t.two_dof > 0 for t in (
        terms.fe, terms.aa, terms.single_fe, terms.single_aa))
    if not reads:  # no term reads it: no polish
        fe2 = aa2 = nan
    elif checks is not None:
        fe2, aa2 = float(checks.fe_to_two_dof_deg), float(checks.aa_to_two_dof_deg)
    else:
        from cmcfit.fitting.hybrid import two_dof_polish

        spec = result.spec
        r2 = two_dof_polish(everything, result.model.fe_axis,
                            result.model.aa_axis, weights=spec.kernel_weights,
                            reference=spec.reference_axes, options=spec.options)
        fe2 = float(line_angle_deg(result.model.fe_axis, r2.zh))
        aa2 = float(line_angle_deg(result.model.aa_axis, r2.zt))

    def apart(a: Sequence[float], b: Sequence[float]) -> float:
        return float(line_angle_deg(np.asarray(a, float), np.asarray(b, float))) if two else nan

    return Observed(
        rms_mm=float(result.rms_mm), repetitions=len(reps),
        between_fe_deg=apart(reps[0].fe_axis, reps[-1].fe_axis),
        between_aa_deg=apart(reps[0].aa_axis, reps[-1].aa_axis),
        two_dof_fe_deg=fe2, two_dof_aa_deg=aa2)


def cone_of_fit(result: FitResult, everything: RelativeMotion) -> CalibratedCone | None:
    """The calibrated cone of ``result``, a fit of the repetitions joined in ``everything``
    (None for a method without constants)."""
    if result.model.method not in CALIBRATION:
        return None
    return calibrated_cone(result.model.method, observe(result, everything), result.uncertainty)


def widened(cone: CalibratedCone, bootstrap: Uncertainty) -> CalibratedCone:
    """``cone`` with the bootstrap's cones as a term too (from its recorded observations)."""
    out = calibrated_cone(cone.method, Observed.from_dict(cone.observed), bootstrap)
    assert out is not None  # the cone's method has constants
    return out
