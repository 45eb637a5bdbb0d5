"""Compiled primitives the anatomy and the robust cost kernels share: the compile flags, the
branch-free arctangent, the frames of a candidate, the entries of ``Rj(k)`` and θ2 of a sample,
the u1-weighted location sums and the 4 × 4 location solve, a candidate's axes from its tilt."""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

from cmcfit.joint import MODE_BIN

_FM = {"reassoc", "contract", "nsz"}


JIT: dict[str, Any] = {"cache": True, "fastmath": _FM, "error_model": "numpy", "nogil": True}


# An integer or boolean constant passed to another kernel is wrapped (``np.int64(0)``,
# ``np.bool_(True)``), and so is the first value of a variable that is passed: a literal argument
# makes numba compile the callee once more for that value (and, for a variable, once for its first
# value before its type is unified), which costs compile time and nothing else.
#: The 2-DOF pass without ``reassoc``: with both ``reassoc`` and ``contract``, LLVM fused its
#: sums differently when the kernel was compiled in the process and when it was loaded from
#: numba's on-disk cache (the last bits of ``sse_2dof``, and so the recon2 search path, differed
#: between a cold and a warm cache: tests/test_kernels.py checks they agree).
JIT_2DOF: dict[str, Any] = {**JIT, "fastmath": {"contract", "nsz"}}


# Cephes atan rational approximation on [−0.66, 0.66] (relative error ~1e-16)
_P0 = -8.750608600031904122785e-1


_P1 = -1.615753718733365076637e1


_P2 = -7.500855792314704667340e1


_P3 = -1.228866684490136173410e2


_P4 = -6.485021904942025371773e1


_Q0 = 2.485846490142306297962e1


_Q1 = 1.650270098316988542046e2


_Q2 = 4.328810604912902668951e2


_Q3 = 4.853903996359136964868e2


_Q4 = 1.945506571482613964425e2


_MOREBITS = 6.123233995736765886130e-17


_INV_066 = 1.0 / 0.66


_PIO4 = math.pi / 4


_PIO2 = math.pi / 2


PI = math.pi


TWO_PI = 2 * math.pi


BIN = float(MODE_BIN)  # the canonical reference's 5° bin (joint.MODE_BIN)


HALF = BIN / 2


NBINS = round(TWO_PI / BIN)


TOP = np.uint64(2 * NBINS - 1)  # the last half-bin, as an unsigned index


@nb.njit(inline="always", **JIT)
def atan2_fast(y: float, x: float) -> float:
    """atan2(y, x) in (−π, π], within 2 ulp of numpy's, without branches (vectorisable), for
    finite x, y with |x| + |y| below the largest double (the kernels pass entries of rotation
    matrices).

    Two divisions: the reduced argument, ``t = min/max`` of |x|, |y| or ``(t − 1)/(t + 1)`` when
    t > 0.66, is one division either way (``(min − max)/(min + max)``, whose numerator is exact
    by Sterbenz's lemma), then the rational approximation's ``p/q``. Cephes' form, which divides
    for t first, took three; an angle moves by an ulp against it now and then.
    """
    ax = abs(x)
    ay = abs(y)
    mx = max(ax, ay)
    mn = min(ax, ay)
    big = mn * _INV_066 > mx  # t > 0.66, without the rounding of 0.66 mx for subnormal mx
    num = mn - mx if big else mn
    den = mn + mx if big else mx
    u = num / den if mx > 0 else 0.0
    z = u * u
    p = (((_P0 * z + _P1) * z + _P2) * z + _P3) * z + _P4
    q = ((((z + _Q0) * z + _Q1) * z + _Q2) * z + _Q3) * z + _Q4
    a = u * (z * p / q) + u
    a = a + (_PIO4 + 0.5 * _MOREBITS) if big else a
    a = (_PIO2 - a) + _MOREBITS if ay > ax else a
    a = (PI - a) + 2 * _MOREBITS if x < 0 else a
    return -a if y < 0 else a


@nb.njit(inline="always", **JIT)
def wrap_angle(a: float) -> float:
    """Wrap a difference of two angles of (−π, π] (so a ∈ (−2π, 2π)) to (−π, π]."""
    a = a - TWO_PI if a > PI else a
    return a + TWO_PI if a <= -PI else a


