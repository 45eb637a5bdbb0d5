"""A copy of the robust kernel of commit ae95912 (the first compiled robust cost: bucket selection
for every order statistic, three Huber steps over all sample-markers), the baseline of
benchmarks/bench_robust.py, which times it against cmcfit.fitting.kernels in the same process
and checks that both give the same values."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from cmcfit.fitting.kernels import (
    _HALF,
    _JIT,
    _NBINS,
    _PI,
    _TWO_PI,
    _histograms,
    _tilt_axis,
    atan2_fast,
    frame_from_z,
)
from cmcfit.names import BAD_COST, INFEASIBLE

# ------------------------------------------------------------------ the robust anatomy cost

#: Names of the values :func:`robust_candidate_cost` returns, in order (docs/robust.md).
ROBUST_FIELDS = ("total", "ps", "rom", "d", "d_physical", "fe_arc", "aa_arc", "theta2_min",
                 "theta2_max")

#: The MAD of normal data times this is its SD.
_MAD_TO_SD = 1.482602218505602


_NBUCKETS = 1024


@nb.njit(**_JIT)
def _angles(Rs, C, t1, t2, t3, s1, c1):
    """Per-sample angles and sin/cos of θ1 (a vectorised loop; the anatomy kernel's of commit
    7d21abc, which the robust kernel then shared).

    The coefficients are copied to locals first: read from ``C`` inside the loop, they could alias
    the outputs, and the loop would neither hoist them nor vectorise.
    """
    N = Rs.shape[1]
    c00, c01, c02, c03, c04, c05, c06, c07, c08 = (C[0, 0], C[0, 1], C[0, 2], C[0, 3], C[0, 4], C[0, 5], C[0, 6], C[0, 7], C[0, 8])
    c10, c11, c12, c13, c14, c15, c16, c17, c18 = (C[1, 0], C[1, 1], C[1, 2], C[1, 3], C[1, 4], C[1, 5], C[1, 6], C[1, 7], C[1, 8])
    c20, c21, c22, c23, c24, c25, c26, c27, c28 = (C[2, 0], C[2, 1], C[2, 2], C[2, 3], C[2, 4], C[2, 5], C[2, 6], C[2, 7], C[2, 8])
    c30, c31, c32, c33, c34, c35, c36, c37, c38 = (C[3, 0], C[3, 1], C[3, 2], C[3, 3], C[3, 4], C[3, 5], C[3, 6], C[3, 7], C[3, 8])
    c40, c41, c42, c43, c44, c45, c46, c47, c48 = (C[4, 0], C[4, 1], C[4, 2], C[4, 3], C[4, 4], C[4, 5], C[4, 6], C[4, 7], C[4, 8])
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
        rj33 = (c00 * r0 + c01 * r1 + c02 * r2 + c03 * r3 + c04 * r4
               + c05 * r5 + c06 * r6 + c07 * r7 + c08 * r8)
        a13 = (c10 * r0 + c11 * r1 + c12 * r2 + c13 * r3 + c14 * r4
               + c15 * r5 + c16 * r6 + c17 * r7 + c18 * r8)
        a23 = (c20 * r0 + c21 * r1 + c22 * r2 + c23 * r3 + c24 * r4
               + c25 * r5 + c26 * r6 + c27 * r7 + c28 * r8)
        a31 = (c30 * r0 + c31 * r1 + c32 * r2 + c33 * r3 + c34 * r4
               + c35 * r5 + c36 * r6 + c37 * r7 + c38 * r8)
        a32 = (c40 * r0 + c41 * r1 + c42 * r2 + c43 * r3 + c44 * r4
               + c45 * r5 + c46 * r6 + c47 * r7 + c48 * r8)
        rho = math.sqrt(a13 * a13 + a23 * a23)
        t2[k] = atan2_fast(rho, rj33)
        t1[k] = atan2_fast(a23, a13)
        t3[k] = atan2_fast(a32, -a31)
        inv = 1.0 / rho if rho > 0 else 0.0
        # sin θ1 and cos θ1; at θ2 = 0 or π atan2 gives θ1 = 0, so (0, 1)
        s1[k] = a23 * inv
        c1[k] = a13 * inv if rho > 0 else 1.0


@nb.njit(**_JIT)
def _ranks(x, n, ks, out, buf):
    """The order statistics of ``x[:n]`` of ranks ``ks`` (from 0, int64) into ``out``.

    A bucket selection: one pass for the extremes, one that counts the values in 1024 equal
    buckets between them, then each wanted bucket's values are gathered into ``buf`` (≥ n) and
    sorted. Linear in n (unless most values fall in one bucket); the values are exact order
    statistics, as a sort would give.
    """
    mn = np.inf
    mx = -np.inf
    for i in range(n):
        mn = min(mn, x[i])
        mx = max(mx, x[i])
    if not mx > mn:
        for r in range(ks.shape[0]):
            out[r] = mn
        return
    B = _NBUCKETS
    scale = B / (mx - mn)
    counts = np.zeros(B, dtype=np.int64)
    for i in range(n):
        counts[max(min(int((x[i] - mn) * scale), B - 1), 0)] += 1
    # the bucket of each wanted rank, and the count below it
    nk = ks.shape[0]
    bk = np.empty(nk, dtype=np.int64)
    below_k = np.empty(nk, dtype=np.int64)
    want = np.zeros(B, dtype=np.bool_)
    for r in range(nk):
        k = ks[r]
        below = 0
        b = 0
        while b < B - 1 and below + counts[b] <= k:
            below += counts[b]
            b += 1
        bk[r] = b
        below_k[r] = below
        want[b] = True
    # one pass gathers the values of every wanted bucket, then each bucket is sorted apart
    m = 0
    for i in range(n):
        v = x[i]
        if want[max(min(int((v - mn) * scale), B - 1), 0)]:
            buf[m] = v
            m += 1
    sub = buf[:m]
    for r in range(nk):
        b = bk[r]
        vals = np.empty(counts[b])
        q = 0
        for i in range(m):
            v = sub[i]
            if max(min(int((v - mn) * scale), B - 1), 0) == b:
                vals[q] = v
                q += 1
        vals.sort()
        out[r] = vals[ks[r] - below_k[r]]


@nb.njit(inline="always", **_JIT)
def _lerp(a, b, g):
    """numpy's linear interpolation between neighbouring order statistics."""
    d = b - a
    return b - d * (1.0 - g) if g >= 0.5 else a + d * g


