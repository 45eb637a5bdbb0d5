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

from cmcfit.fitting.locate import Locations, locate, locate_dense, physical_sign
from cmcfit.fitting.motion import RelativeMotion
from cmcfit.joint import dh_rotation, joint_angles
from cmcfit.names import Objective
from cmcfit.options import KernelWeights, Weights
from cmcfit.results import Admissible, Feasibility

__all__ = [
    "COSTS",
    "Admissible",
    "Evaluation",
    "Feasibility",
    "RobustOptions",
    "anatomy_cost",
    "anatomy_robust_cost",
    "angle_range",
    "arc_range",
    "evaluate",
    "feasibility_of_angles",
    "recon2_cost",
    "recon3_cost",
    "robust_terms",
    "trimmed_arc",
    "two_dof_rms",
]


def angle_range(a: np.ndarray) -> float:
    """max − min of an angle sequence, radians (the angles are already canonical)."""
    return float(np.max(a) - np.min(a))


def feasibility_of_angles(theta: np.ndarray) -> Feasibility:
    """The admissibility facts of canonical angles, shape (n_samples, 3), radians (θ1, θ3
    shifted by their 5° modes): shortest arcs and mode-centred ranges of θ1 and θ3, θ2's
    extremes."""
    return Feasibility(fe_arc=arc_range(theta[:, 0]), aa_arc=arc_range(theta[:, 2]),
                       fe_mode_range=angle_range(theta[:, 0]),
                       aa_mode_range=angle_range(theta[:, 2]),
                       theta2_min=float(np.min(theta[:, 1])),
                       theta2_max=float(np.max(theta[:, 1])))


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
        return feasibility_of_angles(self.theta)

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


def _terms(theta: np.ndarray, loc: Locations, w: Weights | KernelWeights, arc: bool = True) -> dict:
    sigma2 = w.kernel.sigma_ps_rad
    t2 = theta[:, 1]
    ps = float(np.mean((t2 - t2.mean()) ** 2) / (2 * sigma2**2))
    rng = arc_range if arc else angle_range
    r1 = rng(theta[:, 0])
    rom = rng(theta[:, 2]) / r1 if r1 > 0 else np.inf
    dterm = float((loc.d_physical - w.mu_d_mm) ** 2 / (2 * w.sigma_d_mm**2))
    return {"total": ps + rom + dterm, "ps": ps, "rom": float(rom), "d": dterm}


def evaluate(
    motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray, weights: Weights | KernelWeights | None = None,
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
    motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray, weights: Weights | KernelWeights | None = None
) -> float:
    """The anatomy-based cost of a candidate (see the module docstring)."""
    return evaluate(motion, zh, zt, weights).total


def recon3_cost(
    motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray, weights: Weights | KernelWeights | None = None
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
    motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray, weights: Weights | KernelWeights | None = None
) -> float:
    """Marker reconstruction RMS of the 2-DOF model (θ2 fixed to its mean), mm."""
    return two_dof_rms(motion, evaluate(motion, zh, zt, weights))


# ------------------------------------------------------------------ the robust variant


@dataclass(frozen=True)
class RobustOptions:
    """Settings of the robust anatomy cost (docs/robust.md).

    Parameters
    ----------
    trim : float
        Fraction of the samples trimmed at each end of the θ1 and θ3 arcs and of θ2's extremes,
        in [0, 0.25) (default 0.01: the 1st–99th percentile spread).
    scale : {"mad", "sd"}
        Spread of θ2 in the PS term: 1.4826 · median absolute deviation from the median (equal to
        the SD for normal data), or the plain SD.
    huber_k : float
        Huber threshold of the location fit, in multiples of the median marker residual norm
        (> 0; ``inf``: ordinary least squares).
    iterations : int
        IRLS iterations of the location fit after the ordinary solution (>= 0).
    """

    trim: float = 0.01
    scale: str = "mad"
    huber_k: float = 2.0
    iterations: int = 3

    def __post_init__(self) -> None:
        if not (0 <= self.trim < 0.25):
            raise ValueError(f"Expected `trim` in [0, 0.25), got {self.trim}")
        if self.scale not in ("mad", "sd"):
            raise ValueError(f"Expected `scale` 'mad' or 'sd', got {self.scale!r}")
        if not self.huber_k > 0:
            raise ValueError(f"Expected `huber_k` > 0, got {self.huber_k}")
        if int(self.iterations) < 0:
            raise ValueError(f"Expected `iterations` >= 0, got {self.iterations}")

    def to_dict(self) -> dict:
        return asdict(self)