@nb.njit(**JIT)
def frame_from_z(z: np.ndarray) -> np.ndarray:
    """Same as :func:`cmcfit.joint.rotation_with_z`: a rotation (3, 3) with third column z."""
    n = math.sqrt(z[0] * z[0] + z[1] * z[1] + z[2] * z[2])
    z0, z1, z2 = z[0] / n, z[1] / n, z[2] / n
    if abs(z0) < 0.9:
        h0, h1, h2 = 1.0, 0.0, 0.0
    else:
        h0, h1, h2 = 0.0, 1.0, 0.0
    dot = h0 * z0 + h1 * z1 + h2 * z2
    x0, x1, x2 = h0 - z0 * dot, h1 - z1 * dot, h2 - z2 * dot
    nx = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = x0 / nx, x1 / nx, x2 / nx
    y0 = z1 * x2 - z2 * x1
    y1 = z2 * x0 - z0 * x2
    y2 = z0 * x1 - z1 * x0
    out = np.empty((3, 3))
    out[0, 0], out[1, 0], out[2, 0] = x0, x1, x2
    out[0, 1], out[1, 1], out[2, 1] = y0, y1, y2
    out[0, 2], out[1, 2], out[2, 2] = z0, z1, z2
    return out


@nb.njit(inline="always", **JIT)
def frames(Rh, Rtt):
    """The 15 entries of ``Rh`` (columns xh, yh, zh) and ``Rtt`` (columns xt', yt', zt) that
    :func:`rj_entries` reads, as a tuple of locals (so that a loop hoists them and vectorises)."""
    return (Rh[0, 0], Rh[1, 0], Rh[2, 0], Rh[0, 1], Rh[1, 1], Rh[2, 1], Rh[0, 2], Rh[1, 2],
            Rh[2, 2], Rtt[0, 0], Rtt[1, 0], Rtt[2, 0], Rtt[0, 1], Rtt[1, 1], Rtt[2, 1])


@nb.njit(inline="always", **JIT)
def rj_entries(Rs, k, F, zt0, zt1, zt2):
    """The five entries of ``Rj(k) = Rh^T Rm(k) Rt^T`` the angles need: Rj33, Rj13, Rj23, Rj31,
    Rj32, from ``v = Rm zt`` and ``w = zh^T Rm`` (33 multiply-adds instead of the 45 of five
    9-term dot products); ``F`` from :func:`frames`, ``zt`` the third column of ``Rtt``."""
    xh0, xh1, xh2, yh0, yh1, yh2, zh0, zh1, zh2, xt0, xt1, xt2, yt0, yt1, yt2 = F
    r0 = Rs[0, k]
    r1 = Rs[1, k]
    r2 = Rs[2, k]
    r3 = Rs[3, k]
    r4 = Rs[4, k]
    r5 = Rs[5, k]
    r6 = Rs[6, k]
    r7 = Rs[7, k]
    r8 = Rs[8, k]
    v0 = r0 * zt0 + r1 * zt1 + r2 * zt2
    v1 = r3 * zt0 + r4 * zt1 + r5 * zt2
    v2 = r6 * zt0 + r7 * zt1 + r8 * zt2
    w0 = zh0 * r0 + zh1 * r3 + zh2 * r6
    w1 = zh0 * r1 + zh1 * r4 + zh2 * r7
    w2 = zh0 * r2 + zh1 * r5 + zh2 * r8
    rj33 = zh0 * v0 + zh1 * v1 + zh2 * v2
    a13 = xh0 * v0 + xh1 * v1 + xh2 * v2
    a23 = yh0 * v0 + yh1 * v1 + yh2 * v2
    a31 = w0 * xt0 + w1 * xt1 + w2 * xt2
    a32 = w0 * yt0 + w1 * yt1 + w2 * yt2
    return rj33, a13, a23, a31, a32


@nb.njit(inline="always", **JIT)
def theta2_sin_cos(rj33, a13, a23):
    """θ2 = atan2(√(Rj13² + Rj23²), Rj33) ∈ [0, π], and sin θ1, cos θ1 from Rj13, Rj23 without
    an arctangent; at θ2 = 0 or π atan2 gives θ1 = 0, so (0, 1)."""
    rho = math.sqrt(a13 * a13 + a23 * a23)
    inv = 1.0 / rho if rho > 0 else 0.0
    return atan2_fast(rho, rj33), a23 * inv, a13 * inv if rho > 0 else 1.0


@nb.njit(inline="always", **JIT)
def b_and_g(ss, sc, g0, g1, g2, Rh):
    """``B`` = Σ b(k) = −Σ sin θ1 xh + Σ cos θ1 yh (3,) and ``G`` = Σ b(k)^T Rm(k) (3,) from the
    sums of :func:`block_sums` (``Rh`` the candidate's hand frame)."""
    B = np.empty(3)
    for i in range(3):
        B[i] = -ss * Rh[i, 0] + sc * Rh[i, 1]
    G = np.empty(3)
    G[0] = g0
    G[1] = g1
    G[2] = g2
    return B, G


#: Samples per block of the fused pass (:func:`_fused_pass`): the block's rows of ``Rs`` and
#: ``Ps`` and its five angle buffers (17 KiB) stay in the L1 cache from the angles to the sums
#: and the bins.
BLOCK = 128


