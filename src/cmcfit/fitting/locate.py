"""Location parameters of the joint model by linear least squares (docs/method.md §2, eqs. 14–16).

For a candidate pair of axes, with the canonical ``Rh`` and θ1 known, every sample k and thumb
marker i gives three linear equations

    pmi(k) = ph + d · Rh u1(k) + Rm(k) · qi,     u1 = (−sin θ1, cos θ1, 0),

in 13 unknowns: ``ph`` (a point of the FE axis in the hand TCS), the directed distance ``d`` and the
three marker positions ``qi = Rt^T pti``. :func:`locate` solves the normal equations from the sums
prepared in :class:`~cmcfit.fitting.motion.RelativeMotion` plus four u1-weighted sums, after eliminating the
``qi`` (a 4 × 4 solve). :func:`locate_dense` is the plain 9N × 13 reference it is tested against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cmcfit.fitting.motion import RelativeMotion

__all__ = ["Locations", "locate", "locate_dense", "physical_sign", "residuals"]


@dataclass(frozen=True)
class Locations:
    """Solution of the location least squares.

    Attributes
    ----------
    p_h : ndarray, shape (3,)
        Origin of the hand FCS (a point of the FE axis) in the hand TCS, mm.
    d : float
        Directed distance from the FE axis to the AA axis along the PS axis, mm (the DH parameter
        for the axis signs used).
    q : ndarray, shape (3, 3)
        Row i: ``qi = Rt^T pti``, thumb marker i relative to the thumb FCS origin, in thumb TCS
        axes, mm.
    sse : float
        Sum of squared marker residuals, mm².
    n : int
        Number of samples.
    side_sign : float
        ``sign(mean_k b(k) · (c(k) − ph))``, with ``b = Rh u1`` and c the thumb-marker centroid:
        +1 when the AA axis lies on the thumb's side of the FE axis for positive d.
    """

    p_h: np.ndarray
    d: float
    q: np.ndarray
    sse: float
    n: int
    side_sign: float

    @property
    def rms_mm(self) -> float:
        """RMS over all marker samples of the 3-D reconstruction error, mm."""
        return float(np.sqrt(max(self.sse, 0.0) / (3 * self.n)))

    @property
    def d_physical(self) -> float:
        """Separation with the physical sign: > 0 when the AA axis is distal to the FE axis, mm."""
        return float(self.side_sign * self.d)


def physical_sign(value: float) -> float:
    """+1 for a non-negative value, −1 otherwise (a zero counts as distal)."""
    return 1.0 if value >= 0 else -1.0


def _solve4(A: np.ndarray, r: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.solve(A, r)
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(A, r, rcond=None)[0]


def locate(motion: RelativeMotion, R_h: np.ndarray, theta1: np.ndarray) -> Locations:
    """Location parameters from the normal equations (O(N) sums, one 4 × 4 solve).

    Parameters
    ----------
    motion : RelativeMotion
        Prepared repetition(s).
    R_h : ndarray, shape (3, 3)
        Canonical hand FCS in the hand TCS.
    theta1 : ndarray, shape (n,)
        Canonical FE angles, radians.

    Returns
    -------
    Locations
    """
    N = motion.n
    s1 = np.sin(theta1)
    c1 = np.cos(theta1)
    xh, yh = R_h[:, 0], R_h[:, 1]
    # Σ b(k) and Σ b(k)^T Rm(k), Σ b(k) · P(k), with b = Rh u1 = −s1 xh + c1 yh.
    B = -s1.sum() * xh + c1.sum() * yh
    M_s = np.einsum("n,nij->ij", s1, motion.R)
    M_c = np.einsum("n,nij->ij", c1, motion.R)
    G = -xh @ M_s + yh @ M_c
    h = -xh @ (s1 @ motion.p_sum) + yh @ (c1 @ motion.p_sum)
    S_R = motion.sum_R
    T = motion.sum_Rtp
    T_sum = T.sum(axis=0)
    A = np.empty((4, 4))
    A[:3, :3] = 3 * N * np.eye(3) - 3 * (S_R @ S_R.T) / N
    a12 = 3 * B - 3 * (S_R @ G) / N
    A[:3, 3] = a12
    A[3, :3] = a12
    A[3, 3] = 3 * N - 3 * (G @ G) / N
    r = np.empty(4)
    r[:3] = motion.sum_p - S_R @ T_sum / N
    r[3] = h - G @ T_sum / N
    x = _solve4(A, r)
    p_hc, d = x[:3], float(x[3])  # p_h relative to motion.offset
    q = (T - (S_R.T @ p_hc)[None, :] - d * G[None, :]) / N
    sse = motion.sum_pp - (p_hc @ motion.sum_p + d * h + np.sum(q * T))
    side = physical_sign(h / 3.0 - B @ p_hc)
    return Locations(p_h=p_hc + motion.offset, d=d, q=q, sse=float(sse), n=N, side_sign=side)


def residuals(
    motion: RelativeMotion, R_h: np.ndarray, theta1: np.ndarray, loc: Locations
) -> np.ndarray:
    """Marker residuals of a location solution, computed explicitly (no cancellation).

    Returns
    -------
    ndarray, shape (n, 3, 3)
        ``model − measured`` for each sample and thumb marker, hand TCS, mm.
    """
    u1 = np.stack([-np.sin(theta1), np.cos(theta1), np.zeros_like(theta1)], axis=-1)
    b = u1 @ R_h.T
    pred = loc.p_h + loc.d * b[:, None, :] + np.einsum("nij,mj->nmi", motion.R, loc.q)
    return pred - motion.p


def locate_dense(
    motion: RelativeMotion,
    R_h: np.ndarray,
    theta1: np.ndarray,
    *,
    R_thumb: np.ndarray | None = None,
) -> Locations:
    """Reference solution: the full 9N × 13 linear least squares, solved densely.

    Slow (it is the straightforward implementation); used to test :func:`locate` and the kernels.
    ``R_thumb`` (n, 3, 3) replaces the measured ``Rm`` by the orientation a model reproduces (the
    2-DOF model's, say); by default the 3-DOF model, which reproduces ``Rm`` exactly.
    """
    N = motion.n
    R = motion.R if R_thumb is None else R_thumb
    u1 = np.stack([-np.sin(theta1), np.cos(theta1), np.zeros(N)], axis=-1)
    b = u1 @ R_h.T
    A = np.zeros((N, 3, 3, 13))
    y = np.asarray(motion.p, dtype=float)
    for i in range(3):
        A[:, i, :, 0:3] = np.eye(3)
        A[:, i, :, 3] = b
        A[:, i, :, 4 + 3 * i : 7 + 3 * i] = R
    x, *_ = np.linalg.lstsq(A.reshape(9 * N, 13), y.reshape(9 * N), rcond=None)
    resid = A.reshape(9 * N, 13) @ x - y.reshape(9 * N)
    p_h, d, q = x[:3], float(x[3]), x[4:].reshape(3, 3)
    c = y.mean(axis=1)
    side = physical_sign(float(np.mean(np.einsum("ni,ni->n", b, c - p_h))))
    return Locations(p_h=p_h, d=d, q=q, sse=float(resid @ resid), n=N, side_sign=side)