@nb.njit(**_JIT)
def _quantiles(x, n, q_lo, q_hi, buf):
    """numpy's ``quantile(x[:n], [q_lo, q_hi])`` (method ``linear``)."""
    v_lo = q_lo * (n - 1)
    v_hi = q_hi * (n - 1)
    k_lo = math.floor(v_lo)
    k_hi = math.floor(v_hi)
    ks = np.empty(4, dtype=np.int64)
    ks[0] = k_lo
    ks[1] = min(k_lo + 1, n - 1)
    ks[2] = k_hi
    ks[3] = min(k_hi + 1, n - 1)
    out = np.empty(4)
    _ranks(x, n, ks, out, buf)
    return _lerp(out[0], out[1], v_lo - k_lo), _lerp(out[2], out[3], v_hi - k_hi)


@nb.njit(**_JIT)
def _median(x, n, buf):
    """numpy's ``median(x[:n])``."""
    ks = np.empty(2, dtype=np.int64)
    ks[0] = (n - 1) >> 1
    ks[1] = n >> 1
    out = np.empty(2)
    _ranks(x, n, ks, out, buf)
    return out[1] if n & 1 else (out[0] + out[1]) / 2.0


@nb.njit(inline="always", **_JIT)
def _mod2pi(a):
    """``a % 2π`` for a in (−2π, 2π) (the same value as Python's and numpy's)."""
    return a + _TWO_PI if a < 0 else a