@nb.njit(inline="always", **JIT)
def block_sums(Rs, Ps, start, stop, t2, s1, c1, xh0, xh1, xh2, yh0, yh1, yh2):
    """Sums over the samples ``start`` to ``stop`` − 1 (their angles in ``t2[:stop − start]``,
    ...): Σ sin θ1, Σ cos θ1, ``G`` = Σ b(k)^T Rm(k) (three), ``h`` = Σ b(k) · Σ_i p̃i(k) and
    Σ θ2, with b(k) = −sin θ1 xh + cos θ1 yh formed per sample (a vectorised loop)."""
    ss = 0.0
    sc = 0.0
    g0 = 0.0
    g1 = 0.0
    g2 = 0.0
    h = 0.0
    st = 0.0
    for q in range(stop - start):
        k = np.uint64(start + q)
        s = s1[q]
        c = c1[q]
        e0 = c * yh0 - s * xh0
        e1 = c * yh1 - s * xh1
        e2 = c * yh2 - s * xh2
        ss += s
        sc += c
        g0 += e0 * Rs[0, k] + e1 * Rs[3, k] + e2 * Rs[6, k]
        g1 += e0 * Rs[1, k] + e1 * Rs[4, k] + e2 * Rs[7, k]
        g2 += e0 * Rs[2, k] + e1 * Rs[5, k] + e2 * Rs[8, k]
        h += e0 * Ps[0, k] + e1 * Ps[1, k] + e2 * Ps[2, k]
        st += t2[q]
    return ss, sc, g0, g1, g2, h, st


