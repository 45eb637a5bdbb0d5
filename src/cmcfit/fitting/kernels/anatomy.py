"""The compiled anatomy cost and the reconstruction costs of one candidate (:func:`candidate_cost`,
one pass over the samples: :func:`_fused_pass`), and the batch entry point every anatomy search
calls (:func:`batch_tilt_costs`); the package docstring says how the pass is laid out."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from cmcfit.names import COMPILED_OBJECTIVES, INFEASIBLE

from ._common import (
    BIN,
    BLOCK,
    HALF,
    JIT,
    JIT_2DOF,
    NBINS,
    PI,
    TOP,
    TWO_PI,
    atan2_fast,
    b_and_g,
    block_sums,
    candidate_axes,
    cost_head,
    d_term,
    excess,
    frame_from_z,
    frames,
    rj_entries,
    solve_locations,
    theta2_sin_cos,
    wrap_angle,
)

#: Names of the values :func:`candidate_cost` returns, in order.
KERNEL_FIELDS = ("total", "ps", "rom", "d", "d_physical", "sse", "n", "sse_2dof", "total_literal",
                 "fe_arc", "aa_arc", "fe_mode_range", "aa_mode_range", "t2_min", "t2_max")


#: Which cost :func:`batch_costs` returns: the anatomy cost, or the reconstruction RMS (mm) of the
#: 3-DOF model or of the 2-DOF model (θ2 fixed to its mean).
METHOD_CODES: dict[str, int] = {name: code for code, name in enumerate(COMPILED_OBJECTIVES)}


@nb.njit(inline="always", **JIT)
def _psi(y: float, x: float) -> float:
    """The pseudo-angle of atan2(y, x) + π: a monotone map of (−π, π] onto (0, 4], piecewise
    linear in ``x / (|x| + |y|)`` (one division, no arctangent): 1 + x/s below the x axis, 3 − x/s
    on and above it, so −π⁺ ↦ 0⁺, −π/2 ↦ 1, 0 ↦ 2, π/2 ↦ 3 and π ↦ 4 (``(x, y) = 0`` ↦ 2, as
    atan2(0, 0) = 0)."""
    s = abs(x) + abs(y)
    r = x / s if s > 0 else 1.0
    return 1.0 + r if y < 0 else 3.0 - r


def _psi_tables(cells: int) -> tuple[np.ndarray, np.ndarray]:
    """Half-bin lookup of a pseudo-angle (:func:`_psi`): ``cells`` equal cells of (0, 4]; for
    each, the half-bin of its start and the pseudo-angle of the one half-bin boundary inside it
    (``inf`` if none). The boundaries −π + j · 2.5° are at least 0.0218 apart in pseudo-angle (its
    slope is at least 1/2 per radian), so a cell of 4/256 holds at most one."""
    theta = -math.pi + HALF * np.arange(1, 2 * NBINS)
    x, y = np.cos(theta), np.sin(theta)
    s = np.abs(x) + np.abs(y)
    bounds = np.where(y < 0, 1.0 + x / s, 3.0 - x / s)
    width = 4.0 / cells
    starts = width * np.arange(cells)
    base = np.searchsorted(bounds, starts, side="right")
    nxt = np.full(cells, np.inf)
    inside = (base < bounds.size) & (bounds[np.minimum(base, bounds.size - 1)] < starts + width)
    nxt[inside] = bounds[base[inside]]
    if np.any(np.diff(base) > 1) or np.any(np.diff(bounds) < width):
        raise AssertionError("a pseudo-angle cell holds more than one half-bin boundary")
    return base.astype(np.uint64), nxt


_PSI_CELLS = 256


_PSI_SCALE = _PSI_CELLS / 4.0


_PSI_TOP = np.uint64(_PSI_CELLS - 1)


_PSI_BASE, _PSI_NEXT = _psi_tables(_PSI_CELLS)


@nb.njit(inline="always", **JIT)
def _psi_half_bin(p):
    """The 2.5° half-bin (0 … 143) of the angle whose pseudo-angle is ``p`` (:func:`_psi`), as
    floor((θ + π) / 2.5°) (but for a sample within rounding of a boundary): a cell of
    :func:`_psi_tables` and one comparison. The cell index is clamped as an unsigned integer
    (π ↦ the last cell; a NaN, harmlessly, too)."""
    c = min(np.uint64(int(p * _PSI_SCALE)), _PSI_TOP)
    return _PSI_BASE[c] + np.uint64(p >= _PSI_NEXT[c])


@nb.njit(inline="always", **JIT)
def _psi_to_angle(p):
    """The angle of (−π, π] whose pseudo-angle (:func:`_psi`) is ``p`` (within a few ulp of
    atan2 of the original point), and ±inf unchanged (an empty half-bin's extremes)."""
    low = p < 2.0
    r = p - 1.0 if low else 3.0 - p
    a = abs(atan2_fast(1.0 - abs(r), r))
    a = -a if low else a
    return a if abs(p) < np.inf else p


#: Equal cells of the pseudo-angle per unit (:func:`_block_psi`): 144 cells of (0, 4], each at
#: most 2 / 36 rad = 3.2° wide (the pseudo-angle's slope is at least 1/2 per radian).
_CELLS_PER_UNIT = 36.0


#: Below this shortest arc (175°) the mode-centred range equals the arc (:func:`candidate_cost`).
_LITERAL_ARC = PI - 2 * HALF


@nb.njit(**JIT)
def _block_psi(Rs, Rh, Rtt, start, stop, p1, t2, p3, s1, c1, f1, f3):
    """As :func:`_block_angles` for the anatomy kernel, which needs θ1 and θ3 only binned: their
    pseudo-angles (:func:`_psi`, one division each, no arctangent) into ``p1``, ``p3``, their
    equal cells (``p · 36``, :data:`_CELLS_PER_UNIT`) into ``f1``, ``f3``, θ2 and sin θ1, cos θ1
    into ``t2``, ``s1``, ``c1``; a vectorised loop."""
    F = frames(Rh, Rtt)
    zt0, zt1, zt2 = Rtt[0, 2], Rtt[1, 2], Rtt[2, 2]
    for q in range(stop - start):
        k = np.uint64(start + q)
        rj33, a13, a23, a31, a32 = rj_entries(Rs, k, F, zt0, zt1, zt2)
        t2[q], s1[q], c1[q] = theta2_sin_cos(rj33, a13, a23)
        a = _psi(a23, a13)
        b = _psi(a32, -a31)
        p1[q] = a
        p3[q] = b
        f1[q] = a * _CELLS_PER_UNIT
        f3[q] = b * _CELLS_PER_UNIT


@nb.njit(**JIT)
def _bin_block(v1, v3, t2, f1, f3, L, n, lo1, hi1, lo3, hi3, lo2, hi2):
    """Add the first ``L`` values of ``v1``, ``v3`` to the bin counts ``n`` (288: those of
    ``v1``'s 144 bins, then of ``v3``'s) and extremes (``lo1``, ``hi1``, ``lo3``, ``hi3``, 144),
    and return the extremes of θ2 with those of ``t2[:L]``, starting from ``lo2``, ``hi2``.

    ``f1``, ``f3`` hold each value's bin as a float (its integer part, clamped as an unsigned
    integer to the last bin: a value on the top edge lands there, and, harmlessly, a NaN, whose
    conversion is the most negative integer). The values are pseudo-angles (:func:`_psi`), in
    equal cells (:func:`_block_psi`) or in the 2.5° half-bins (:func:`_half_bins`). Counts and
    extremes are exact, so the order of the samples does not matter.
    """
    H = 2 * NBINS
    for k in range(L):
        a = v1[k]
        b = v3[k]
        c = t2[k]
        j = min(np.uint64(int(f1[k])), TOP)
        i = min(np.uint64(int(f3[k])), TOP)
        n[j] += 1
        n[H + i] += 1
        lo1[j] = min(lo1[j], a)
        hi1[j] = max(hi1[j], a)
        lo3[i] = min(lo3[i], b)
        hi3[i] = max(hi3[i], b)
        lo2 = min(lo2, c)
        hi2 = max(hi2, c)
    return lo2, hi2


@nb.njit(inline="always", **JIT)
def _fold_bins(n, counts1, counts3):
    """The 5° bin counts (72 each) from the half-bin counts ``n`` of :func:`_bin_block`."""
    H = 2 * NBINS
    for j in range(NBINS):
        counts1[j] = n[2 * j] + n[2 * j + 1]
        counts3[j] = n[H + 2 * j] + n[H + 2 * j + 1]


@nb.njit(inline="always", **JIT)
def _sq_dev(t, L, m):
    """Σ (t[k] − m)² over the first ``L`` values (a vectorised loop)."""
    q = 0.0
    for k in range(L):
        e = t[k] - m
        q += e * e
    return q


@nb.njit(inline="always", **JIT)
def _clear_bins(n, lo1, hi1, lo3, hi3):
    """Empty counts and extremes (±inf) before a pass of :func:`_bin_block`."""
    n[:] = 0
    lo1[:] = np.inf
    hi1[:] = -np.inf
    lo3[:] = np.inf
    hi3[:] = -np.inf


@nb.njit(inline="always", **JIT)
def _extremes_to_angles(lo1, hi1, lo3, hi3):
    """The extremes of the bins, kept as pseudo-angles, into angles (:func:`_psi_to_angle`)."""
    for x in (lo1, hi1, lo3, hi3):
        for i in range(x.shape[0]):
            x[i] = _psi_to_angle(x[i])


@nb.njit(**JIT)
def _fused_pass(Rs, Ps, Rh, Rtt, buf, n, lo1, hi1, lo3, hi3):
    """Everything :func:`candidate_cost` needs from the samples, in one pass over them.

    Block by block (:data:`BLOCK` samples, in the L1 cache): θ2, sin/cos θ1 and the
    pseudo-angles of θ1 and θ3 with their cells into ``buf`` (:func:`_block_psi`); the
    u1-weighted sums of the location least squares and Σ θ2 (:func:`block_sums`); the block's
    sum of squared deviations of θ2 from its own mean, merged into the running one by Chan,
    Golub and LeVeque's update (no cancellation: as sound as two passes); then the cells of θ1
    and θ3 and the extremes of θ2 (:func:`_bin_block`).

    Parameters
    ----------
    Rs : ndarray, shape (9, N)
    Ps : ndarray, shape (3, N)
        As :func:`candidate_cost`.
    Rh, Rtt : ndarray, shape (3, 3)
        The hand frame of the candidate (columns xh, yh, zh) and the transposed thumb frame
        (columns xt', yt', zt).
    buf : ndarray, shape (7, ≥ min(N, BLOCK))
        Scratch space: a block's pseudo-angles of θ1, θ2, pseudo-angles of θ3, sin θ1, cos θ1
        and the cells of θ1 and θ3.
    n : ndarray of int64, shape (288,)
        Out: sample counts of the 144 equal cells of θ1's pseudo-angle, then of θ3's.
    lo1, hi1, lo3, hi3 : ndarray, shape (144,)
        Out: the smallest and largest angle (radians) of each cell of θ1 and θ3 (±inf when
        empty).

    Returns
    -------
    m2, v2 : float
        Mean and (population) variance of θ2, radians and radians².
    t2lo, t2hi : float
        Extremes of θ2, radians.
    B : ndarray, shape (3,)
        Σ b(k).
    G : ndarray, shape (3,)
        Σ b(k)^T Rm(k).
    h : float
        Σ b(k) · Σ_i p̃i(k), mm.
    """
    N = Rs.shape[1]
    xh0, xh1, xh2 = Rh[0, 0], Rh[1, 0], Rh[2, 0]
    yh0, yh1, yh2 = Rh[0, 1], Rh[1, 1], Rh[2, 1]
    p1 = buf[0]
    t2 = buf[1]
    p3 = buf[2]
    s1 = buf[3]
    c1 = buf[4]
    f1 = buf[5]
    f3 = buf[6]
    _clear_bins(n, lo1, hi1, lo3, hi3)
    t2lo = np.inf
    t2hi = -np.inf
    ss = 0.0
    sc = 0.0
    g0 = 0.0
    g1 = 0.0
    g2 = 0.0
    h = 0.0
    m2 = 0.0
    q2 = 0.0
    done = 0
    for start in range(0, N, BLOCK):
        stop = min(start + BLOCK, N)
        L = stop - start
        _block_psi(Rs, Rh, Rtt, start, stop, p1, t2, p3, s1, c1, f1, f3)
        bs, bc, b0, b1, b2, bh, bt = block_sums(Rs, Ps, start, stop, t2, s1, c1,
                                                 xh0, xh1, xh2, yh0, yh1, yh2)
        ss += bs
        sc += bc
        g0 += b0
        g1 += b1
        g2 += b2
        h += bh
        mb = bt / L
        qb = _sq_dev(t2, L, mb)
        total = done + L
        delta = mb - m2
        m2 += delta * (L / total)
        q2 += qb + delta * delta * (done * (L / total))
        done = total
        t2lo, t2hi = _bin_block(p1, p3, t2, f1, f3, L, n, lo1, hi1, lo3, hi3, t2lo, t2hi)
    _extremes_to_angles(lo1, hi1, lo3, hi3)
    B, G = b_and_g(ss, sc, g0, g1, g2, Rh)
    return m2, q2 / N, t2lo, t2hi, B, G, h


@nb.njit(**JIT)
def _half_bins(Rs, Rh, Rtt, buf, n, lo1, hi1, lo3, hi3):
    """The 2.5° half-bins of θ1 and θ3 (floor((θ + π) / 2.5°), :func:`_psi_half_bin`): counts
    ``n`` (288) and extremes (radians, 144 each), a second pass over the samples for the
    mode-centred ranges of a candidate whose arcs do not give them (:func:`candidate_cost`)."""
    N = Rs.shape[1]
    p1 = buf[0]
    p3 = buf[2]
    f1 = buf[5]
    f3 = buf[6]
    _clear_bins(n, lo1, hi1, lo3, hi3)
    for start in range(0, N, BLOCK):
        stop = min(start + BLOCK, N)
        L = stop - start
        _block_psi(Rs, Rh, Rtt, start, stop, p1, buf[1], p3, buf[3], buf[4], f1, f3)
        for k in range(L):
            f1[k] = _psi_half_bin(p1[k])
            f3[k] = _psi_half_bin(p3[k])
        _bin_block(p1, p3, p1, f1, f3, L, n, lo1, hi1, lo3, hi3, np.inf, -np.inf)
    _extremes_to_angles(lo1, hi1, lo3, hi3)


@nb.njit(inline="always", **JIT)
def _mode_of(counts: np.ndarray) -> float:
    """Centre of the most populated 5° bin (ties to the lowest), like joint.mode_5deg."""
    best = 0
    for i in range(1, NBINS):
        if counts[i] > counts[best]:
            best = i
    return -PI + (best + 0.5) * BIN


@nb.njit(inline="always", **JIT)
def _arc_from_bins(lo: np.ndarray, hi: np.ndarray) -> float:
    """Shortest arc holding all binned angles: 2π minus the largest gap between occupied
    half-bins (see :func:`_bins`), radians.

    Exact whenever the largest gap between the samples exceeds one half-bin (2.5°), since such a
    gap cannot lie inside a half-bin; otherwise (arc ≥ 357.5°) an upper bound at most 2.5° too
    long, 2π when every half-bin is occupied.
    """
    first = -1
    last = -1
    gap = 0.0
    for i in range(2 * NBINS):
        if lo[i] <= hi[i]:
            if first < 0:
                first = i
            else:
                gap = max(gap, lo[i] - hi[last])
            last = i
    if first < 0:
        return 0.0
    gap = max(gap, lo[first] + TWO_PI - hi[last])
    return TWO_PI - gap


@nb.njit(inline="always", **JIT)
def _mode_range_from_bins(lo: np.ndarray, hi: np.ndarray, m: float) -> float:
    """max − min of the angles after the shift by ``m`` and the wrap to (−π, π], from the
    half-bins: each half-bin lies on one side of the cut at m ± π, so the wrapped shift is
    monotone inside it and its extremes are those of its own extremes (the same floating-point
    operations as a pass over the samples)."""
    a_lo = np.inf
    a_hi = -np.inf
    for i in range(2 * NBINS):
        if lo[i] <= hi[i]:
            x = wrap_angle(lo[i] - m)
            y = wrap_angle(hi[i] - m)
            a_lo = min(a_lo, min(x, y))
            a_hi = max(a_hi, max(x, y))
    return a_hi - a_lo


@nb.njit(**JIT_2DOF)
def _two_dof_sums(Rs, P9, C, Rh, Rtt, m2):
    """Sums of the 2-DOF least squares: the model's rotation with θ2 fixed to its mean.

    ``R2(k) = Rh Rz(θ1) Ry(m2) Rz(θ3) Rt``; with ``J = Rz(θ1) Ry(m2) Rz(θ3)``, Σ R2 = Rh (Σ J) Rt,
    Σ b^T R2 = (Σ sin θ3, Σ cos θ3, 0) Rt and Σ R2^T p̃i = Rt^T Σ J^T (Rh^T p̃i). cos and sin of
    θ1 and θ3 come from Rj13, Rj23 and Rj31, Rj32 (no trigonometry per sample; θ1's as in
    :func:`_fused_pass`, which needs m2 before this pass). Returns (S, G, T).
    """
    N = Rs.shape[1]
    cm = math.cos(m2)
    sm = math.sin(m2)
    c10, c11, c12, c13, c14, c15, c16, c17, c18 = (C[1, 0], C[1, 1], C[1, 2], C[1, 3], C[1, 4],
                                                   C[1, 5], C[1, 6], C[1, 7], C[1, 8])
    c20, c21, c22, c23, c24, c25, c26, c27, c28 = (C[2, 0], C[2, 1], C[2, 2], C[2, 3], C[2, 4],
                                                   C[2, 5], C[2, 6], C[2, 7], C[2, 8])
    c30, c31, c32, c33, c34, c35, c36, c37, c38 = (C[3, 0], C[3, 1], C[3, 2], C[3, 3], C[3, 4],
                                                   C[3, 5], C[3, 6], C[3, 7], C[3, 8])
    c40, c41, c42, c43, c44, c45, c46, c47, c48 = (C[4, 0], C[4, 1], C[4, 2], C[4, 3], C[4, 4],
                                                   C[4, 5], C[4, 6], C[4, 7], C[4, 8])
    h00, h10, h20 = Rh[0, 0], Rh[1, 0], Rh[2, 0]
    h01, h11, h21 = Rh[0, 1], Rh[1, 1], Rh[2, 1]
    h02, h12, h22 = Rh[0, 2], Rh[1, 2], Rh[2, 2]
    j00 = j01 = j02 = j10 = j11 = j12 = j20 = j21 = 0.0
    ss3 = sc3 = 0.0
    t00 = t01 = t02 = t10 = t11 = t12 = t20 = t21 = t22 = 0.0
    for k in range(N):
        r0 = Rs[0, k]
        r1 = Rs[1, k]
        r2 = Rs[2, k]
        r3 = Rs[3, k]
        r4 = Rs[4, k]
        r5 = Rs[5, k]
        r6 = Rs[6, k]
        r7 = Rs[7, k]
        r8 = Rs[8, k]
        a31 = (c30 * r0 + c31 * r1 + c32 * r2 + c33 * r3 + c34 * r4 + c35 * r5 + c36 * r6
               + c37 * r7 + c38 * r8)
        a32 = (c40 * r0 + c41 * r1 + c42 * r2 + c43 * r3 + c44 * r4 + c45 * r5 + c46 * r6
               + c47 * r7 + c48 * r8)
        rho = math.sqrt(a31 * a31 + a32 * a32)
        inv = 1.0 / rho if rho > 0 else 0.0
        c3 = -a31 * inv if rho > 0 else 1.0
        s3 = a32 * inv
        a13 = (c10 * r0 + c11 * r1 + c12 * r2 + c13 * r3 + c14 * r4 + c15 * r5 + c16 * r6
               + c17 * r7 + c18 * r8)
        a23 = (c20 * r0 + c21 * r1 + c22 * r2 + c23 * r3 + c24 * r4 + c25 * r5 + c26 * r6
               + c27 * r7 + c28 * r8)
        rho1 = math.sqrt(a13 * a13 + a23 * a23)
        inv1 = 1.0 / rho1 if rho1 > 0 else 0.0
        s = a23 * inv1
        c = a13 * inv1 if rho1 > 0 else 1.0
        e00 = c * cm * c3 - s * s3
        e01 = -c * cm * s3 - s * c3
        e02 = c * sm
        e10 = s * cm * c3 + c * s3
        e11 = -s * cm * s3 + c * c3
        e12 = s * sm
        e20 = -sm * c3
        e21 = sm * s3
        j00 += e00
        j01 += e01
        j02 += e02
        j10 += e10
        j11 += e11
        j12 += e12
        j20 += e20
        j21 += e21
        ss3 += s3
        sc3 += c3
        # J^T (Rh^T p̃i) for the three markers
        for i in range(3):
            p0 = P9[3 * i, k]
            p1 = P9[3 * i + 1, k]
            p2 = P9[3 * i + 2, k]
            v0 = h00 * p0 + h10 * p1 + h20 * p2
            v1 = h01 * p0 + h11 * p1 + h21 * p2
            v2 = h02 * p0 + h12 * p1 + h22 * p2
            w0 = e00 * v0 + e10 * v1 + e20 * v2
            w1 = e01 * v0 + e11 * v1 + e21 * v2
            w2 = e02 * v0 + e12 * v1 + cm * v2
            if i == 0:
                t00 += w0
                t01 += w1
                t02 += w2
            elif i == 1:
                t10 += w0
                t11 += w1
                t12 += w2
            else:
                t20 += w0
                t21 += w1
                t22 += w2
    SJ = np.empty((3, 3))
    SJ[0, 0], SJ[0, 1], SJ[0, 2] = j00, j01, j02
    SJ[1, 0], SJ[1, 1], SJ[1, 2] = j10, j11, j12
    SJ[2, 0], SJ[2, 1], SJ[2, 2] = j20, j21, cm * N
    Tp = np.empty((3, 3))
    Tp[0, 0], Tp[0, 1], Tp[0, 2] = t00, t01, t02
    Tp[1, 0], Tp[1, 1], Tp[1, 2] = t10, t11, t12
    Tp[2, 0], Tp[2, 1], Tp[2, 2] = t20, t21, t22
    # S = Rh SJ Rt and T = Tp Rt (row i: (Rt^T Tp_i)^T = Tp_i Rt), as loops: a 3 × 3 product
    # through BLAS compiles numba's whole dot machinery into every kernel that calls this one
    HJ = np.zeros((3, 3))
    S = np.zeros((3, 3))
    T = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            for k in range(3):
                HJ[i, j] += Rh[i, k] * SJ[k, j]
    for i in range(3):
        for j in range(3):
            for k in range(3):
                S[i, j] += HJ[i, k] * Rtt[j, k]
                T[i, j] += Tp[i, k] * Rtt[j, k]
    G = np.empty(3)
    for j in range(3):
        G[j] = ss3 * Rtt[j, 0] + sc3 * Rtt[j, 1]
    return S, G, T


@nb.njit(**JIT)
def candidate_cost(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, zh, zt, sigma2, mu_d, sigma_d,
                   two_dof, work, counts, arc=True):
    """Anatomy cost terms and location summary of one candidate.

    Called by :func:`batch_tilt_costs`, the one entry point that evaluates it (:func:`cost_terms`
    and :func:`batch_costs` call that too; inlined there, it made that kernel's compile longer than
    the two together).

    Parameters
    ----------
    Rs : ndarray, shape (9, N)
        ``Rm`` structure-of-arrays.
    Ps : ndarray, shape (3, N)
        Centred ``Σ_i pmi(k)``, mm.
    P9 : ndarray, shape (9, N)
        Centred thumb markers, row ``3 i + j`` = coordinate j of marker i, mm (2-DOF only).
    sum_R, sum_p, sum_Rtp, sum_pp
        The per-trial sums of :class:`cmcfit.fitting.motion.RelativeMotion`.
    zh, zt : ndarray, shape (3,)
        Candidate axes (hand TCS, thumb TCS).
    sigma2 : float
        σ2, radians.
    mu_d, sigma_d : float
        µd, σd, mm.
    two_dof : bool
        Also compute the SSE of the 2-DOF model (θ2 fixed to its mean), a second pass.
    work : ndarray, shape (7, ≥ min(N, 128))
        Scratch space (a block of :func:`_fused_pass`).
    counts : ndarray of int64, shape (72,)
        Scratch space.
    arc : bool
        Ranges of θ1 and θ3 in the RoM term as the shortest arc holding all samples (True), or
        as max − min after the shift by the 5° mode (False: the literal published cost).

    Returns
    -------
    ndarray, shape (15,)
        See :data:`KERNEL_FIELDS`: total, ps, rom, d terms (ranges as ``arc`` says); physical d
        (mm); SSE of the 3-DOF model (mm²); N; SSE of the 2-DOF model (mm², NaN unless
        ``two_dof``); the literal total (mode-centred ranges); the shortest arcs of θ1 and θ3
        and their mode-centred ranges (radians); smallest and largest θ2 (radians).
    """
    N = Rs.shape[1]
    Rh = frame_from_z(zh)
    Rtt = frame_from_z(zt)  # Rt^T: columns xt', yt', zt
    C = np.empty((5, 9))
    for i in range(3):
        for j in range(3):
            C[0, 3 * i + j] = Rh[i, 2] * Rtt[j, 2]
            C[1, 3 * i + j] = Rh[i, 0] * Rtt[j, 2]
            C[2, 3 * i + j] = Rh[i, 1] * Rtt[j, 2]
            C[3, 3 * i + j] = Rh[i, 2] * Rtt[j, 0]
            C[4, 3 * i + j] = Rh[i, 2] * Rtt[j, 1]
    # one pass over the samples: θ2's mean, variance and extremes, the half-bins of θ1 and θ3,
    # the u1-weighted sums of the location least squares
    H = 2 * NBINS
    n = np.empty(2 * H, dtype=np.int64)
    bins = np.empty((4, H))
    m2, v2, t2lo, t2hi, B, G, h = _fused_pass(Rs, Ps, Rh, Rtt, work, n, bins[0], bins[1],
                                              bins[2], bins[3])
    ps = v2 / (2.0 * sigma2 * sigma2)

    # RoM term: the shortest arcs from the cells, and the ranges after the canonical shift
    # (literal): the arcs themselves below 175°; else both from the 2.5° half-bins of a second
    # pass (the same arcs while a gap exceeds a cell; nearer the full circle, tighter bounds)
    a1 = _arc_from_bins(bins[0], bins[1])
    a3 = _arc_from_bins(bins[2], bins[3])
    r1 = a1
    r3 = a3
    if not (a1 < _LITERAL_ARC and a3 < _LITERAL_ARC):
        _half_bins(Rs, Rh, Rtt, work, n, bins[0], bins[1], bins[2], bins[3])
        counts3 = np.empty(NBINS, dtype=np.int64)
        _fold_bins(n, counts, counts3)
        a1 = _arc_from_bins(bins[0], bins[1])
        a3 = _arc_from_bins(bins[2], bins[3])
        r1 = _mode_range_from_bins(bins[0], bins[1], _mode_of(counts))
        r3 = _mode_range_from_bins(bins[2], bins[3], _mode_of(counts3))
    rom_lit = r3 / r1 if r1 > 0 else np.inf
    if arc:
        rom = a3 / a1 if a1 > 0 else np.inf
    else:
        rom = rom_lit

    # location least squares from the u1-weighted sums
    x, sse = solve_locations(N, sum_R, G, sum_Rtp, B, h, sum_p, sum_pp)
    side = h / 3.0 - (B[0] * x[0] + B[1] * x[1] + B[2] * x[2])
    d_phys, dterm = d_term(x[3], side, mu_d, sigma_d)
    sse2 = np.nan
    if two_dof:
        S2, G2, T2 = _two_dof_sums(Rs, P9, C, Rh, Rtt, m2)
        sse2 = solve_locations(N, S2, G2, T2, B, h, sum_p, sum_pp)[1]
    out = np.empty(15)
    cost_head(out, ps, rom, dterm, d_phys)
    out[5] = sse
    out[6] = N
    out[7] = sse2
    out[8] = ps + rom_lit + dterm
    out[9] = a1
    out[10] = a3
    out[11] = r1
    out[12] = r3
    out[13] = t2lo
    out[14] = t2hi
    return out


@nb.njit(inline="always", **JIT)
def _pick(res, method, N):
    if method == 0:
        return res[0]
    sse = res[5] if method == 1 else res[7]
    return math.sqrt(max(sse, 0.0) / (3.0 * N))


@nb.njit(inline="always", **JIT)
def _violation(res, max_range, margin):
    """:func:`excess` of a candidate's values (:data:`KERNEL_FIELDS`)."""
    return excess(res[9], res[10], res[13], res[14], max_range, margin)


@nb.njit(inline="always", **JIT)
def _objective(res, method, N, admissible, max_range, margin):
    """The value a search minimises: the cost inside the admissible set, and outside it
    ``INFEASIBLE`` plus the violation (so every infeasible candidate ranks above every feasible
    one, nearer ones first); without ``admissible``, the cost."""
    if admissible:
        v = _violation(res, max_range, margin)
        if v > 0:
            return INFEASIBLE + v
    return _pick(res, method, N)


@nb.njit(inline="always", **JIT)
def tilt_cost(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, tilts, m, R_ref_h, R_ref_t,
              sigma2, mu_d, sigma_d, method, work, counts, admissible, max_range, margin, zh, zt):
    """Search objective and literal cost of candidate ``m`` of ``tilts`` (a tilt (xh, yh, xt,
    yt), or, in a row of 6, the axes (zh, zt) themselves): the values :func:`batch_tilt_costs`
    returns for one candidate (``zh``, ``zt``: (3,) scratch).

    Inlined into :func:`batch_tilt_costs`, which is also what the Nelder–Mead loop below calls
    (one candidate a call), so that the loop runs the instructions of a batch, and the cost
    kernel is compiled into one entry point for every search."""
    N = Rs.shape[1]
    candidate_axes(tilts, m, R_ref_h, R_ref_t, zh, zt)
    res = candidate_cost(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, zh, zt, sigma2, mu_d,
                         sigma_d, method == 2, work, counts, admissible)
    value = _objective(res, method, N, admissible, max_range, margin)
    return value, (res[8] if method == 0 else _pick(res, method, N)), res


@nb.njit(**JIT)
def batch_tilt_costs(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, tilts, R_ref_h, R_ref_t, sigma2,
                     mu_d, sigma_d, method, work, counts, admissible, max_range, margin, literal,
                     fields):
    """Search objective of candidates given as tilts (M, 4) about the reference frames, or as
    axes (M, 6), rows (zh, zt); (M,).

    With ``admissible``, ranges are shortest arcs and a candidate outside the admissible set
    (θ1 or θ3 arc above ``max_range``, or a θ2 within ``margin`` of 0 or π; radians) gets
    ``INFEASIBLE`` plus its violation; without, the literal published cost (mode-centred ranges,
    no constraint). ``literal`` (M,) receives the literal cost of every candidate either way,
    ``fields`` ((M, 15), or (0, 15) for none) the values of :func:`candidate_cost`. ``work``
    (7, 128) and ``counts`` (72,) int64 are scratch space, passed in so that a search calling
    this once per candidate allocates nothing.
    """
    M = tilts.shape[0]
    zh = np.empty(3)
    zt = np.empty(3)
    out = np.empty(M)
    for m in range(M):
        out[m], literal[m], res = tilt_cost(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, tilts, m,
                                            R_ref_h, R_ref_t, sigma2, mu_d, sigma_d, method,
                                            work, counts, admissible, max_range, margin, zh, zt)
        if fields.shape[0] > 0:
            for f in range(res.shape[0]):
                fields[m, f] = res[f]
    return out