@nb.njit(**_JIT)
def _trimmed_arc_kernel(t, lo, hi, u, buf, trim, q_hi):
    """:func:`cmcfit.fitting.costs.trimmed_arc` of angles ``t`` in (−π, π] with the half-bin
    extremes ``lo``, ``hi`` of :func:`_histograms`.

    The largest gap between occupied half-bins is the largest gap between the samples whenever
    it exceeds one half-bin (it cannot lie inside one); the arc then starts at the first sample
    after it. Otherwise (the samples leave no gap of 2.5°) the gap is found from the sorted
    samples, as the reference does. ``u`` and ``buf`` (≥ N) are scratch.
    """
    N = t.shape[0]
    if N == 0:
        return 0.0
    first = -1
    last = -1
    gap = -1.0
    start = 0.0
    for i in range(2 * _NBINS):
        if lo[i] <= hi[i]:
            if first < 0:
                first = i
            else:
                g = lo[i] - hi[last]
                if g > gap:
                    gap = g
                    start = lo[i]
            last = i
    g = lo[first] + _TWO_PI - hi[last]
    if g > gap:
        gap = g
        start = lo[first]
    if gap > _HALF:
        s0 = _mod2pi(start)
    else:
        for k in range(N):
            buf[k] = _mod2pi(t[k])
        srt = np.sort(buf[:N])
        best = srt[0] + _TWO_PI - srt[N - 1]
        ib = N - 1
        for k in range(N - 1):
            g = srt[k + 1] - srt[k]
            if g > best or (g == best and k < ib):
                best = g
                ib = k
        s0 = srt[(ib + 1) % N]
    for k in range(N):
        u[k] = _mod2pi(_mod2pi(t[k]) - s0)
    if trim == 0:
        v = -np.inf
        for k in range(N):
            v = max(v, u[k])
        return v
    a, b = _quantiles(u, N, trim, q_hi, buf)
    return b - a


@nb.njit(**_JIT)
def _solve_dense(A, r):
    """Gaussian elimination with partial pivoting (n × n); least squares when a pivot is 0."""
    n = r.shape[0]
    M = A.copy()
    b = r.copy()
    for c in range(n):
        p = c
        for i in range(c + 1, n):
            if abs(M[i, c]) > abs(M[p, c]):
                p = i
        if M[p, c] == 0.0:
            return np.linalg.lstsq(A, r)[0]
        if p != c:
            for j in range(n):
                M[c, j], M[p, j] = M[p, j], M[c, j]
            b[c], b[p] = b[p], b[c]
        for i in range(c + 1, n):
            f = M[i, c] / M[c, c]
            for j in range(c, n):
                M[i, j] -= f * M[c, j]
            b[i] -= f * b[c]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= M[i, j] * x[j]
        x[i] = s / M[i, i]
    return x


@nb.njit(**_JIT)
def _ordinary_normal(Rs, Ps, s1, c1, Rh, sum_R, sum_p, sum_Rtp, A, r):
    """The unweighted normal equations of the 13 location unknowns, from the per-trial sums and
    the three u1-weighted ones (``Σ b``, ``Σ b^T Rm``, ``Σ b · Σ_i p̃i``)."""
    N = Rs.shape[1]
    ss = 0.0
    sc = 0.0
    hs0 = 0.0
    hs1 = 0.0
    hs2 = 0.0
    hc0 = 0.0
    hc1 = 0.0
    hc2 = 0.0
    Ms = np.zeros(9)
    Mc = np.zeros(9)
    for k in range(N):
        s = s1[k]
        c = c1[k]
        ss += s
        sc += c
        hs0 += s * Ps[0, k]
        hs1 += s * Ps[1, k]
        hs2 += s * Ps[2, k]
        hc0 += c * Ps[0, k]
        hc1 += c * Ps[1, k]
        hc2 += c * Ps[2, k]
    for j in range(9):
        accs = 0.0
        accc = 0.0
        row = Rs[j]
        for k in range(N):
            accs += s1[k] * row[k]
            accc += c1[k] * row[k]
        Ms[j] = accs
        Mc[j] = accc
    A[:, :] = 0.0
    for i in range(3):
        b = -ss * Rh[i, 0] + sc * Rh[i, 1]
        A[i, i] = 3.0 * N
        A[i, 3] = A[3, i] = 3.0 * b
        r[i] = sum_p[i]
    A[3, 3] = 3.0 * N
    r[3] = (-(Rh[0, 0] * hs0 + Rh[1, 0] * hs1 + Rh[2, 0] * hs2)
            + (Rh[0, 1] * hc0 + Rh[1, 1] * hc1 + Rh[2, 1] * hc2))
    for j in range(3):
        g = 0.0
        for i in range(3):
            g += -Rh[i, 0] * Ms[3 * i + j] + Rh[i, 1] * Mc[3 * i + j]
        for m in range(3):
            o = 4 + 3 * m
            A[3, o + j] = A[o + j, 3] = g
            A[o + j, o + j] = N
            r[o + j] = sum_Rtp[m, j]
            for i in range(3):
                A[i, o + j] = A[o + j, i] = sum_R[i, j]