@nb.njit(**JIT)
def least_norm(A: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The minimum-norm least-squares solution of ``A x = r`` (A (n, n), r (n,)), as
    ``numpy.linalg.lstsq(A, r, rcond=None)``: singular values below ``n ε σ_max`` count as 0.

    By one-sided Jacobi: plane rotations orthogonalise the columns of ``U = A V`` (V
    orthogonal), then ``x = Σ_j V_j (U_j · r) / |U_j|²`` over the columns above the cut.
    Written out rather than numba's ``lstsq``, whose LAPACK wrapper made up a third of the
    code, and of the compile time, of every kernel that solves the locations (this runs only
    for a singular system).
    """
    n = r.shape[0]
    U = A.copy()
    V = np.eye(n)
    eps = np.finfo(np.float64).eps
    for _ in range(60):
        rotated = False
        for p in range(n - 1):
            for q in range(p + 1, n):
                alpha = 0.0
                beta = 0.0
                gamma = 0.0
                for i in range(n):
                    alpha += U[i, p] * U[i, p]
                    beta += U[i, q] * U[i, q]
                    gamma += U[i, p] * U[i, q]
                if gamma == 0.0 or abs(gamma) <= eps * math.sqrt(alpha * beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = c * t
                for i in range(n):
                    up = U[i, p]
                    uq = U[i, q]
                    U[i, p] = c * up - s * uq
                    U[i, q] = s * up + c * uq
                    vp = V[i, p]
                    vq = V[i, q]
                    V[i, p] = c * vp - s * vq
                    V[i, q] = s * vp + c * vq
        if not rotated:
            break
    sq = np.empty(n)
    top = 0.0
    for j in range(n):
        a = 0.0
        for i in range(n):
            a += U[i, j] * U[i, j]
        sq[j] = a
        top = max(top, a)
    cut = (n * eps) ** 2 * top  # on the squared singular values
    x = np.zeros(n)
    for j in range(n):
        if sq[j] > cut and sq[j] > 0.0:
            ur = 0.0
            for i in range(n):
                ur += U[i, j] * r[i]
            f = ur / sq[j]
            for i in range(n):
                x[i] += V[i, j] * f
    return x


@nb.njit(inline="always", **JIT)
def _solve4(A: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Gaussian elimination with partial pivoting; least-norm fallback when singular."""
    M = A.copy()
    b = r.copy()
    n = 4
    ok = True
    for c in range(n):
        p = c
        for i in range(c + 1, n):
            if abs(M[i, c]) > abs(M[p, c]):
                p = i
        if abs(M[p, c]) < 1e-12 * (abs(M[0, 0]) + abs(M[3, 3]) + 1e-300):
            ok = False
            break
        if p != c:
            for j in range(n):
                M[c, j], M[p, j] = M[p, j], M[c, j]
            b[c], b[p] = b[p], b[c]
        for i in range(c + 1, n):
            f = M[i, c] / M[c, c]
            for j in range(c, n):
                M[i, j] -= f * M[c, j]
            b[i] -= f * b[c]
    if not ok:
        return least_norm(A, r)
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= M[i, j] * x[j]
        x[i] = s / M[i, i]
    return x


@nb.njit(**JIT)
def solve_locations(N, S, G, T, B, h, sum_p, sum_pp):
    """Location least squares from its sums; returns (ph, d) as x (4,) and the SSE.

    ``S`` = Σ R(k) (3, 3), ``G`` = Σ b(k)^T R(k) (3,), row i of ``T`` = Σ R(k)^T p̃i(k), ``B`` =
    Σ b(k), ``h`` = Σ b(k) · Σ_i p̃i(k), with R the thumb orientation the model reproduces (the
    measured Rm for 3 DOF) and p̃ the centred markers. The qi are eliminated (4 × 4 solve).
    """
    T_sum = np.zeros(3)
    for i in range(3):
        for j in range(3):
            T_sum[j] += T[i, j]
    A = np.empty((4, 4))
    r = np.empty(4)
    SG = np.zeros(3)
    ST = np.zeros(3)
    for i in range(3):
        for j in range(3):
            SG[i] += S[i, j] * G[j]
            ST[i] += S[i, j] * T_sum[j]
    for i in range(3):
        for j in range(3):
            ss_ij = 0.0
            for k in range(3):
                ss_ij += S[i, k] * S[j, k]
            A[i, j] = (3.0 * N if i == j else 0.0) - 3.0 * ss_ij / N
        A[i, 3] = 3.0 * B[i] - 3.0 * SG[i] / N
        A[3, i] = A[i, 3]
        r[i] = sum_p[i] - ST[i] / N
    GG = G[0] * G[0] + G[1] * G[1] + G[2] * G[2]
    A[3, 3] = 3.0 * N - 3.0 * GG / N
    r[3] = h - (G[0] * T_sum[0] + G[1] * T_sum[1] + G[2] * T_sum[2]) / N
    x = _solve4(A, r)
    d = x[3]
    # q_i = (T_i − S^T ph − G^T d) / N; SSE = Σ|y|² − x^T A^T y
    qT = 0.0
    for i in range(3):
        for j in range(3):
            srt = S[0, j] * x[0] + S[1, j] * x[1] + S[2, j] * x[2]
            qT += (T[i, j] - srt - d * G[j]) / N * T[i, j]
    sse = sum_pp - (x[0] * sum_p[0] + x[1] * sum_p[1] + x[2] * sum_p[2] + d * h + qT)
    return x, sse


@nb.njit(inline="always", **JIT)
def _tilt_axis(x: float, y: float, R_ref: np.ndarray, out: np.ndarray) -> None:
    """Axis for a tilt (x, y) about ``R_ref`` (see :func:`cmcfit.fitting.search.tilt_to_axis`)."""
    a = math.sqrt(x * x + y * y)
    sinc = math.sin(a) / a if a > 0 else 1.0
    v0 = y * sinc
    v1 = -x * sinc
    v2 = math.cos(a)
    for i in range(3):
        out[i] = R_ref[i, 0] * v0 + R_ref[i, 1] * v1 + R_ref[i, 2] * v2


@nb.njit(inline="always", **JIT)
def candidate_axes(tilts, m, R_ref_h, R_ref_t, zh, zt):
    """Write candidate ``m``'s axes into ``zh``, ``zt`` (3,): row ``m`` of ``tilts`` is a tilt
    (xh, yh, xt, yt) about the reference frames, or, in a row of 6, the axes themselves."""
    if tilts.shape[1] == 6:
        for i in range(3):
            zh[i] = tilts[m, i]
            zt[i] = tilts[m, 3 + i]
    else:
        _tilt_axis(tilts[m, 0], tilts[m, 1], R_ref_h, zh)
        _tilt_axis(tilts[m, 2], tilts[m, 3], R_ref_t, zt)


@nb.njit(inline="always", **JIT)
def d_term(d, side, mu_d, sigma_d):
    """The physical d (``d`` signed by ``side``, that of mean_k b(k) · (c(k) − ph) with c the
    thumb markers' centroid: docs/method.md) and its prior term (d − µd)² / (2 σd²)."""
    d_phys = d if side >= 0 else -d
    return d_phys, (d_phys - mu_d) ** 2 / (2.0 * sigma_d * sigma_d)


@nb.njit(inline="always", **JIT)
def cost_head(out, ps, rom, dterm, d_phys):
    """The first five values both cost kernels return: total, ps, rom, d terms and physical d."""
    out[0] = ps + rom + dterm
    out[1] = ps
    out[2] = rom
    out[3] = dterm
    out[4] = d_phys


@nb.njit(inline="always", **JIT)
def excess(fe_arc, aa_arc, t2lo, t2hi, max_range, margin):
    """How far a candidate lies outside the admissible set (radians, 0 inside): the sum of the
    excess of the θ1 and θ3 arcs over ``max_range`` and of the θ2 extremes' excess into the
    ``margin`` next to 0 and π."""
    v = max(fe_arc - max_range, 0.0) + max(aa_arc - max_range, 0.0)
    v += max(margin - t2lo, 0.0) + max(t2hi - (PI - margin), 0.0)
    return v
