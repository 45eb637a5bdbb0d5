"""Costs of a candidate pair of axis directions, one signature for all of them.

Every cost is ``cost(motion, zh_hand, zt_thumb, weights) -> float`` and is a pure function of the
prepared :class:`~cmcfit.fitting.motion.RelativeMotion`. :func:`evaluate` computes everything about a
candidate once (canonical angles and frames, locations, cost terms, rms), and is what the fit uses
to report a solution.

The anatomy-based cost of Chang & Pollard (2008, eq. 7), minimised (angles in radians, d in mm):

    f = Σ(θ2 − mean θ2)² / (2 N σ2²)  +  range(θ3) / range(θ1)  +  (d − µd)² / (2 σd²)

with d the separation with its physical sign (> 0 when the AA axis is distal to the FE axis), so
that flipping either axis leaves the cost unchanged.

Ranges (docs/admissible.md): by default every range of θ1 and θ3 is the shortest arc of the circle
that holds all samples (2π minus the largest gap, :func:`arc_range`), which equals the published
mode-centred range (max − min after the shift by the 5° mode) whenever that is below 180°; with
``arc=False`` the mode-centred range itself (the literal published cost). :class:`Admissible` is
the anatomically admissible set the searches minimise over, :class:`Feasibility` the facts of one
candidate that decide membership.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from cmcfit.fitting.locate import Locations, locate, locate_dense
from cmcfit.fitting.motion import RelativeMotion
from cmcfit.joint import dh_rotation, joint_angles
from cmcfit.names import Objective

__all__ = [
    "COSTS",
    "Admissible",
    "Evaluation",
    "Feasibility",
    "Weights",
    "anatomy_cost",
    "angle_range",
    "arc_range",
    "evaluate",
    "recon2_cost",
    "recon3_cost",
    "two_dof_rms",
]


@dataclass(frozen=True)
class Weights:
    """Tuning parameters of the anatomy cost (the paper's values are the defaults).

    Parameters
    ----------
    sigma_ps_deg : float
        σ2, expected spread of the PS angle, degrees (> 0).
    mu_d_mm : float
        µd, expected FE–AA separation, mm (positive: AA axis distal).
    sigma_d_mm : float
        σd, expected variation of the separation, mm (> 0).
    """

    sigma_ps_deg: float = 5.0
    mu_d_mm: float = 5.0
    sigma_d_mm: float = 5.0

    def __post_init__(self) -> None:
        for name in ("sigma_ps_deg", "sigma_d_mm"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"Expected `{name}` > 0, got {v}")
        if not np.isfinite(self.mu_d_mm):
            raise ValueError(f"Expected a finite `mu_d_mm`, got {self.mu_d_mm}")

    def to_dict(self) -> dict:
        return asdict(self)


def angle_range(a: np.ndarray) -> float:
    """max − min of an angle sequence, radians (the angles are already canonical)."""
    return float(np.max(a) - np.min(a))


def arc_range(a: np.ndarray) -> float:
    """Shortest arc of the circle holding all angles: 2π minus the largest gap, radians.

    Parameters
    ----------
    a : ndarray, shape (n,)
        Angles in (−π, π], radians.

    Returns
    -------
    float
        In [0, 2π). Equal to the mode-centred range (:func:`angle_range` of the canonical angles)
        whenever that is below π − 5° (then the cut at mode ± π lies in the largest gap).

    Examples
    --------
    >>> import numpy as np
    >>> round(float(np.degrees(arc_range(np.radians([170.0, -170.0, 175.0])))), 6)
    20.0
    """
    s = np.sort(np.asarray(a, dtype=float))
    if s.size == 0:
        return 0.0
    gaps = np.diff(s)
    wrap = s[0] + 2 * np.pi - s[-1]
    gap = max(float(gaps.max()) if gaps.size else 0.0, float(wrap))
    return float(2 * np.pi - gap)


@dataclass(frozen=True)
class Admissible:
    """The anatomically admissible set the searches minimise over (docs/admissible.md).

    A candidate is admissible when the shortest arcs holding θ1 (FE) and θ3 (AA) are each at
    most ``max_range_deg`` and every sample's θ2 is at least ``singularity_margin_deg`` from 0°
    and 180°. Inside the set the cost is the published one; the searches rank every
    inadmissible candidate above every admissible one. ``enabled=False`` is the literal
    published problem: mode-centred ranges, no constraint.

    Parameters
    ----------
    enabled : bool
    max_range_deg : float
        Largest FE or AA range, degrees, in (0, 360].
    singularity_margin_deg : float
        Smallest distance of θ2 from 0° and 180°, degrees, in [0, 90).
    """

    enabled: bool = True
    max_range_deg: float = 180.0
    singularity_margin_deg: float = 10.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.max_range_deg) and 0 < self.max_range_deg <= 360):
            raise ValueError(f"Expected `max_range_deg` in (0, 360], got {self.max_range_deg}")
        m = self.singularity_margin_deg
        if not (np.isfinite(m) and 0 <= m < 90):
            raise ValueError(f"Expected `singularity_margin_deg` in [0, 90), got {m}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Admissible:
        return cls(**{k: data[k] for k in ("enabled", "max_range_deg", "singularity_margin_deg")
                      if k in data})


def _radians_of(deg: float) -> float:
    """The float ``r`` nearest ``deg2rad(deg)`` with ``rad2deg(r) == deg`` exactly (a conversion
    back and forth can be one or two ulps off); ``deg2rad(deg)`` when none is that close."""
    r = float(np.deg2rad(deg))
    for candidate in (r, *(np.nextafter(r, s * np.inf) for s in (1, -1))):
        c = float(candidate)
        for _ in range(3):
            if float(np.rad2deg(c)) == deg:
                return c
            c = float(np.nextafter(c, np.inf if float(np.rad2deg(c)) < deg else -np.inf))
    return r


#: The literal published problem (mode-centred ranges, no constraint).
LITERAL = Admissible(enabled=False)


@dataclass(frozen=True)
class Feasibility:
    """The facts about one candidate that decide whether it is admissible (radians).

    Attributes
    ----------
    fe_arc, aa_arc : float
        Shortest arcs holding all θ1 and all θ3 samples.
    fe_mode_range, aa_mode_range : float
        The published mode-centred ranges of θ1 and θ3.
    theta2_min, theta2_max : float
        Extremes of θ2 over the samples, in [0, π].
    """

    fe_arc: float
    aa_arc: float
    fe_mode_range: float
    aa_mode_range: float
    theta2_min: float
    theta2_max: float

    def violations(self, adm: Admissible) -> dict[str, float]:
        """The constraints this candidate violates and by how much (radians); empty if none."""
        lim = np.deg2rad(adm.max_range_deg)
        margin = np.deg2rad(adm.singularity_margin_deg)
        out = {
            "fe_range": self.fe_arc - lim,
            "aa_range": self.aa_arc - lim,
            "theta2_low": margin - self.theta2_min,
            "theta2_high": self.theta2_max - (np.pi - margin),
        }
        return {k: float(v) for k, v in out.items() if v > 0}

    def admissible(self, adm: Admissible) -> bool:
        """Inside the admissible set (always True when ``adm`` is disabled)."""
        return (not adm.enabled) or not self.violations(adm)

    def boundary_distance_deg(self, adm: Admissible) -> float:
        """Smallest distance to the admissible set's boundary, degrees (negative outside)."""
        lim = adm.max_range_deg
        margin = adm.singularity_margin_deg
        d = [lim - np.rad2deg(self.fe_arc), lim - np.rad2deg(self.aa_arc),
             np.rad2deg(self.theta2_min) - margin, 180.0 - margin - np.rad2deg(self.theta2_max)]
        return float(min(d))

    def to_dict(self) -> dict:
        """Degrees, for a model file."""
        return {k + "_deg": float(np.rad2deg(v)) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict) -> Feasibility:
        """Inverse of :meth:`to_dict`: the radians that :meth:`to_dict` writes back as the same
        degrees, bit for bit (so a model file reads back into an equal result)."""
        return cls(**{k: _radians_of(float(data[k + "_deg"])) for k in cls.__dataclass_fields__})

    @classmethod
    def of_angles(cls, theta: np.ndarray) -> Feasibility:
        """Facts of canonical angles (n, 3), radians (θ1, θ3 shifted by their 5° modes)."""
        return cls(fe_arc=arc_range(theta[:, 0]), aa_arc=arc_range(theta[:, 2]),
                   fe_mode_range=angle_range(theta[:, 0]),
                   aa_mode_range=angle_range(theta[:, 2]),
                   theta2_min=float(np.min(theta[:, 1])),
                   theta2_max=float(np.max(theta[:, 1])))


@dataclass(frozen=True)
class Evaluation:
    """Everything about one candidate pair of axes on one data set.

    Attributes
    ----------
    zh, zt : ndarray, shape (3,)
        FE axis in the hand TCS and AA axis in the thumb TCS (unit, as given).
    theta : ndarray, shape (n, 3)
        Canonical joint angles (θ1, θ2, θ3), radians.
    R_h : ndarray, shape (3, 3)
        Canonical hand FCS in the hand TCS.
    R_t : ndarray, shape (3, 3)
        Canonical thumb TCS in the thumb FCS.
    loc : Locations
        Location least squares.
    terms : dict
        Anatomy cost terms ``ps``, ``rom``, ``d`` and their sum ``total``.
    arc : bool
        The ranges of the RoM term and of :attr:`ranges` are shortest arcs (True) or
        mode-centred (False, the literal published cost).
    """

    zh: np.ndarray
    zt: np.ndarray
    theta: np.ndarray
    R_h: np.ndarray
    R_t: np.ndarray
    loc: Locations
    terms: dict
    arc: bool = True

    @property
    def feasibility(self) -> Feasibility:
        """Arcs, mode-centred ranges and θ2 extremes of this candidate."""
        return Feasibility.of_angles(self.theta)

    @property
    def ranges(self) -> tuple[float, float, float]:
        """Ranges of (θ1, θ2, θ3), radians: arcs or mode-centred as :attr:`arc` says (θ2 has no
        wrap: max − min)."""
        t = self.theta
        rng = arc_range if self.arc else angle_range
        return rng(t[:, 0]), angle_range(t[:, 1]), rng(t[:, 2])

    @property
    def total(self) -> float:
        return float(self.terms["total"])

    @property
    def rms_mm(self) -> float:
        return self.loc.rms_mm

    @property
    def p_t(self) -> np.ndarray:
        """Thumb TCS origin (T1) in the thumb FCS, mm: ``Rt q1``."""
        return self.R_t @ self.loc.q[0]


def _terms(theta: np.ndarray, loc: Locations, w: Weights, arc: bool = True) -> dict:
    sigma2 = np.deg2rad(w.sigma_ps_deg)
    t2 = theta[:, 1]
    ps = float(np.mean((t2 - t2.mean()) ** 2) / (2 * sigma2**2))
    rng = arc_range if arc else angle_range
    r1 = rng(theta[:, 0])
    rom = rng(theta[:, 2]) / r1 if r1 > 0 else np.inf
    dterm = float((loc.d_physical - w.mu_d_mm) ** 2 / (2 * w.sigma_d_mm**2))
    return {"total": ps + rom + dterm, "ps": ps, "rom": float(rom), "d": dterm}


def evaluate(
    motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray, weights: Weights | None = None,
    *, arc: bool = True,
) -> Evaluation:
    """Canonical angles, frames, locations and anatomy cost terms for one candidate.

    Parameters
    ----------
    motion : RelativeMotion
        Prepared data.
    zh : ndarray, shape (3,)
        FE axis direction in the hand TCS (normalised here).
    zt : ndarray, shape (3,)
        AA axis direction in the thumb TCS (normalised here).
    weights : Weights, optional
        Anatomy cost weights (paper defaults).
    arc : bool
        Ranges as shortest arcs (default) or mode-centred (the literal published cost).

    Returns
    -------
    Evaluation
    """
    w = weights or Weights()
    zh = np.asarray(zh, dtype=float) / np.linalg.norm(zh)
    zt = np.asarray(zt, dtype=float) / np.linalg.norm(zt)
    theta, R_h, R_t = joint_angles(motion.R, zh, zt)
    loc = locate(motion, R_h, theta[:, 0])
    return Evaluation(zh=zh, zt=zt, theta=theta, R_h=R_h, R_t=R_t, loc=loc,
                      terms=_terms(theta, loc, w, arc), arc=arc)


def anatomy_cost(
    motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray, weights: Weights | None = None
) -> float:
    """The anatomy-based cost of a candidate (see the module docstring)."""
    return evaluate(motion, zh, zt, weights).total


def recon3_cost(
    motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray, weights: Weights | None = None
) -> float:
    """Marker reconstruction RMS of the 3-DOF model for the candidate, mm (weights unused)."""
    return evaluate(motion, zh, zt, weights).rms_mm


def two_dof_rms(motion: RelativeMotion, ev: Evaluation) -> float:
    """Reconstruction RMS of the 2-DOF model of an evaluated candidate, mm.

    The model's thumb orientation with θ2 fixed to its mean, ``Rh Rz(θ1) Ry(mean θ2) Rz(θ3) Rt``,
    replaces the measured one, and the locations are solved again (dense least squares: this is
    the reference the kernel is tested against).
    """
    theta = ev.theta.copy()
    theta[:, 1] = theta[:, 1].mean()
    R2 = ev.R_h @ dh_rotation(theta) @ ev.R_t
    return locate_dense(motion, ev.R_h, ev.theta[:, 0], R_thumb=R2).rms_mm


def recon2_cost(
    motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray, weights: Weights | None = None
) -> float:
    """Marker reconstruction RMS of the 2-DOF model (θ2 fixed to its mean), mm."""
    return two_dof_rms(motion, evaluate(motion, zh, zt, weights))


#: Costs by method name; each has the signature ``cost(motion, zh, zt, weights) -> float``.
COSTS: dict[Objective, Callable[..., float]] = {
    "anatomy": anatomy_cost,
    "recon3": recon3_cost,
    "recon2": recon2_cost,
}