@nb.njit(**_JIT)
def _downweight(Rs, P9, s1, c1, Rh, E, c_huber, A, r):
    """Turn the unweighted normal equations ``A``, ``r`` (:func:`_ordinary_normal`) into the
    Huber-weighted ones (``locate_huber``'s system) by taking ``1 − w`` of the terms of the
    sample-markers whose weight ``w = c / e`` is below 1 (the few beyond the threshold)."""
    N = Rs.shape[1]
    x0, x1, x2 = Rh[0, 0], Rh[1, 0], Rh[2, 0]
    y0, y1, y2 = Rh[0, 1], Rh[1, 1], Rh[2, 1]
    for m in range(3):
        o = 4 + 3 * m
        for k in range(N):
            e = E[m, k]
            if not e > c_huber:
                continue
            v = 1.0 - c_huber / max(e, 1e-300)
            s = s1[k]
            cc = c1[k]
            b0 = -s * x0 + cc * y0
            b1 = -s * x1 + cc * y1
            b2 = -s * x2 + cc * y2
            p0 = P9[3 * m, k]
            p1 = P9[3 * m + 1, k]
            p2 = P9[3 * m + 2, k]
            for i in range(3):
                A[i, i] -= v
                A[o + i, o + i] -= v
            A[3, 3] -= v
            A[0, 3] -= v * b0
            A[1, 3] -= v * b1
            A[2, 3] -= v * b2
            A[3, 0] -= v * b0
            A[3, 1] -= v * b1
            A[3, 2] -= v * b2
            for j in range(3):
                rj0 = Rs[j, k]
                rj1 = Rs[3 + j, k]
                rj2 = Rs[6 + j, k]
                for i in range(3):
                    rij = Rs[3 * i + j, k]
                    A[i, o + j] -= v * rij
                    A[o + j, i] -= v * rij
                bR = b0 * rj0 + b1 * rj1 + b2 * rj2
                A[3, o + j] -= v * bR
                A[o + j, 3] -= v * bR
                r[o + j] -= v * (rj0 * p0 + rj1 * p1 + rj2 * p2)
            r[0] -= v * p0
            r[1] -= v * p1
            r[2] -= v * p2
            r[3] -= v * (b0 * p0 + b1 * p1 + b2 * p2)


@nb.njit(**_JIT)
def _residual_norms(Rs, P9, s1, c1, Rh, x, E):
    """``E[m, k]`` = |ph + d b(k) + Rm(k) qm − pm(k)| for the solution ``x`` (13,), mm."""
    N = Rs.shape[1]
    x0, x1, x2 = Rh[0, 0], Rh[1, 0], Rh[2, 0]
    y0, y1, y2 = Rh[0, 1], Rh[1, 1], Rh[2, 1]
    ph0, ph1, ph2, d = x[0], x[1], x[2], x[3]
    for m in range(3):
        q0 = x[4 + 3 * m]
        q1 = x[5 + 3 * m]
        q2 = x[6 + 3 * m]
        Y0 = P9[3 * m]
        Y1 = P9[3 * m + 1]
        Y2 = P9[3 * m + 2]
        Em = E[m]
        for k in range(N):
            s = s1[k]
            c = c1[k]
            e0 = (ph0 + d * (-s * x0 + c * y0) + Rs[0, k] * q0 + Rs[1, k] * q1 + Rs[2, k] * q2
                  - Y0[k])
            e1 = (ph1 + d * (-s * x1 + c * y1) + Rs[3, k] * q0 + Rs[4, k] * q1 + Rs[5, k] * q2
                  - Y1[k])
            e2 = (ph2 + d * (-s * x2 + c * y2) + Rs[6, k] * q0 + Rs[7, k] * q1 + Rs[8, k] * q2
                  - Y2[k])
            Em[k] = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)