def trimmed_arc(a: np.ndarray, trim: float) -> float:
    """Trimmed spread of angles on the circle, radians.

    The angles are unrolled along the shortest arc that holds them all (:func:`arc_range`: from
    the sample after the largest gap, counter-clockwise), and the spread is the distance between
    the ``trim`` and ``1 − trim`` quantiles along that arc (linear interpolation). With
    ``trim=0`` it is :func:`arc_range` itself.

    Parameters
    ----------
    a : ndarray, shape (n,)
        Angles, radians.
    trim : float
        Fraction trimmed at each end, in [0, 0.5).

    Examples
    --------
    >>> import numpy as np
    >>> a = np.radians(np.r_[np.linspace(-40.0, 40.0, 99), 150.0])
    >>> round(float(np.degrees(trimmed_arc(a, 0.0))), 6), round(float(np.degrees(
    ...     trimmed_arc(a, 0.01))), 3)
    (190.0, 80.292)
    """
    s = np.sort(np.mod(np.asarray(a, dtype=float), 2 * np.pi))
    if s.size == 0:
        return 0.0
    gaps = np.diff(np.r_[s, s[0] + 2 * np.pi])
    start = s[(int(np.argmax(gaps)) + 1) % s.size]
    u = np.mod(s - start, 2 * np.pi)
    if trim == 0:
        return float(u.max())
    lo, hi = np.quantile(u, [trim, 1 - trim])
    return float(hi - lo)


def _spread(t2: np.ndarray, scale: str) -> float:
    """Spread of θ2: the SD, or 1.4826 · MAD (radians)."""
    if scale == "sd":
        return float(np.sqrt(np.mean((t2 - t2.mean()) ** 2)))
    return float(1.482602218505602 * np.median(np.abs(t2 - np.median(t2))))


def locate_huber(motion: RelativeMotion, R_h: np.ndarray, theta1: np.ndarray,
                 opts: RobustOptions) -> Locations:
    """Location parameters by iteratively reweighted least squares with Huber weights.

    The 13 unknowns of :func:`~cmcfit.fitting.locate.locate` (``ph``, ``d``, ``q1..q3``) solve
    the weighted normal equations (a 13 × 13 system from O(N) weighted sums); each sample-marker
    (k, i) has weight ``min(1, c / e_ki)``, ``e_ki`` its 3-D residual norm and ``c`` =
    ``opts.huber_k`` times the median of the norms, updated ``opts.iterations`` times from the
    ordinary solution (weights 1).

    Returns
    -------
    Locations
        ``sse`` is the unweighted sum of squared residuals at the robust solution.
    """
    N = motion.n
    u1 = np.stack([-np.sin(theta1), np.cos(theta1), np.zeros(N)], axis=-1)
    b = u1 @ R_h.T  # (N, 3)
    y = np.asarray(motion.p, dtype=float) - motion.offset  # (N, 3, 3), centred for conditioning
    R = motion.R
    w = np.ones((N, 3))
    bR = np.einsum("ni,nij->nj", b, R)  # b^T Rm, (N, 3)
    by = np.einsum("ni,nmi->nm", b, y)  # b · y_i, (N, 3)
    Rty = np.einsum("nji,nmj->nmi", R, y)  # Rm^T y_i, (N, 3, 3)
    x: np.ndarray = np.zeros(13)
    res = y
    for it in range(int(opts.iterations) + 1):
        if it > 0:
            e = np.linalg.norm(res, axis=2)
            c = opts.huber_k * float(np.median(e))
            if not (np.isfinite(c) and c > 0):
                break
            w = np.minimum(1.0, c / np.maximum(e, 1e-300))
        sw = w.sum()
        A = np.zeros((13, 13))
        r = np.zeros(13)
        wk = w.sum(axis=1)
        A[:3, :3] = sw * np.eye(3)
        A[:3, 3] = A[3, :3] = wk @ b
        A[3, 3] = sw
        r[:3] = np.einsum("nm,nmi->i", w, y)
        r[3] = float(np.sum(w * by))
        for i in range(3):
            sl = slice(4 + 3 * i, 7 + 3 * i)
            A[:3, sl] = np.einsum("n,nij->ij", w[:, i], R)
            A[sl, :3] = A[:3, sl].T
            A[3, sl] = A[sl, 3] = w[:, i] @ bR
            A[sl, sl] = w[:, i].sum() * np.eye(3)
            r[sl] = w[:, i] @ Rty[:, i]
        try:
            x = np.asarray(np.linalg.solve(A, r), dtype=float)
        except np.linalg.LinAlgError:
            x = np.asarray(np.linalg.lstsq(A, r, rcond=None)[0], dtype=float)
        q = x[4:].reshape(3, 3)
        res = x[:3] + x[3] * b[:, None, :] + np.einsum("nij,mj->nmi", R, q) - y
    p_hc, d, q = x[:3], float(x[3]), x[4:].reshape(3, 3)
    c = y.mean(axis=1)
    side = physical_sign(float(np.mean(np.einsum("ni,ni->n", b, c - p_hc))))
    return Locations(p_h=p_hc + motion.offset, d=d, q=q, sse=float(np.sum(res**2)), n=N,
                     side_sign=side)


