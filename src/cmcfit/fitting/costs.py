"""Costs of a candidate pair of axis directions, one signature for all of them.

Every cost is ``cost(motion, zh_hand, zt_thumb, weights) -> float`` and is a pure function of the
prepared :class:`~cmcfit.fitting.motion.RelativeMotion`. :func:`evaluate` computes everything about a
candidate once (canonical angles and frames, locations, cost terms, rms), and is what the fit uses
to report a solution.

The anatomy-based cost of Chang & Pollard (2008, eq. 7), minimised (angles in radians, d in mm):

    f = Σ(θ2 − mean θ2)² / (2 N σ2²)  +  range(θ3) / range(θ1)  +  (d − µd)² / (2 σd²)

with d the separation with its physical sign (> 0 when the AA axis is distal to the FE axis), so
that flipping either axis leaves the cost unchanged.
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
    "Evaluation",
    "Weights",
    "anatomy_cost",
    "angle_range",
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
    """

    zh: np.ndarray
    zt: np.ndarray
    theta: np.ndarray
    R_h: np.ndarray
    R_t: np.ndarray
    loc: Locations
    terms: dict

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


def _terms(theta: np.ndarray, loc: Locations, w: Weights) -> dict:
    sigma2 = np.deg2rad(w.sigma_ps_deg)
    t2 = theta[:, 1]
    ps = float(np.mean((t2 - t2.mean()) ** 2) / (2 * sigma2**2))
    r1 = angle_range(theta[:, 0])
    rom = angle_range(theta[:, 2]) / r1 if r1 > 0 else np.inf
    dterm = float((loc.d_physical - w.mu_d_mm) ** 2 / (2 * w.sigma_d_mm**2))
    return {"total": ps + rom + dterm, "ps": ps, "rom": float(rom), "d": dterm}


def evaluate(
    motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray, weights: Weights | None = None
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
                      terms=_terms(theta, loc, w))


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