@nb.njit(**_JIT)
def robust_candidate_cost(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, zh, zt, sigma2, mu_d, sigma_d,
                          trim, q_hi, mad, huber_k, iterations, work, buf, W, E):
    """Robust anatomy cost terms of one candidate (:func:`cmcfit.fitting.costs.robust_terms`).

    Parameters
    ----------
    Rs, Ps, P9, sum_R, sum_p, sum_Rtp : ndarray
        As :func:`candidate_cost` (``Ps`` centred ``Σ_i pmi``, ``P9`` centred markers).
    zh, zt : ndarray, shape (3,)
    sigma2, mu_d, sigma_d : float
        σ2 (radians), µd, σd (mm).
    trim, q_hi : float
        Fraction trimmed at each end and ``1 − trim`` (as the reference computes it).
    mad : bool
        θ2 spread as 1.4826 · MAD (True) or the SD.
    huber_k : float
        Huber threshold in median residual norms (``inf``: ordinary least squares).
    iterations : int
        IRLS iterations after the ordinary solution.
    work : ndarray, shape (5, N)
    buf : ndarray, shape (3 N,)
    W, E : ndarray, shape (3, N)
        Scratch space.

    Returns
    -------
    ndarray, shape (9,)
        See :data:`ROBUST_FIELDS`.
    """
    N = Rs.shape[1]
    Rh = frame_from_z(zh)
    Rtt = frame_from_z(zt)
    C = np.empty((5, 9))
    for i in range(3):
        for j in range(3):
            C[0, 3 * i + j] = Rh[i, 2] * Rtt[j, 2]
            C[1, 3 * i + j] = Rh[i, 0] * Rtt[j, 2]
            C[2, 3 * i + j] = Rh[i, 1] * Rtt[j, 2]
            C[3, 3 * i + j] = Rh[i, 2] * Rtt[j, 0]
            C[4, 3 * i + j] = Rh[i, 2] * Rtt[j, 1]
    t1 = work[0]
    t2 = work[1]
    t3 = work[2]
    s1 = work[3]
    c1 = work[4]
    _angles(Rs, C, t1, t2, t3, s1, c1)

    # PS term: the spread of θ2, and its trimmed extremes for the admissible set
    u = W[0]
    if mad and trim > 0:  # the median and the trim quantiles of θ2 in one selection
        v_lo = trim * (N - 1)
        v_hi = q_hi * (N - 1)
        k_lo = math.floor(v_lo)
        k_hi = math.floor(v_hi)
        ks = np.empty(6, dtype=np.int64)
        ks[0] = (N - 1) >> 1
        ks[1] = N >> 1
        ks[2] = k_lo
        ks[3] = min(k_lo + 1, N - 1)
        ks[4] = k_hi
        ks[5] = min(k_hi + 1, N - 1)
        st = np.empty(6)
        _ranks(t2, N, ks, st, buf)
        med = st[1] if N & 1 else (st[0] + st[1]) / 2.0
        t2lo = _lerp(st[2], st[3], v_lo - k_lo)
        t2hi = _lerp(st[4], st[5], v_hi - k_hi)
    elif mad:
        med = _median(t2, N, buf)
    if mad:
        for k in range(N):
            u[k] = abs(t2[k] - med)
        spread = _MAD_TO_SD * _median(u, N, buf)
    else:
        m2 = 0.0
        for k in range(N):
            m2 += t2[k]
        m2 /= N
        v2 = 0.0
        for k in range(N):
            e = t2[k] - m2
            v2 += e * e
        spread = math.sqrt(v2 / N)
    ps = spread * spread / (2.0 * sigma2 * sigma2)
    if mad and trim > 0:
        pass  # done with the median
    elif trim > 0:
        t2lo, t2hi = _quantiles(t2, N, trim, q_hi, buf)
    else:
        t2lo = np.inf
        t2hi = -np.inf
        for k in range(N):
            t2lo = min(t2lo, t2[k])
            t2hi = max(t2hi, t2[k])

    # RoM term: trimmed arcs
    bins = np.empty((4, 2 * _NBINS))
    counts1 = np.empty(_NBINS, dtype=np.int64)
    counts3 = np.empty(_NBINS, dtype=np.int64)
    _histograms(t1, t3, counts1, bins[0], bins[1], counts3, bins[2], bins[3])
    r1 = _trimmed_arc_kernel(t1, bins[0], bins[1], u, buf, trim, q_hi)
    r3 = _trimmed_arc_kernel(t3, bins[2], bins[3], u, buf, trim, q_hi)
    rom = r3 / r1 if r1 > 0 else np.inf

    # d: Huber IRLS of the locations, from the ordinary solution
    A = np.empty((13, 13))
    r = np.empty(13)
    _ordinary_normal(Rs, Ps, s1, c1, Rh, sum_R, sum_p, sum_Rtp, A, r)
    A0 = A
    r0 = r
    x = _solve_dense(A, r)
    robust = iterations > 0 and math.isfinite(huber_k)
    if robust:
        for _ in range(iterations):
            _residual_norms(Rs, P9, s1, c1, Rh, x, E)
            c = huber_k * _median(E.ravel(), 3 * N, buf)
            if not (math.isfinite(c) and c > 0):
                break
            Aw = A0.copy()
            rw = r0.copy()
            _downweight(Rs, P9, s1, c1, Rh, E, c, Aw, rw)
            x = _solve_dense(Aw, rw)
    # physical sign: mean_k b(k) · (c(k) − ph), c the centroid of the thumb markers
    x0, x1, x2 = Rh[0, 0], Rh[1, 0], Rh[2, 0]
    y0, y1, y2 = Rh[0, 1], Rh[1, 1], Rh[2, 1]
    side = 0.0
    for k in range(N):
        s = s1[k]
        c = c1[k]
        b0 = -s * x0 + c * y0
        b1 = -s * x1 + c * y1
        b2 = -s * x2 + c * y2
        side += (b0 * (Ps[0, k] / 3.0 - x[0]) + b1 * (Ps[1, k] / 3.0 - x[1])
                 + b2 * (Ps[2, k] / 3.0 - x[2]))
    d = x[3]
    d_phys = d if side >= 0 else -d
    dterm = (d_phys - mu_d) ** 2 / (2.0 * sigma_d * sigma_d)
    out = np.empty(9)
    out[0] = ps + rom + dterm
    out[1] = ps
    out[2] = rom
    out[3] = dterm
    out[4] = d_phys
    out[5] = r1
    out[6] = r3
    out[7] = t2lo
    out[8] = t2hi
    return out