def robust_terms(
    motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray, weights: Weights | KernelWeights | None = None,
    options: RobustOptions | None = None,
) -> dict:
    """Terms of the robust anatomy cost of a candidate (docs/robust.md), numpy.

    The published cost with three robust parts: the θ1 and θ3 ranges are trimmed arcs
    (:func:`trimmed_arc`), the θ2 spread is ``1.4826 · MAD`` (:class:`RobustOptions`), and d
    comes from the Huber location fit (:func:`locate_huber`).

    Returns
    -------
    dict
        ``total``, ``ps``, ``rom``, ``d`` (the terms), ``d_physical`` (mm), ``fe_arc``,
        ``aa_arc`` (trimmed, radians), ``theta2_min``, ``theta2_max`` (the ``trim`` and
        ``1 − trim`` quantiles of θ2, radians), for the admissible set
        (:func:`robust_violation`).
    """
    w = weights or Weights()
    o = options or RobustOptions()
    zh = np.asarray(zh, dtype=float) / np.linalg.norm(zh)
    zt = np.asarray(zt, dtype=float) / np.linalg.norm(zt)
    theta, R_h, _ = joint_angles(motion.R, zh, zt)
    sigma2 = w.kernel.sigma_ps_rad
    t2 = theta[:, 1]
    ps = _spread(t2, o.scale) ** 2 / (2 * sigma2**2)
    r1 = trimmed_arc(theta[:, 0], o.trim)
    r3 = trimmed_arc(theta[:, 2], o.trim)
    rom = r3 / r1 if r1 > 0 else np.inf
    plain = o.iterations == 0 or not np.isfinite(o.huber_k)
    loc = locate(motion, R_h, theta[:, 0]) if plain else locate_huber(motion, R_h, theta[:, 0], o)
    dterm = float((loc.d_physical - w.mu_d_mm) ** 2 / (2 * w.sigma_d_mm**2))
    t2lo, t2hi = (np.quantile(t2, [o.trim, 1 - o.trim]) if o.trim > 0
                  else (float(t2.min()), float(t2.max())))
    return {"total": float(ps + rom + dterm), "ps": float(ps), "rom": float(rom), "d": dterm,
            "d_physical": float(loc.d_physical), "fe_arc": r1, "aa_arc": r3,
            "theta2_min": float(t2lo), "theta2_max": float(t2hi)}


def robust_violation(terms: dict, adm: Admissible) -> float:
    """How far the trimmed facts of :func:`robust_terms` lie outside the admissible set (radians,
    0 inside; the sum of the excesses, as for the plain cost)."""
    if not adm.enabled:
        return 0.0
    excess = adm.excesses(terms["fe_arc"], terms["aa_arc"], terms["theta2_min"],
                          terms["theta2_max"])
    return float(sum(max(v, 0.0) for v in excess.values()))


def anatomy_robust_cost(
    motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray, weights: Weights | KernelWeights | None = None
) -> float:
    """The robust anatomy cost of a candidate (default :class:`RobustOptions`; no constraint)."""
    return robust_terms(motion, zh, zt, weights)["total"]


#: Costs by method name; each has the signature ``cost(motion, zh, zt, weights) -> float``.
COSTS: dict[Objective, Callable[..., float]] = {
    "anatomy-robust": anatomy_robust_cost,
    "anatomy": anatomy_cost,
    "recon3": recon3_cost,
    "recon2": recon2_cost,
}
