"""The compiled robust anatomy cost (:func:`robust_candidate_cost`, docs/robust.md) and its
batch entry point (:func:`batch_robust_tilt_costs`): order statistics from bins and brackets,
Huber-weighted locations."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from cmcfit.names import BAD_COST, INFEASIBLE

from ._common import (
    HALF,
    JIT,
    NBINS,
    PI,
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
    least_norm,
    rj_entries,
    theta2_sin_cos,
)


@nb.njit(**JIT)
def _block_angles(Rs, Rh, Rtt, start, stop, t1, t2, t3, s1, c1, f1, f3):
    """θ1, θ2, θ3 (radians) and sin θ1, cos θ1 of the samples ``start`` to ``stop`` − 1 into
    ``t1[:stop − start]`` ... ``c1[:stop − start]``, and the half-bin quotients
    ``(θ + π) / 2.5°`` of θ1 and θ3 into ``f1``, ``f3`` (divided here, four at a time, rather
    than in a scalar binning loop); a vectorised loop (the robust kernel's angles).

    ``Rh`` is the hand frame (columns xh, yh, zh), ``Rtt`` the transposed thumb frame (columns
    xt', yt', zt); ``Rs`` (9, N) as :func:`candidate_cost`. The arctangents are
    :func:`atan2_fast` (branch-free, so that the loop vectorises); the index is unsigned, so that
    numba's wraparound of a negative index does not turn the loads into gathers.
    """
    F = frames(Rh, Rtt)
    zt0, zt1, zt2 = Rtt[0, 2], Rtt[1, 2], Rtt[2, 2]
    for q in range(stop - start):
        k = np.uint64(start + q)  # unsigned: no wraparound of negative indices in the loop
        rj33, a13, a23, a31, a32 = rj_entries(Rs, k, F, zt0, zt1, zt2)
        t2[q], s1[q], c1[q] = theta2_sin_cos(rj33, a13, a23)
        a1 = atan2_fast(a23, a13)
        a3 = atan2_fast(a32, -a31)
        t1[q] = a1
        t3[q] = a3
        f1[q] = (a1 + PI) / HALF
        f3[q] = (a3 + PI) / HALF


#: Names of the values :func:`robust_candidate_cost` returns, in order (docs/robust.md).
ROBUST_FIELDS = ("total", "ps", "rom", "d", "d_physical", "fe_arc", "aa_arc", "theta2_min",
                 "theta2_max")


#: The MAD of normal data times this is its SD.
_MAD_TO_SD = 1.482602218505602


#: Most buckets of a bucket selection (:func:`_ranks`: about four values a bucket below it).
_NBUCKETS = 4096


#: Most fine bins of θ2 over [0, π] (0.18° each; about N / 4 of them, at least 64), counted in
#: the pass of :func:`_robust_bins`.
_NB2 = 1024


#: Values a selection sorts outright (insertion sort, no allocation).
_SMALL = 32


#: Every this many values make the sample that brackets the first Huber median.
_SAMPLE_STEP = 16


#: Half-width of that bracket, in standard deviations of the sample rank.
_SAMPLE_Z = 3.0


#: Half-width of the bracket of a later Huber median around the previous one (relative, in
#: squared norms: ±1 % in norms; an IRLS step moves the median by about 0.1 %).
_PREV_BRACKET = 0.02


@nb.njit(**JIT)
def _ranks(x, n, ks, out, buf):
    """The order statistics of ``x[:n]`` of ranks ``ks`` (from 0, int64) into ``out``.

    A bucket selection: one pass for the extremes, one that counts the values in about n / 4
    equal buckets between them (16 to 4096), then each wanted bucket's values are gathered into
    ``buf`` (≥ n, not overlapping ``x``) and sorted; up to :data:`_SMALL` values are sorted
    outright. Linear in n (unless most values fall in one bucket); the values are exact order
    statistics, as a sort would give.
    """
    if n <= _SMALL:  # a few values: sorted outright
        for i in range(n):
            v = x[i]
            j = i
            while j > 0 and buf[j - 1] > v:
                buf[j] = buf[j - 1]
                j -= 1
            buf[j] = v
        for r in range(ks.shape[0]):
            out[r] = buf[ks[r]]
        return
    mn = np.inf
    mx = -np.inf
    for i in range(n):
        mn = min(mn, x[i])
        mx = max(mx, x[i])
    if not mx > mn:
        for r in range(ks.shape[0]):
            out[r] = mn
        return
    B = min(max(n >> 2, 16), _NBUCKETS)
    scale = B / (mx - mn)
    counts = np.zeros(B, dtype=np.int64)
    for i in range(n):
        counts[max(min(int((x[i] - mn) * scale), B - 1), 0)] += 1
    cum = np.empty(B + 1, dtype=np.int64)
    cum[0] = 0
    for b in range(B):
        cum[b + 1] = cum[b] + counts[b]
    # the bucket of each wanted rank (the last bucket whose values start at or below it)
    nk = ks.shape[0]
    bk = np.empty(nk, dtype=np.int64)
    want = np.zeros(B, dtype=np.bool_)
    for r in range(nk):
        b = np.searchsorted(cum, ks[r], side="right") - 1
        b = min(max(b, 0), B - 1)
        bk[r] = b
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
        out[r] = vals[ks[r] - cum[b]]


@nb.njit(inline="always", **JIT)
def _lerp(a, b, g):
    """numpy's linear interpolation between neighbouring order statistics."""
    d = b - a
    return b - d * (1.0 - g) if g >= 0.5 else a + d * g


@nb.njit(inline="always", **JIT)
def _quantile_ranks(n, q_lo, q_hi, ks):
    """The four ranks numpy's ``quantile(x, [q_lo, q_hi])`` (``linear``) interpolates between,
    into ``ks[0:4]``; returns the two interpolation fractions."""
    v_lo = q_lo * (n - 1)
    v_hi = q_hi * (n - 1)
    k_lo = math.floor(v_lo)
    k_hi = math.floor(v_hi)
    ks[0] = k_lo
    ks[1] = min(k_lo + 1, n - 1)
    ks[2] = k_hi
    ks[3] = min(k_hi + 1, n - 1)
    return v_lo - k_lo, v_hi - k_hi


@nb.njit(inline="always", **JIT)
def _quantiles(x, n, q_lo, q_hi, buf):
    """numpy's ``quantile(x[:n], [q_lo, q_hi])`` (method ``linear``)."""
    ks = np.empty(4, dtype=np.int64)
    g_lo, g_hi = _quantile_ranks(n, q_lo, q_hi, ks)
    out = np.empty(4)
    _ranks(x, n, ks, out, buf)
    return _lerp(out[0], out[1], g_lo), _lerp(out[2], out[3], g_hi)


@nb.njit(inline="always", **JIT)
def _median(x, n, buf):
    """numpy's ``median(x[:n])``."""
    ks = np.empty(2, dtype=np.int64)
    ks[0] = (n - 1) >> 1
    ks[1] = n >> 1
    out = np.empty(2)
    _ranks(x, n, ks, out, buf)
    return out[1] if n & 1 else (out[0] + out[1]) / 2.0


@nb.njit(inline="always", **JIT)
def _mod2pi(a):
    """``a % 2π`` for a in (−2π, 2π) (the same value as Python's and numpy's)."""
    return a + TWO_PI if a < 0 else a


@nb.njit(inline="always", **JIT)
def _half_bin(a):
    """The 2.5° half-bin of an angle of (−π, π], as :func:`_histograms` bins it."""
    return min(max(int((a + PI) / HALF), 0), 2 * NBINS - 1)


@nb.njit(inline="always", **JIT)
def _t2_bins(n):
    """How many fine bins of θ2 :func:`_robust_bins` counts for ``n`` samples: a power of two
    near n / 4, from 64 to :data:`_NB2` (more bins than samples would only cost time)."""
    nb = 64
    while nb < _NB2 and 4 * nb < n:
        nb *= 2
    return nb


@nb.njit(inline="always", **JIT)
def _t2_bin(a, nb):
    """The fine bin of a θ2 of [0, π], of ``nb`` bins."""
    return min(max(int(a * (nb / PI)), 0), nb - 1)


@nb.njit(inline="always", **JIT)
def _robust_bins(t1, t2, t3, n1, lo1, hi1, n3, lo3, hi3, n2, hb):
    """One pass over the angles: the count and the extremes of every 2.5° half-bin of θ1 and of
    θ3 (``n1``, ``lo1``, ``hi1``, ``n3``, ... 144 each; ±inf when empty, binned as
    :func:`_histograms`) and the counts of θ2 in fine bins (``n2``, :func:`_t2_bins`); ``hb`` (3, N)
    int16 receives each sample's bin of θ1, θ2 and θ3. The fine bins are ``len(n2)``.

    The half-bins find each arc's largest gap (:func:`_trimmed_arc_kernel`) and, counted along
    the arc, the half-bin that holds each trimmed quantile; the fine bins hold θ2's median and
    quantiles (:func:`_binned_ranks`).
    """
    nb = n2.shape[0]
    n1[:] = 0
    n3[:] = 0
    n2[:] = 0
    lo1[:] = np.inf
    hi1[:] = -np.inf
    lo3[:] = np.inf
    hi3[:] = -np.inf
    for k in range(t1.shape[0]):
        a = t1[k]
        b = t3[k]
        j = _half_bin(a)
        i = _half_bin(b)
        l = _t2_bin(t2[k], nb)
        hb[0, k] = j
        hb[1, k] = l
        hb[2, k] = i
        n1[j] += 1
        n3[i] += 1
        n2[l] += 1
        if a < lo1[j]:  # noqa: PLR1730 (a store only when it changes)
            lo1[j] = a
        if a > hi1[j]:  # noqa: PLR1730
            hi1[j] = a
        if b < lo3[i]:  # noqa: PLR1730
            lo3[i] = b
        if b > hi3[i]:  # noqa: PLR1730
            hi3[i] = b


@nb.njit(**JIT)
def _binned_ranks(x, bidx, counts, first, ks, out, buf, buf2, arc, s0):
    """Order statistics of ranks ``ks`` from bin counts: the bin of each rank from the counts
    accumulated in bin order, then only the values of those bins gathered (one pass) and
    selected (:func:`_ranks`). Exact whenever the bins are ordered as the values.

    ``bidx`` holds the bin of each value of ``x``. ``arc`` False: ``x`` is θ2 in the fine bins
    of :func:`_t2_bin` (``first`` 0). ``arc`` True: ``x`` are angles in the half-bins of
    :func:`_half_bin` and the values ranked are their distances along the arc that starts at
    ``s0`` (in [0, 2π)) in half-bin ``first``, ``(x mod 2π − s0) mod 2π``. ``buf``, ``buf2``
    (≥ len(x)) are scratch.
    """
    nbins = counts.shape[0]
    nk = ks.shape[0]
    cum = np.empty(nbins + 1, dtype=np.int64)
    cum[0] = 0
    for s in range(nbins):
        b = first + s
        b = b - nbins if b >= nbins else b
        cum[s + 1] = cum[s] + counts[b]
    slot = np.full(nbins, -1, dtype=np.int64)
    kb = np.empty(nk, dtype=np.int64)
    below = np.empty(nk, dtype=np.int64)
    offs = np.empty(nk + 1, dtype=np.int64)
    nslot = 0
    total = 0
    for r in range(nk):
        s = min(max(np.searchsorted(cum, ks[r], side="right") - 1, 0), nbins - 1)
        b = first + s
        b = b - nbins if b >= nbins else b
        kb[r] = b
        below[r] = cum[s]
        if slot[b] < 0:
            slot[b] = nslot
            offs[nslot] = total
            total += counts[b]
            nslot += 1
    offs[nslot] = total
    fill = offs[:nslot].copy()
    for k in range(x.shape[0]):
        s = slot[bidx[k]]
        if s >= 0:
            v = x[k]
            buf[fill[s]] = _mod2pi(_mod2pi(v) - s0) if arc else v
            fill[s] += 1
    # one selection per bin, of all the ranks it holds
    local = np.empty(nk, dtype=np.int64)
    where = np.empty(nk, dtype=np.int64)
    val = np.empty(nk)
    for s in range(nslot):
        q = 0
        for r in range(nk):
            if slot[kb[r]] == s:
                local[q] = ks[r] - below[r]
                where[q] = r
                q += 1
        seg = buf[offs[s]:offs[s + 1]]
        _ranks(seg, seg.shape[0], local[:q], val, buf2)
        for i in range(q):
            out[where[i]] = val[i]


@nb.njit(inline="always", **JIT)
def _bracket_ranks(x, n, center, absdev, ks, lo, hi, out, buf, buf2):
    """Order statistics of ranks ``ks`` of ``x[:n]`` (of ``|x − center|`` with ``absdev``)
    known to lie in [lo, hi]: one pass counts the values below ``lo`` and gathers those in the
    bracket, which are then selected (:func:`_ranks`). Returns False (``out`` untouched) when a
    rank is not in the bracket after all."""
    below = 0
    for i in range(n):  # a count that vectorises, then the gather
        v = abs(x[i] - center) if absdev else x[i]
        below += 1 if v < lo else 0
    m = np.int64(0)
    for i in range(n):  # branch-free: every value is stored, and kept when in the bracket
        v = abs(x[i] - center) if absdev else x[i]
        buf[m] = v
        m += 1 if (v >= lo) & (v <= hi) else 0
    nk = ks.shape[0]
    local = np.empty(nk, dtype=np.int64)
    for r in range(nk):
        if not below <= ks[r] < below + m:
            return False
        local[r] = ks[r] - below
    _ranks(buf, m, local, out, buf2)
    return True


@nb.njit(inline="always", **JIT)
def _mad_bracket(n2, med, kk_lo, kk_hi):
    """A bracket [lo, hi] of the order statistics ``kk_lo`` ≤ ``kk_hi`` of ``|θ2 − med|`` from the
    fine bins of θ2: windows of bins widened about the median's bin until they hold more than
    ``kk_hi`` samples (the upper end: the farthest point of that window) and the widest holding
    at most ``kk_lo`` (the lower end: the nearest point outside it)."""
    nb = n2.shape[0]
    width = PI / nb
    jm = _t2_bin(med, nb)
    inside = 0
    lo = -1.0
    hi = np.inf
    for L in range(nb):
        a = jm - L
        b = jm + L
        if L == 0:
            inside += n2[jm]
        else:
            if a >= 0:
                inside += n2[a]
            if b < nb:
                inside += n2[b]
        near_lo = med - a * width if a > 0 else np.inf
        near_hi = (b + 1) * width - med if b + 1 < nb else np.inf
        if inside <= kk_lo:
            lo = min(near_lo, near_hi)
        if inside > kk_hi:
            far = max(med - max(a, 0) * width, min(b + 1, nb) * width - med)
            hi = far
            break
    pad = 1e-9 * width
    return lo - pad, hi + pad


@nb.njit(inline="always", **JIT)
def _sample_bracket(x, n, k_lo, k_hi, buf):
    """A bracket [lo, hi] of the order statistics ``k_lo`` ≤ ``k_hi`` of ``x[:n]`` from every
    :data:`_SAMPLE_STEP`-th value (its order statistics ±3 SD of the sample rank, as
    Floyd and Rivest's selection); (−inf, inf) for a short ``x``. ``buf`` (≥ n / 8) is scratch."""
    m = (n + _SAMPLE_STEP - 1) // _SAMPLE_STEP
    if m < 64:
        return -np.inf, np.inf
    for i in range(m):
        buf[i] = x[i * _SAMPLE_STEP]
    p_lo = k_lo / (n - 1)
    p_hi = k_hi / (n - 1)
    i_lo = math.floor(p_lo * (m - 1) - _SAMPLE_Z * math.sqrt(m * p_lo * (1 - p_lo)) - 1)
    i_hi = math.ceil(p_hi * (m - 1) + _SAMPLE_Z * math.sqrt(m * p_hi * (1 - p_hi)) + 1)
    ks = np.empty(2, dtype=np.int64)
    ks[0] = min(max(i_lo, 0), m - 1)
    ks[1] = min(max(i_hi, 0), m - 1)
    out = np.empty(2)
    _ranks(buf, m, ks, out, buf[m:])
    lo = out[0] if i_lo > 0 else -np.inf
    hi = out[1] if i_hi < m - 1 else np.inf
    return lo, hi


@nb.njit(**JIT)
def _trimmed_arc_kernel(t, lo, hi, u, buf, trim, q_hi):
    """:func:`cmcfit.fitting.costs.trimmed_arc` of angles ``t`` in (−π, π] with the half-bin
    extremes ``lo``, ``hi`` of :func:`_histograms`, by a selection over all samples (what
    :func:`_trimmed_arc_binned` falls back to).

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
    for i in range(2 * NBINS):
        if lo[i] <= hi[i]:
            if first < 0:
                first = i
            else:
                g = lo[i] - hi[last]
                if g > gap:
                    gap = g
                    start = lo[i]
            last = i
    g = lo[first] + TWO_PI - hi[last]
    if g > gap:
        gap = g
        start = lo[first]
    if gap > HALF:
        s0 = _mod2pi(start)
    else:
        for k in range(N):
            buf[k] = _mod2pi(t[k])
        srt = np.sort(buf[:N])
        best = srt[0] + TWO_PI - srt[N - 1]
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


@nb.njit(**JIT)
def _trimmed_arc_binned(t, bidx, n_h, lo, hi, u, buf, buf2, trim, q_hi):
    """:func:`_trimmed_arc_kernel` from the half-bin counts ``n_h`` and extremes of
    :func:`_robust_bins`: when the largest gap exceeds a half-bin (so the arc starts at the
    first sample of a half-bin) and ``trim`` > 0, the half-bins counted along the arc from its
    start say which hold the trimmed quantiles, and only their samples (``bidx``: the
    half-bin of each) are unrolled and selected; otherwise the selection over all samples."""
    N = t.shape[0]
    if N == 0 or not trim > 0:
        return _trimmed_arc_kernel(t, lo, hi, u, buf, trim, q_hi)
    first = -1
    last = -1
    gap = -1.0
    start = 0.0
    i_start = np.int64(-1)
    for i in range(2 * NBINS):
        if lo[i] <= hi[i]:
            if first < 0:
                first = i
            else:
                g = lo[i] - hi[last]
                if g > gap:
                    gap = g
                    start = lo[i]
                    i_start = i
            last = i
    g = lo[first] + TWO_PI - hi[last]
    if g > gap:
        gap = g
        start = lo[first]
        i_start = first
    if not gap > HALF:
        return _trimmed_arc_kernel(t, lo, hi, u, buf, trim, q_hi)
    ks = np.empty(4, dtype=np.int64)
    g_lo, g_hi = _quantile_ranks(N, trim, q_hi, ks)
    out = np.empty(4)
    _binned_ranks(t, bidx, n_h, i_start, ks, out, buf, buf2, np.bool_(True), _mod2pi(start))
    return _lerp(out[2], out[3], g_hi) - _lerp(out[0], out[1], g_lo)


@nb.njit(**JIT)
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
            return least_norm(A, r)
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


@nb.njit(inline="always", **JIT)
def _ordinary_normal(Rs, Ps, s1, c1, Rh, sum_R, sum_p, sum_Rtp, A, r):
    """The unweighted normal equations of the 13 location unknowns, from the per-trial sums and
    the three u1-weighted ones of the anatomy kernel (:func:`block_sums` of every sample:
    ``Σ b``, ``Σ b^T Rm``, ``Σ b · Σ_i p̃i``)."""
    N = Rs.shape[1]
    ss, sc, g0, g1, g2, h, _ = block_sums(Rs, Ps, 0, N, s1, s1, c1, Rh[0, 0], Rh[1, 0],
                                           Rh[2, 0], Rh[0, 1], Rh[1, 1], Rh[2, 1])
    B, G = b_and_g(ss, sc, g0, g1, g2, Rh)
    A[:, :] = 0.0
    for i in range(3):
        A[i, i] = 3.0 * N
        A[i, 3] = A[3, i] = 3.0 * B[i]
        r[i] = sum_p[i]
    A[3, 3] = 3.0 * N
    r[3] = h
    for j in range(3):
        for m in range(3):
            o = 4 + 3 * m
            A[3, o + j] = A[o + j, 3] = G[j]
            A[o + j, o + j] = N
            r[o + j] = sum_Rtp[m, j]
            for i in range(3):
                A[i, o + j] = A[o + j, i] = sum_R[i, j]


@nb.njit(inline="always", **JIT)
def _residual_sq(Rs, P9, s1, c1, Rh, x, E, lo):
    """``E[m, k]`` = |ph + d b(k) + Rm(k) qm − pm(k)|² for the solution ``x`` (13,), mm²; returns
    how many are below ``lo`` (the count of :func:`_huber_median`, in the same pass)."""
    N = Rs.shape[1]
    x0, x1, x2 = Rh[0, 0], Rh[1, 0], Rh[2, 0]
    y0, y1, y2 = Rh[0, 1], Rh[1, 1], Rh[2, 1]
    ph0, ph1, ph2, d = x[0], x[1], x[2], x[3]
    q00, q01, q02 = x[4], x[5], x[6]
    q10, q11, q12 = x[7], x[8], x[9]
    q20, q21, q22 = x[10], x[11], x[12]
    E0 = E[0]
    E1 = E[1]
    E2 = E[2]
    below = 0
    for k in range(N):
        s = s1[k]
        c = c1[k]
        a0 = ph0 + d * (-s * x0 + c * y0)
        a1 = ph1 + d * (-s * x1 + c * y1)
        a2 = ph2 + d * (-s * x2 + c * y2)
        r0, r1, r2 = Rs[0, k], Rs[1, k], Rs[2, k]
        r3, r4, r5 = Rs[3, k], Rs[4, k], Rs[5, k]
        r6, r7, r8 = Rs[6, k], Rs[7, k], Rs[8, k]
        e0 = a0 + r0 * q00 + r1 * q01 + r2 * q02 - P9[0, k]
        e1 = a1 + r3 * q00 + r4 * q01 + r5 * q02 - P9[1, k]
        e2 = a2 + r6 * q00 + r7 * q01 + r8 * q02 - P9[2, k]
        v0 = e0 * e0 + e1 * e1 + e2 * e2
        e0 = a0 + r0 * q10 + r1 * q11 + r2 * q12 - P9[3, k]
        e1 = a1 + r3 * q10 + r4 * q11 + r5 * q12 - P9[4, k]
        e2 = a2 + r6 * q10 + r7 * q11 + r8 * q12 - P9[5, k]
        v1 = e0 * e0 + e1 * e1 + e2 * e2
        e0 = a0 + r0 * q20 + r1 * q21 + r2 * q22 - P9[6, k]
        e1 = a1 + r3 * q20 + r4 * q21 + r5 * q22 - P9[7, k]
        e2 = a2 + r6 * q20 + r7 * q21 + r8 * q22 - P9[8, k]
        v2 = e0 * e0 + e1 * e1 + e2 * e2
        E0[k] = v0
        E1[k] = v1
        E2[k] = v2
        below += (1 if v0 < lo else 0) + (1 if v1 < lo else 0) + (1 if v2 < lo else 0)
    return below


@nb.njit(inline="always", **JIT)
def _huber_median(E2, n, lo, hi, below, buf, buf2):
    """The median of the residual norms from their squares ``E2[:n]`` (the square root is
    monotone, so the middle squares are the squares of the middle norms), selected among the
    values in the bracket [lo, hi] (``below`` of them are below it): one gather, a small
    selection. Returns the median norm and its square; when the median is not in the bracket,
    a selection over all values."""
    ks = np.empty(2, dtype=np.int64)
    ks[0] = (n - 1) >> 1
    ks[1] = n >> 1
    out = np.empty(2)
    m = np.int64(0)
    if below <= ks[0]:
        for i in range(n):  # branch-free: every value is stored, and kept when in the bracket
            v = E2[i]
            buf[m] = v
            m += 1 if (v >= lo) & (v <= hi) else 0
    if below <= ks[0] and ks[1] < below + m:
        ks[0] -= below
        ks[1] -= below
        _ranks(buf, m, ks, out, buf2)
    else:
        _ranks(E2, n, ks, out, buf)
    a = math.sqrt(out[0])
    b = math.sqrt(out[1])
    med = b if n & 1 else (a + b) / 2.0
    return med, med * med


@nb.njit(inline="always", **JIT)
def _downweight(Rs, P9, s1, c1, Rh, E2, idx, nd, c_huber, A, r):
    """Turn the unweighted normal equations ``A``, ``r`` (:func:`_ordinary_normal`) into the
    Huber-weighted ones (``locate_huber``'s system) by taking ``1 − w`` of the terms of the
    sample-markers whose weight ``w = c / e`` is below 1 (the few beyond the threshold: the
    flat indices ``idx[:nd]`` of the squared norms ``E2``, ascending).

    The terms of each marker are summed first (23 sums), then taken from the equations."""
    N = Rs.shape[1]
    x0, x1, x2 = Rh[0, 0], Rh[1, 0], Rh[2, 0]
    y0, y1, y2 = Rh[0, 1], Rh[1, 1], Rh[2, 1]
    c2 = c_huber * c_huber
    p = 0
    for m in range(3):
        o = 4 + 3 * m
        end = (m + 1) * N
        sv = 0.0
        sb0 = sb1 = sb2 = 0.0
        s00 = s01 = s02 = s10 = s11 = s12 = s20 = s21 = s22 = 0.0
        sbr0 = sbr1 = sbr2 = 0.0
        sp0 = sp1 = sp2 = 0.0
        srp0 = srp1 = srp2 = 0.0
        sbp = 0.0
        while p < nd and idx[p] < end:
            i = idx[p]
            p += 1
            e2 = E2[i]
            if not e2 > c2:
                continue
            k = i - m * N
            v = 1.0 - c_huber / max(math.sqrt(e2), 1e-300)
            s = s1[k]
            cc = c1[k]
            b0 = -s * x0 + cc * y0
            b1 = -s * x1 + cc * y1
            b2 = -s * x2 + cc * y2
            q0 = P9[3 * m, k]
            q1 = P9[3 * m + 1, k]
            q2 = P9[3 * m + 2, k]
            r00, r01, r02 = Rs[0, k], Rs[1, k], Rs[2, k]
            r10, r11, r12 = Rs[3, k], Rs[4, k], Rs[5, k]
            r20, r21, r22 = Rs[6, k], Rs[7, k], Rs[8, k]
            vb0 = v * b0
            vb1 = v * b1
            vb2 = v * b2
            vq0 = v * q0
            vq1 = v * q1
            vq2 = v * q2
            sv += v
            sb0 += vb0
            sb1 += vb1
            sb2 += vb2
            s00 += v * r00
            s01 += v * r01
            s02 += v * r02
            s10 += v * r10
            s11 += v * r11
            s12 += v * r12
            s20 += v * r20
            s21 += v * r21
            s22 += v * r22
            sbr0 += vb0 * r00 + vb1 * r10 + vb2 * r20
            sbr1 += vb0 * r01 + vb1 * r11 + vb2 * r21
            sbr2 += vb0 * r02 + vb1 * r12 + vb2 * r22
            sp0 += vq0
            sp1 += vq1
            sp2 += vq2
            srp0 += r00 * vq0 + r10 * vq1 + r20 * vq2
            srp1 += r01 * vq0 + r11 * vq1 + r21 * vq2
            srp2 += r02 * vq0 + r12 * vq1 + r22 * vq2
            sbp += vb0 * q0 + vb1 * q1 + vb2 * q2
        for i in range(3):
            A[i, i] -= sv
            A[o + i, o + i] -= sv
        A[3, 3] -= sv
        A[0, 3] -= sb0
        A[1, 3] -= sb1
        A[2, 3] -= sb2
        A[3, 0] -= sb0
        A[3, 1] -= sb1
        A[3, 2] -= sb2
        A[0, o] -= s00
        A[0, o + 1] -= s01
        A[0, o + 2] -= s02
        A[1, o] -= s10
        A[1, o + 1] -= s11
        A[1, o + 2] -= s12
        A[2, o] -= s20
        A[2, o + 1] -= s21
        A[2, o + 2] -= s22
        A[o, 0] -= s00
        A[o + 1, 0] -= s01
        A[o + 2, 0] -= s02
        A[o, 1] -= s10
        A[o + 1, 1] -= s11
        A[o + 2, 1] -= s12
        A[o, 2] -= s20
        A[o + 1, 2] -= s21
        A[o + 2, 2] -= s22
        A[3, o] -= sbr0
        A[o, 3] -= sbr0
        A[3, o + 1] -= sbr1
        A[o + 1, 3] -= sbr1
        A[3, o + 2] -= sbr2
        A[o + 2, 3] -= sbr2
        r[0] -= sp0
        r[1] -= sp1
        r[2] -= sp2
        r[3] -= sbp
        r[o] -= srp0
        r[o + 1] -= srp1
        r[o + 2] -= srp2


@nb.njit(**JIT)
def robust_candidate_cost(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, zh, zt, sigma2, mu_d, sigma_d,
                          trim, q_hi, mad, huber_k, iterations, work, buf, buf2, u, E, idx,
                          hb):
    """Robust anatomy cost terms of one candidate (:func:`cmcfit.fitting.costs.robust_terms`).

    Compiled apart (inlined into :func:`batch_robust_tilt_costs`, it made that kernel's compile
    longer than the two together).

    One pass of :func:`_block_angles` over every sample, one of :func:`_robust_bins`; the order
    statistics (θ2's median and trim quantiles, its MAD, the trimmed arcs' quantiles, each Huber
    step's median of the 3N residual norms) are selected among the few values that bins or a
    bracket say can hold them, so each costs about one pass; per Huber step one pass for the
    squared residual norms, one for the median and the down-weighting candidates, and a
    correction of the unweighted normal equations over the down-weighted sample-markers only.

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
    work : ndarray, shape (7, N)
    buf, buf2 : ndarray, shape (3 N,)
    u : ndarray, shape (N,)
    E : ndarray, shape (3, N)
    idx : ndarray of int64, shape (3 N,)
    hb : ndarray of int16, shape (3, N)
        Scratch space (:func:`robust_scratch`).

    Returns
    -------
    ndarray, shape (9,)
        See :data:`ROBUST_FIELDS`.
    """
    N = Rs.shape[1]
    Rh = frame_from_z(zh)
    Rtt = frame_from_z(zt)
    t1 = work[0]
    t2 = work[1]
    t3 = work[2]
    s1 = work[3]
    c1 = work[4]
    _block_angles(Rs, Rh, Rtt, np.int64(0), N, t1, t2, t3, s1, c1, work[5], work[6])
    H = 2 * NBINS
    n1 = np.empty(H, dtype=np.int64)
    n3 = np.empty(H, dtype=np.int64)
    n2 = np.empty(_t2_bins(N), dtype=np.int64)
    bins = np.empty((4, H))
    _robust_bins(t1, t2, t3, n1, bins[0], bins[1], n3, bins[2], bins[3], n2, hb)

    # PS term: the spread of θ2, and its trimmed extremes for the admissible set
    nq = 6 if trim > 0 else 2  # the two middle ranks, and the four of the trim quantiles
    ks = np.empty(nq, dtype=np.int64)
    ks[0] = (N - 1) >> 1
    ks[1] = N >> 1
    g_lo = 0.0
    g_hi = 0.0
    if trim > 0:
        g_lo, g_hi = _quantile_ranks(N, trim, q_hi, ks[2:])
    st = np.empty(nq)
    if mad or trim > 0:
        _binned_ranks(t2, hb[1], n2, np.int64(0), ks, st, buf, buf2, np.bool_(False), 0.0)
    if mad:
        med = st[1] if N & 1 else (st[0] + st[1]) / 2.0
        mk = ks[:2]
        mo = np.empty(2)
        lo, hi = _mad_bracket(n2, med, mk[0], mk[1])
        if not _bracket_ranks(t2, N, med, True, mk, lo, hi, mo, buf, buf2):
            for k in range(N):
                u[k] = abs(t2[k] - med)
            _ranks(u, N, mk, mo, buf)
        spread = _MAD_TO_SD * (mo[1] if N & 1 else (mo[0] + mo[1]) / 2.0)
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
    if trim > 0:
        t2lo = _lerp(st[2], st[3], g_lo)
        t2hi = _lerp(st[4], st[5], g_hi)
    else:
        t2lo = np.inf
        t2hi = -np.inf
        for k in range(N):
            t2lo = min(t2lo, t2[k])
            t2hi = max(t2hi, t2[k])

    # RoM term: trimmed arcs
    r1 = _trimmed_arc_binned(t1, hb[0], n1, bins[0], bins[1], u, buf, buf2, trim, q_hi)
    r3 = _trimmed_arc_binned(t3, hb[2], n3, bins[2], bins[3], u, buf, buf2, trim, q_hi)
    rom = r3 / r1 if r1 > 0 else np.inf

    # d: Huber IRLS of the locations, from the ordinary solution
    A0 = np.empty((13, 13))
    r0 = np.empty(13)
    _ordinary_normal(Rs, Ps, s1, c1, Rh, sum_R, sum_p, sum_Rtp, A0, r0)
    x = _solve_dense(A0, r0)
    if iterations > 0 and math.isfinite(huber_k):
        E2 = E.ravel()
        n3N = 3 * N
        prev = -1.0
        for _ in range(iterations):
            # the median's bracket: about the previous step's median, or from a sample
            lo = prev * (1.0 - _PREV_BRACKET) if prev > 0 else -np.inf
            hi = prev * (1.0 + _PREV_BRACKET) if prev > 0 else np.inf
            below = _residual_sq(Rs, P9, s1, c1, Rh, x, E, lo)
            if not prev > 0:
                lo, hi = _sample_bracket(E2, n3N, (n3N - 1) >> 1, n3N >> 1, buf)
                below = 0
                for i in range(n3N):
                    below += 1 if E2[i] < lo else 0
            med_e, prev = _huber_median(E2, n3N, lo, hi, below, buf, buf2)
            c = huber_k * med_e
            if not (math.isfinite(c) and c > 0):
                break
            c2 = c * c
            nd = np.int64(0)
            for i in range(n3N):  # the down-weighted sample-markers (branch-free)
                idx[nd] = i
                nd += 1 if E2[i] > c2 else 0
            Aw = A0.copy()
            rw = r0.copy()
            _downweight(Rs, P9, s1, c1, Rh, E2, idx, nd, c, Aw, rw)
            x = _solve_dense(Aw, rw)
    # physical sign: mean_k b(k) · (c(k) − ph), c the centroid of the thumb markers, from the
    # sums of the ordinary equations (Σ b = A0[0:3, 3] / 3, Σ b · Σ_i p̃i = r0[3])
    side = r0[3] / 3.0 - (A0[0, 3] * x[0] + A0[1, 3] * x[1] + A0[2, 3] * x[2]) / 3.0
    d_phys, dterm = d_term(x[3], side, mu_d, sigma_d)
    out = np.empty(9)
    cost_head(out, ps, rom, dterm, d_phys)
    out[5] = r1
    out[6] = r3
    out[7] = t2lo
    out[8] = t2hi
    return out


@nb.njit(inline="always", **JIT)
def _robust_violation(res, max_range, margin):
    """:func:`excess` of a candidate's values (:data:`ROBUST_FIELDS`)."""
    return excess(res[5], res[6], res[7], res[8], max_range, margin)


#: ``fields`` of :func:`batch_robust_tilt_costs` when they are not wanted.
NO_ROBUST_FIELDS = np.empty((0, 9))


def robust_scratch(n: int) -> tuple:
    """Scratch space of :func:`robust_candidate_cost` for ``n`` samples: work (7, n), buf and
    buf2 (3 n,), u (n,), E (3, n), idx (3 n,) int64, hb (3, n) int16."""
    return (np.empty((7, n)), np.empty(3 * n), np.empty(3 * n), np.empty(n), np.empty((3, n)),
            np.empty(3 * n, dtype=np.int64), np.empty((3, n), dtype=np.int16))


@nb.njit(**JIT)
def batch_robust_tilt_costs(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, tilts, R_ref_h, R_ref_t, sigma2,
                            mu_d, sigma_d, trim, q_hi, mad, huber_k, iterations, admissible,
                            max_range, margin, work, buf, buf2, u, E, idx, hb, fields):
    """Search objective of the robust cost for candidates given as tilts (M, 4), or as axes
    (M, 6), rows (zh, zt); (M,). ``fields`` ((M, 9), or (0, 9) for none) receives the values of
    :func:`robust_candidate_cost`.

    With ``admissible``, a candidate whose trimmed facts lie outside the admissible set gets
    ``INFEASIBLE`` plus its violation (as :class:`cmcfit.fitting.search.RobustTiltObjective`);
    a non-finite cost is ``BAD_COST``. ``work`` ... ``hb`` are scratch space
    (:func:`robust_scratch`), passed in so that a search calling this once per candidate
    allocates nothing.
    """
    M = tilts.shape[0]
    zh = np.empty(3)
    zt = np.empty(3)
    out = np.empty(M)
    for m in range(M):
        candidate_axes(tilts, m, R_ref_h, R_ref_t, zh, zt)
        res = robust_candidate_cost(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, zh, zt, sigma2, mu_d,
                                    sigma_d, trim, q_hi, mad, huber_k, iterations, work, buf,
                                    buf2, u, E, idx, hb)
        if fields.shape[0] > 0:
            for f in range(res.shape[0]):
                fields[m, f] = res[f]
        v = _robust_violation(res, max_range, margin) if admissible else 0.0
        if v > 0:
            out[m] = INFEASIBLE + v
        else:
            out[m] = res[0] if math.isfinite(res[0]) else BAD_COST
    return out