@nb.njit(inline="always", **_JIT)
def _robust_violation(res, max_range, margin):
    v = max(res[5] - max_range, 0.0) + max(res[6] - max_range, 0.0)
    v += max(margin - res[7], 0.0) + max(res[8] - (_PI - margin), 0.0)
    return v


@nb.njit(**_JIT)
def batch_robust_tilt_costs(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, tilts, R_ref_h, R_ref_t, sigma2, mu_d, sigma_d, trim,
                            q_hi, mad, huber_k, iterations, admissible, max_range, margin):
    """Search objective of the robust cost for candidates given as tilts (M, 4); (M,).

    With ``admissible``, a candidate whose trimmed facts lie outside the admissible set gets
    ``INFEASIBLE`` plus its violation (as :class:`cmcfit.fitting.search.RobustTiltObjective`);
    a non-finite cost is ``BAD_COST``.
    """
    M = tilts.shape[0]
    N = Rs.shape[1]
    work = np.empty((5, N))
    buf = np.empty(3 * N)
    W = np.empty((3, N))
    E = np.empty((3, N))
    zh = np.empty(3)
    zt = np.empty(3)
    out = np.empty(M)
    for m in range(M):
        _tilt_axis(tilts[m, 0], tilts[m, 1], R_ref_h, zh)
        _tilt_axis(tilts[m, 2], tilts[m, 3], R_ref_t, zt)
        res = robust_candidate_cost(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, zh, zt, sigma2, mu_d, sigma_d, trim, q_hi, mad,
                                    huber_k, iterations, work, buf, W, E)
        v = _robust_violation(res, max_range, margin) if admissible else 0.0
        if v > 0:
            out[m] = INFEASIBLE + v
        else:
            out[m] = res[0] if math.isfinite(res[0]) else BAD_COST
    return out


@nb.njit(**_JIT)
def single_robust_cost(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, zh, zt, sigma2, mu_d, sigma_d, trim,
                       q_hi, mad, huber_k, iterations):
    """:func:`robust_candidate_cost` of one candidate with its own scratch space."""
    N = Rs.shape[1]
    return robust_candidate_cost(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, zh, zt, sigma2, mu_d, sigma_d, trim, q_hi, mad,
                                 huber_k, iterations, np.empty((5, N)), np.empty(3 * N),
                                 np.empty((3, N)), np.empty((3, N)))


def _robust_params(weights, options) -> tuple:
    from cmcfit.fitting.costs import RobustOptions, Weights

    weights = weights or Weights()
    o = options or RobustOptions()
    return (math.radians(weights.sigma_ps_deg), float(weights.mu_d_mm),
            float(weights.sigma_d_mm), float(o.trim), float(1 - o.trim), o.scale == "mad",
            float(o.huber_k), int(o.iterations))


def robust_cost_terms(motion, zh: np.ndarray, zt: np.ndarray, weights, options=None) -> dict:
    """Robust anatomy cost terms of one candidate by the kernel; the keys of
    :func:`cmcfit.fitting.costs.robust_terms` (``theta2_min``/``theta2_max``: the trimmed
    quantiles of θ2)."""
    res = single_robust_cost(*_robust_arrays(motion), _unit(zh), _unit(zt),
                             *_robust_params(weights, options))
    keys = ("total", "ps", "rom", "d", "d_physical", "fe_arc", "aa_arc", "theta2_min",
            "theta2_max")
    return dict(zip(keys, (float(v) for v in res)))


def _robust_arrays(motion) -> tuple:
    return (motion.R_soa, motion.p_sum_soa, motion.p_soa, motion.sum_R, motion.sum_p,
            motion.sum_Rtp)


def _unit(z) -> np.ndarray:
    z = np.asarray(z, dtype=float)
    return np.ascontiguousarray(z / np.linalg.norm(z))


class RobustTiltKernel:
    """The robust anatomy cost as a search objective of the 4-D tilt (the compiled form of
    :class:`cmcfit.fitting.search.RobustTiltObjective`; same interface as
    :class:`TiltObjective`, no literal problem).

    Parameters
    ----------
    motion : RelativeMotion
    R_ref_h, R_ref_t : ndarray, shape (3, 3)
    weights : Weights
    admissible : Admissible, optional
        Enabled: candidates whose trimmed facts lie outside the set rank above every admissible
        one (``INFEASIBLE`` plus the violation).
    options : RobustOptions, optional
    """

    def __init__(self, motion, R_ref_h, R_ref_t, weights, admissible=None, options=None) -> None:
        self.arrays = _robust_arrays(motion)
        self.R_ref_h = np.ascontiguousarray(R_ref_h, dtype=float)
        self.R_ref_t = np.ascontiguousarray(R_ref_t, dtype=float)
        on = bool(admissible is not None and admissible.enabled)
        self.params = _robust_params(weights, options)
        self.constraint = (on, math.radians(admissible.max_range_deg) if on else 0.0,
                           math.radians(admissible.singularity_margin_deg) if on else 0.0)
        self.n_evals = 0
        self.best_literal = math.inf
        self.best_literal_tilt: np.ndarray | None = None
        self.last_literal: np.ndarray | None = None

    def batch(self, tilts: np.ndarray) -> np.ndarray:
        tilts = np.ascontiguousarray(tilts, dtype=float).reshape(-1, 4)
        self.n_evals += tilts.shape[0]
        return batch_robust_tilt_costs(*self.arrays, tilts, self.R_ref_h, self.R_ref_t,
                                       *self.params, *self.constraint)

    def __call__(self, tilt: np.ndarray) -> float:
        return float(self.batch(tilt)[0])
