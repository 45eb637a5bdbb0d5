"""The compiled hot loop: the cost of candidate axis pairs, one at a time or in batches.

Everything a search evaluates thousands of times lives here, compiled with numba and cached on
disk in cmcfit's versioned cache directory (:mod:`cmcfit.fitting.warmup`: the set-up compiles
them with ``cmcfit warmup``, so a command only loads them). The plain numpy implementation in
:mod:`cmcfit.fitting.costs` is the reference these kernels are tested against (to 1e-9): the
anatomy cost and the two reconstruction costs (:func:`candidate_cost`) and, at the end of this
module, the robust anatomy cost (:func:`robust_candidate_cost`, docs/robust.md).

The anatomy kernel walks the samples once (:func:`_fused_pass`), in blocks of 128 whose rows of
``Rm`` and angles stay in the L1 cache. Per block, a vectorised loop forms the five entries of
``Rj(k)`` it needs from ``v = Rm zt`` and ``w = zh^T Rm`` (33 multiply-adds a sample,
:func:`_rj_entries`), θ2 (a branch-free Cephes-style ``atan2`` in two divisions,
:func:`atan2_fast`), sin/cos θ1 without an arctangent, and for θ1 and θ3 only a pseudo-angle
(:func:`_psi`: one division, monotone in the angle, so that binning and extremes need no
arctangent; :func:`_block_psi`); a second loop sums the u1-weighted terms of the location least
squares, with b(k) = −sin θ1 xh + cos θ1 yh formed per sample (Σ b, Σ b^T Rm, Σ b · Σ_i p̃i), and
θ2 (:func:`_block_sums`); a third the squared deviations of θ2 from the block's mean, merged into
the running sum by Chan, Golub and LeVeque's update (as sound as two passes); a scalar loop keeps
the extremes of 144 equal cells of each pseudo-angle (at most 3.2° of angle wide) and of θ2
(:func:`_bin_block`). Only the cells' extremes become angles (:func:`_psi_to_angle`), and the
shortest arcs follow from them. Below 175° an arc is also the mode-centred range (the mode, a 5°
bin centre, lies within 2.5° of the data, so the cut at mode ± 180° misses them), and so the
literal cost needs no mode; a candidate with a wider arc takes a second pass that bins the
pseudo-angles into the 2.5° half-bins of the published 5° histogram (:func:`_half_bins`: a
table of boundaries, :func:`_psi_half_bin`), from which the mode, the mode-centred ranges and the
arcs follow exactly (about a tenth of random candidates over the tilt disc, almost none near an
anatomical answer). The sums are reduced to a 4 × 4 solve; the 2-DOF model's sums take a second
pass, since they need θ2's mean (:func:`_two_dof_sums`). On a 4395-sample phantom repetition, one
thread, an evaluation takes 63.7 µs against 82.8 µs for the kernel of commit 7d21abc (0.77×;
minimum of 7 interleaved batches of 3000 random candidates over the admissible set in one
process, CPU time, medians 65.4 and 87.2 µs, on a 2-core machine under a load of 8: ``python
benchmarks/bench_kernels.py``; ``benchmarks/profile_kernel.py`` times the loops), and a default
search per repetition 0.48 s against 0.67 s. The angle loop is bound by its floating-point work,
the binning loop, scalar, by its loads and stores. The costs differ from those of commit 7d21abc
in their last bits (1e-13 relative), far inside the reproducibility contract's tolerances.

Compiling: a kernel that calls another links a copy of the callee's machine code and optimises and
generates it again, so the cost kernels are compiled into few entry points. The anatomy cost is
compiled into :func:`candidate_cost` and :func:`batch_tilt_costs` (:func:`cost_terms`,
:func:`batch_costs` and the Nelder–Mead loop :func:`nelder_mead_tilt` all call the latter), the
robust cost into :func:`robust_candidate_cost` and :func:`batch_robust_tilt_costs`; helpers with
one caller
are inlined by numba rather than compiled apart; no kernel uses numba's BLAS products, ``lstsq``
or an array assigned to a slice (each compiles numba's wrappers, or its message formatting, into
every kernel that calls it); and no constant is passed as a literal (see ``_JIT``). On a cold
cache and a machine with two cores or more, :func:`compile_all` leaves the robust cost's entry
points to a second process (``CMCFIT_COMPILE_PROCESSES=1`` keeps it to one), which compiles them
into the same cache while this one compiles the anatomy cost's, then loads them. A cold ``cmcfit
warmup`` takes 25.1 and 26.2 s against 74.8 and 69.4 s for commit 7d21abc on a 2-core machine
with no other load, alternately on empty caches (0.36×; CPU time 51.4 against 74.0 s, 0.69×:
``python benchmarks/bench_warmup.py --rounds 2``); a machine busy with other jobs gains less
from the second process, down to the CPU time's ratio.

The data are laid out structure-of-arrays: ``Rs`` is ``Rm`` as (9, N) with row ``3 i + j`` holding
``Rm[:, i, j]``; ``Ps`` is the centred ``Σ_i pmi(k)`` as (3, N).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numba as nb
import numpy as np

from cmcfit.fitting import kernel_cache
from cmcfit.fitting.kernel_cache import install_cache_locator
from cmcfit.joint import MODE_BIN
from cmcfit.names import BAD_COST, COMPILED_OBJECTIVES, INFEASIBLE

# before the first @njit: the kernels cache in cmcfit's versioned cache directory
install_cache_locator()

__all__ = [
    "KERNEL_FIELDS",
    "METHOD_CODES",
    "atan2_fast",
    "batch_costs",
    "candidate_cost",
    "frame_from_z",
]

_FM = {"reassoc", "contract", "nsz"}
_JIT: dict[str, Any] = {"cache": True, "fastmath": _FM, "error_model": "numpy", "nogil": True}
# An integer or boolean constant passed to another kernel is wrapped (``np.int64(0)``,
# ``np.bool_(True)``), and so is the first value of a variable that is passed: a literal argument
# makes numba compile the callee once more for that value (and, for a variable, once for its first
# value before its type is unified), which costs compile time and nothing else.
#: The 2-DOF pass without ``reassoc``: with both ``reassoc`` and ``contract``, LLVM fused its
#: sums differently when the kernel was compiled in the process and when it was loaded from
#: numba's on-disk cache (the last bits of ``sse_2dof``, and so the recon2 search path, differed
#: between a cold and a warm cache: tests/test_kernels.py checks they agree).
_JIT_2DOF: dict[str, Any] = {**_JIT, "fastmath": {"contract", "nsz"}}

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
_PI = math.pi
_TWO_PI = 2 * math.pi
_BIN = float(MODE_BIN)  # the canonical reference's 5° bin (joint.MODE_BIN)
_HALF = _BIN / 2
_NBINS = round(_TWO_PI / _BIN)
_TOP = np.uint64(2 * _NBINS - 1)  # the last half-bin, as an unsigned index

#: Names of the values :func:`candidate_cost` returns, in order.
KERNEL_FIELDS = ("total", "ps", "rom", "d", "d_physical", "sse", "n", "sse_2dof", "total_literal",
                 "fe_arc", "aa_arc", "fe_mode_range", "aa_mode_range", "t2_min", "t2_max")


#: Which cost :func:`batch_costs` returns: the anatomy cost, or the reconstruction RMS (mm) of the
#: 3-DOF model or of the 2-DOF model (θ2 fixed to its mean).
METHOD_CODES: dict[str, int] = {name: code for code, name in enumerate(COMPILED_OBJECTIVES)}


@nb.njit(inline="always", **_JIT)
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
    a = (_PI - a) + 2 * _MOREBITS if x < 0 else a
    return -a if y < 0 else a


@nb.njit(inline="always", **_JIT)
def _wrap(a: float) -> float:
    """Wrap a difference of two angles of (−π, π] (so a ∈ (−2π, 2π)) to (−π, π]."""
    a = a - _TWO_PI if a > _PI else a
    return a + _TWO_PI if a <= -_PI else a


@nb.njit(**_JIT)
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


@nb.njit(inline="always", **_JIT)
def _frames(Rh, Rtt):
    """The 15 entries of ``Rh`` (columns xh, yh, zh) and ``Rtt`` (columns xt', yt', zt) that
    :func:`_rj_entries` reads, as a tuple of locals (so that a loop hoists them and vectorises)."""
    return (Rh[0, 0], Rh[1, 0], Rh[2, 0], Rh[0, 1], Rh[1, 1], Rh[2, 1], Rh[0, 2], Rh[1, 2],
            Rh[2, 2], Rtt[0, 0], Rtt[1, 0], Rtt[2, 0], Rtt[0, 1], Rtt[1, 1], Rtt[2, 1])


@nb.njit(inline="always", **_JIT)
def _rj_entries(Rs, k, F, zt0, zt1, zt2):
    """The five entries of ``Rj(k) = Rh^T Rm(k) Rt^T`` the angles need: Rj33, Rj13, Rj23, Rj31,
    Rj32, from ``v = Rm zt`` and ``w = zh^T Rm`` (33 multiply-adds instead of the 45 of five
    9-term dot products); ``F`` from :func:`_frames`, ``zt`` the third column of ``Rtt``."""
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


@nb.njit(inline="always", **_JIT)
def _theta2_sin_cos(rj33, a13, a23):
    """θ2 = atan2(√(Rj13² + Rj23²), Rj33) ∈ [0, π], and sin θ1, cos θ1 from Rj13, Rj23 without
    an arctangent; at θ2 = 0 or π atan2 gives θ1 = 0, so (0, 1)."""
    rho = math.sqrt(a13 * a13 + a23 * a23)
    inv = 1.0 / rho if rho > 0 else 0.0
    return atan2_fast(rho, rj33), a23 * inv, a13 * inv if rho > 0 else 1.0


@nb.njit(**_JIT)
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
    F = _frames(Rh, Rtt)
    zt0, zt1, zt2 = Rtt[0, 2], Rtt[1, 2], Rtt[2, 2]
    for q in range(stop - start):
        k = np.uint64(start + q)  # unsigned: no wraparound of negative indices in the loop
        rj33, a13, a23, a31, a32 = _rj_entries(Rs, k, F, zt0, zt1, zt2)
        t2[q], s1[q], c1[q] = _theta2_sin_cos(rj33, a13, a23)
        a1 = atan2_fast(a23, a13)
        a3 = atan2_fast(a32, -a31)
        t1[q] = a1
        t3[q] = a3
        f1[q] = (a1 + _PI) / _HALF
        f3[q] = (a3 + _PI) / _HALF


@nb.njit(inline="always", **_JIT)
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
    theta = -math.pi + _HALF * np.arange(1, 2 * _NBINS)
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


@nb.njit(inline="always", **_JIT)
def _psi_half_bin(p):
    """The 2.5° half-bin (0 … 143) of the angle whose pseudo-angle is ``p`` (:func:`_psi`), as
    floor((θ + π) / 2.5°) (but for a sample within rounding of a boundary): a cell of
    :func:`_psi_tables` and one comparison. The cell index is clamped as an unsigned integer
    (π ↦ the last cell; a NaN, harmlessly, too)."""
    c = min(np.uint64(int(p * _PSI_SCALE)), _PSI_TOP)
    return _PSI_BASE[c] + np.uint64(p >= _PSI_NEXT[c])


@nb.njit(inline="always", **_JIT)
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
_LITERAL_ARC = _PI - 2 * _HALF


@nb.njit(**_JIT)
def _block_psi(Rs, Rh, Rtt, start, stop, p1, t2, p3, s1, c1, f1, f3):
    """As :func:`_block_angles` for the anatomy kernel, which needs θ1 and θ3 only binned: their
    pseudo-angles (:func:`_psi`, one division each, no arctangent) into ``p1``, ``p3``, their
    equal cells (``p · 36``, :data:`_CELLS_PER_UNIT`) into ``f1``, ``f3``, θ2 and sin θ1, cos θ1
    into ``t2``, ``s1``, ``c1``; a vectorised loop."""
    F = _frames(Rh, Rtt)
    zt0, zt1, zt2 = Rtt[0, 2], Rtt[1, 2], Rtt[2, 2]
    for q in range(stop - start):
        k = np.uint64(start + q)
        rj33, a13, a23, a31, a32 = _rj_entries(Rs, k, F, zt0, zt1, zt2)
        t2[q], s1[q], c1[q] = _theta2_sin_cos(rj33, a13, a23)
        a = _psi(a23, a13)
        b = _psi(a32, -a31)
        p1[q] = a
        p3[q] = b
        f1[q] = a * _CELLS_PER_UNIT
        f3[q] = b * _CELLS_PER_UNIT


@nb.njit(**_JIT)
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
    H = 2 * _NBINS
    for k in range(L):
        a = v1[k]
        b = v3[k]
        c = t2[k]
        j = min(np.uint64(int(f1[k])), _TOP)
        i = min(np.uint64(int(f3[k])), _TOP)
        n[j] += 1
        n[H + i] += 1
        lo1[j] = min(lo1[j], a)
        hi1[j] = max(hi1[j], a)
        lo3[i] = min(lo3[i], b)
        hi3[i] = max(hi3[i], b)
        lo2 = min(lo2, c)
        hi2 = max(hi2, c)
    return lo2, hi2


@nb.njit(inline="always", **_JIT)
def _fold_bins(n, counts1, counts3):
    """The 5° bin counts (72 each) from the half-bin counts ``n`` of :func:`_bin_block`."""
    H = 2 * _NBINS
    for j in range(_NBINS):
        counts1[j] = n[2 * j] + n[2 * j + 1]
        counts3[j] = n[H + 2 * j] + n[H + 2 * j + 1]


@nb.njit(inline="always", **_JIT)
def _b_and_g(ss, sc, g0, g1, g2, Rh):
    """``B`` = Σ b(k) = −Σ sin θ1 xh + Σ cos θ1 yh (3,) and ``G`` = Σ b(k)^T Rm(k) (3,) from the
    sums of :func:`_block_sums` (``Rh`` the candidate's hand frame)."""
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
_BLOCK = 128


@nb.njit(inline="always", **_JIT)
def _block_sums(Rs, Ps, start, stop, t2, s1, c1, xh0, xh1, xh2, yh0, yh1, yh2):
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


@nb.njit(inline="always", **_JIT)
def _sq_dev(t, L, m):
    """Σ (t[k] − m)² over the first ``L`` values (a vectorised loop)."""
    q = 0.0
    for k in range(L):
        e = t[k] - m
        q += e * e
    return q


@nb.njit(inline="always", **_JIT)
def _clear_bins(n, lo1, hi1, lo3, hi3):
    """Empty counts and extremes (±inf) before a pass of :func:`_bin_block`."""
    n[:] = 0
    lo1[:] = np.inf
    hi1[:] = -np.inf
    lo3[:] = np.inf
    hi3[:] = -np.inf


@nb.njit(inline="always", **_JIT)
def _extremes_to_angles(lo1, hi1, lo3, hi3):
    """The extremes of the bins, kept as pseudo-angles, into angles (:func:`_psi_to_angle`)."""
    for x in (lo1, hi1, lo3, hi3):
        for i in range(x.shape[0]):
            x[i] = _psi_to_angle(x[i])


@nb.njit(**_JIT)
def _fused_pass(Rs, Ps, Rh, Rtt, buf, n, lo1, hi1, lo3, hi3):
    """Everything :func:`candidate_cost` needs from the samples, in one pass over them.

    Block by block (:data:`_BLOCK` samples, in the L1 cache): θ2, sin/cos θ1 and the
    pseudo-angles of θ1 and θ3 with their cells into ``buf`` (:func:`_block_psi`); the
    u1-weighted sums of the location least squares and Σ θ2 (:func:`_block_sums`); the block's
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
    buf : ndarray, shape (7, ≥ min(N, _BLOCK))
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
    for start in range(0, N, _BLOCK):
        stop = min(start + _BLOCK, N)
        L = stop - start
        _block_psi(Rs, Rh, Rtt, start, stop, p1, t2, p3, s1, c1, f1, f3)
        bs, bc, b0, b1, b2, bh, bt = _block_sums(Rs, Ps, start, stop, t2, s1, c1,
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
    B, G = _b_and_g(ss, sc, g0, g1, g2, Rh)
    return m2, q2 / N, t2lo, t2hi, B, G, h


@nb.njit(**_JIT)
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
    for start in range(0, N, _BLOCK):
        stop = min(start + _BLOCK, N)
        L = stop - start
        _block_psi(Rs, Rh, Rtt, start, stop, p1, buf[1], p3, buf[3], buf[4], f1, f3)
        for k in range(L):
            f1[k] = _psi_half_bin(p1[k])
            f3[k] = _psi_half_bin(p3[k])
        _bin_block(p1, p3, p1, f1, f3, L, n, lo1, hi1, lo3, hi3, np.inf, -np.inf)
    _extremes_to_angles(lo1, hi1, lo3, hi3)


@nb.njit(inline="always", **_JIT)
def _mode_of(counts: np.ndarray) -> float:
    """Centre of the most populated 5° bin (ties to the lowest), like joint.mode_5deg."""
    best = 0
    for i in range(1, _NBINS):
        if counts[i] > counts[best]:
            best = i
    return -_PI + (best + 0.5) * _BIN


@nb.njit(inline="always", **_JIT)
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
    for i in range(2 * _NBINS):
        if lo[i] <= hi[i]:
            if first < 0:
                first = i
            else:
                gap = max(gap, lo[i] - hi[last])
            last = i
    if first < 0:
        return 0.0
    gap = max(gap, lo[first] + _TWO_PI - hi[last])
    return _TWO_PI - gap


@nb.njit(inline="always", **_JIT)
def _mode_range_from_bins(lo: np.ndarray, hi: np.ndarray, m: float) -> float:
    """max − min of the angles after the shift by ``m`` and the wrap to (−π, π], from the
    half-bins: each half-bin lies on one side of the cut at m ± π, so the wrapped shift is
    monotone inside it and its extremes are those of its own extremes (the same floating-point
    operations as a pass over the samples)."""
    a_lo = np.inf
    a_hi = -np.inf
    for i in range(2 * _NBINS):
        if lo[i] <= hi[i]:
            x = _wrap(lo[i] - m)
            y = _wrap(hi[i] - m)
            a_lo = min(a_lo, min(x, y))
            a_hi = max(a_hi, max(x, y))
    return a_hi - a_lo


@nb.njit(**_JIT)
def _least_norm(A: np.ndarray, r: np.ndarray) -> np.ndarray:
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


@nb.njit(inline="always", **_JIT)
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
        return _least_norm(A, r)
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= M[i, j] * x[j]
        x[i] = s / M[i, i]
    return x


@nb.njit(**_JIT)
def _solve_locations(N, S, G, T, B, h, sum_p, sum_pp):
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


@nb.njit(**_JIT_2DOF)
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


@nb.njit(**_JIT)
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
    H = 2 * _NBINS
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
        counts3 = np.empty(_NBINS, dtype=np.int64)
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
    x, sse = _solve_locations(N, sum_R, G, sum_Rtp, B, h, sum_p, sum_pp)
    d = x[3]
    side = h / 3.0 - (B[0] * x[0] + B[1] * x[1] + B[2] * x[2])
    d_phys = d if side >= 0 else -d
    dterm = (d_phys - mu_d) ** 2 / (2.0 * sigma_d * sigma_d)
    sse2 = np.nan
    if two_dof:
        S2, G2, T2 = _two_dof_sums(Rs, P9, C, Rh, Rtt, m2)
        sse2 = _solve_locations(N, S2, G2, T2, B, h, sum_p, sum_pp)[1]
    out = np.empty(15)
    out[0] = ps + rom + dterm
    out[1] = ps
    out[2] = rom
    out[3] = dterm
    out[4] = d_phys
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


@nb.njit(inline="always", **_JIT)
def _pick(res, method, N):
    if method == 0:
        return res[0]
    sse = res[5] if method == 1 else res[7]
    return math.sqrt(max(sse, 0.0) / (3.0 * N))


@nb.njit(inline="always", **_JIT)
def _violation(res, max_range, margin):
    """How far a candidate lies outside the admissible set (radians, 0 inside).

    The sum of the excess of the θ1 and θ3 arcs over ``max_range`` and of the θ2 extremes' excess
    into the ``margin`` next to 0 and π.
    """
    v = max(res[9] - max_range, 0.0) + max(res[10] - max_range, 0.0)
    v += max(margin - res[13], 0.0) + max(res[14] - (_PI - margin), 0.0)
    return v


@nb.njit(inline="always", **_JIT)
def _objective(res, method, N, admissible, max_range, margin):
    """The value a search minimises: the cost inside the admissible set, and outside it
    ``INFEASIBLE`` plus the violation (so every infeasible candidate ranks above every feasible
    one, nearer ones first); without ``admissible``, the cost."""
    if admissible:
        v = _violation(res, max_range, margin)
        if v > 0:
            return INFEASIBLE + v
    return _pick(res, method, N)


# ------------------------------------------------------------------------ Python-side wrappers


def batch_costs(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, axes, sigma2, mu_d, sigma_d, method,
                arc=True) -> np.ndarray:
    """Costs of many candidates in one call (:func:`batch_tilt_costs` of the axes, without a
    constraint).

    Parameters
    ----------
    axes : ndarray, shape (M, 6)
        Rows ``(zh, zt)``: FE axis in the hand TCS, AA axis in the thumb TCS.
    method : int
        A value of :data:`METHOD_CODES`: 0 anatomy cost, 1 3-DOF reconstruction RMS (mm), 2 2-DOF
        reconstruction RMS (mm).
    arc : bool
        Ranges as shortest arcs (True) or mode-centred (False); see :func:`candidate_cost`.
    (others as :func:`candidate_cost`)

    Returns
    -------
    ndarray, shape (M,)
        The cost of each candidate (non-finite costs are returned as they are; no constraint).
    """
    axes = np.ascontiguousarray(axes, dtype=float).reshape(-1, 6)
    # with arc, the admissible branch of the objective with a set that admits everything
    return batch_tilt_costs(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, float(sum_pp), axes, _EYE, _EYE,
                            float(sigma2), float(mu_d), float(sigma_d), int(method),
                            np.empty((7, _BLOCK)), np.zeros(_NBINS, dtype=np.int64), bool(arc),
                            math.inf, -math.inf, np.empty(axes.shape[0]), _NO_FIELDS)


_EYE = np.eye(3)
#: ``fields`` of :func:`batch_tilt_costs` when they are not wanted.
_NO_FIELDS = np.empty((0, 15))


def motion_arrays(motion) -> tuple:
    """The arrays of a :class:`~cmcfit.fitting.motion.RelativeMotion` the kernels take, in order."""
    return (motion.R_soa, motion.p_sum_soa, motion.p_soa, motion.sum_R, motion.sum_p,
            motion.sum_Rtp, float(motion.sum_pp))


def cost_terms(motion, zh: np.ndarray, zt: np.ndarray, weights, *, two_dof: bool = False,
               arc: bool = True) -> dict:
    """Anatomy cost terms and feasibility facts of one candidate by the kernel.

    Keys are :data:`KERNEL_FIELDS` (ranges and θ2 extremes in radians); ``arc`` as in
    :func:`candidate_cost`.
    """
    ensure_compiled()
    axes = np.concatenate([np.asarray(zh, dtype=float), np.asarray(zt, dtype=float)])[None]
    fields = np.empty((1, len(KERNEL_FIELDS)))
    batch_tilt_costs(*motion_arrays(motion), axes, _EYE, _EYE, *weights.kernel,
                     2 if two_dof else 0,
                     np.empty((7, _BLOCK)), np.zeros(_NBINS, dtype=np.int64), bool(arc),
                     math.inf, -math.inf, np.empty(1), fields)
    return dict(zip(KERNEL_FIELDS, (float(v) for v in fields[0])))


def costs_of(motion, axes: np.ndarray, weights, method: str = "anatomy", *,
             arc: bool = True) -> np.ndarray:
    """Costs of candidates ``axes`` (M, 6) = rows (zh, zt), by the kernel; shape (M,).

    No constraint is applied (the cross-validation evaluates one repetition's answer on the
    other); ``arc`` chooses the ranges as in :func:`candidate_cost`.
    """
    ensure_compiled()
    axes = np.ascontiguousarray(axes, dtype=float).reshape(-1, 6)
    if method == "anatomy-robust":  # the trimmed arcs whatever ``arc`` says (docs/robust.md)
        return np.array([robust_cost_terms(motion, a[:3], a[3:], weights)["total"]
                         for a in axes])
    Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp = motion_arrays(motion)
    sigma2, mu_d, sigma_d = weights.kernel
    return batch_costs(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, axes, sigma2, mu_d, sigma_d,
                       METHOD_CODES[method], arc)


@nb.njit(inline="always", **_JIT)
def _tilt_axis(x: float, y: float, R_ref: np.ndarray, out: np.ndarray) -> None:
    """Axis for a tilt (x, y) about ``R_ref`` (see :func:`cmcfit.fitting.search.tilt_to_axis`)."""
    a = math.sqrt(x * x + y * y)
    sinc = math.sin(a) / a if a > 0 else 1.0
    v0 = y * sinc
    v1 = -x * sinc
    v2 = math.cos(a)
    for i in range(3):
        out[i] = R_ref[i, 0] * v0 + R_ref[i, 1] * v1 + R_ref[i, 2] * v2


@nb.njit(inline="always", **_JIT)
def _candidate_axes(tilts, m, R_ref_h, R_ref_t, zh, zt):
    """Write candidate ``m``'s axes into ``zh``, ``zt`` (3,): row ``m`` of ``tilts`` is a tilt
    (xh, yh, xt, yt) about the reference frames, or, in a row of 6, the axes themselves."""
    if tilts.shape[1] == 6:
        for i in range(3):
            zh[i] = tilts[m, i]
            zt[i] = tilts[m, 3 + i]
    else:
        _tilt_axis(tilts[m, 0], tilts[m, 1], R_ref_h, zh)
        _tilt_axis(tilts[m, 2], tilts[m, 3], R_ref_t, zt)


@nb.njit(inline="always", **_JIT)
def tilt_cost(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, tilts, m, R_ref_h, R_ref_t,
              sigma2, mu_d, sigma_d, method, work, counts, admissible, max_range, margin, zh, zt):
    """Search objective and literal cost of candidate ``m`` of ``tilts`` (a tilt (xh, yh, xt,
    yt), or, in a row of 6, the axes (zh, zt) themselves): the values :func:`batch_tilt_costs`
    returns for one candidate (``zh``, ``zt``: (3,) scratch).

    Inlined into :func:`batch_tilt_costs`, which is also what the Nelder–Mead loop below calls
    (one candidate a call), so that the loop runs the instructions of a batch, and the cost
    kernel is compiled into one entry point for every search."""
    N = Rs.shape[1]
    _candidate_axes(tilts, m, R_ref_h, R_ref_t, zh, zt)
    res = candidate_cost(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, zh, zt, sigma2, mu_d,
                         sigma_d, method == 2, work, counts, admissible)
    value = _objective(res, method, N, admissible, max_range, margin)
    return value, (res[8] if method == 0 else _pick(res, method, N)), res


@nb.njit(**_JIT)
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


class TiltObjective:
    """A search objective as a function of the 4-D tilt, with its arrays and scratch space bound
    once.

    Parameters
    ----------
    motion : RelativeMotion
    R_ref_h, R_ref_t : ndarray, shape (3, 3)
        Frames whose third columns are the reference directions.
    weights : Weights
    method : {"anatomy", "recon3", "recon2", "anatomy-robust"}
        ``anatomy-robust`` evaluates :class:`RobustTiltKernel` (no literal problem: the literal
        attributes stay None).
    admissible : Admissible, optional
        The admissible set (:class:`cmcfit.fitting.costs.Admissible`); None or disabled: the
        literal published cost, unconstrained.
    literal : bool
        Minimise the literal cost (mode-centred ranges, no constraint) whatever ``admissible``
        says (what the search of the literal minimum uses).

    Calling it with one tilt (4,) gives a float; :meth:`batch` takes (M, 4). ``n_evals`` counts
    every candidate evaluated; ``best_literal`` is the lowest literal cost seen and
    ``best_literal_tilt`` where (None before any evaluation); ``last_literal`` holds the literal
    costs of the last batch of more than one candidate (a covering).
    """

    def __init__(self, motion, R_ref_h, R_ref_t, weights, method: str = "anatomy",
                 admissible=None, *, literal: bool = False) -> None:
        ensure_compiled()
        self.robust = (RobustTiltKernel(motion, R_ref_h, R_ref_t, weights, admissible)
                       if method == "anatomy-robust" else None)
        if self.robust is not None:
            method = "anatomy"  # the fields below are unused
        self.arrays = motion_arrays(motion)
        self.R_ref_h = np.ascontiguousarray(R_ref_h, dtype=float)
        self.R_ref_t = np.ascontiguousarray(R_ref_t, dtype=float)
        on = bool(admissible is not None and admissible.enabled and not literal)
        self.admissible = on
        max_range = math.radians(admissible.max_range_deg) if on else 0.0
        margin = math.radians(admissible.singularity_margin_deg) if on else 0.0
        self.params = (*weights.kernel, METHOD_CODES[method])
        self.constraint = (on, max_range, margin)
        self.work = np.empty((7, _BLOCK))
        self.counts = np.zeros(_NBINS, dtype=np.int64)
        self.n_evals = 0
        self.best_literal = math.inf
        self.best_literal_tilt: np.ndarray | None = None
        self.last_literal: np.ndarray | None = None

    def batch(self, tilts: np.ndarray) -> np.ndarray:
        tilts = np.ascontiguousarray(tilts, dtype=float).reshape(-1, 4)
        self.n_evals += tilts.shape[0]
        if self.robust is not None:
            return self.robust.batch(tilts)
        lit = np.empty(tilts.shape[0])
        out = batch_tilt_costs(*self.arrays, tilts, self.R_ref_h, self.R_ref_t, *self.params,
                               self.work, self.counts, *self.constraint, lit, _NO_FIELDS)
        if lit.shape[0] > 1:
            self.last_literal = lit
        i = 0 if lit.shape[0] == 1 else int(np.argmin(np.where(np.isfinite(lit), lit, np.inf)))
        if lit[i] < self.best_literal:
            self.best_literal = float(lit[i])
            self.best_literal_tilt = tilts[i].copy()
        return out

    def __call__(self, tilt: np.ndarray) -> float:
        v = float(self.batch(tilt)[0])
        return v if math.isfinite(v) else BAD_COST

    def nelder_mead(self, sim: np.ndarray, *, tol_x: float, tol_f: float, max_evals: int,
                    fixed: np.ndarray | None = None) -> SimplexResult | None:
        """Nelder–Mead from the simplex ``sim`` ((n + 1, n); n = 4, or n = 2 for the AA tilt
        with the FE tilt held at ``fixed``) in one compiled call (:func:`nelder_mead_tilt`):
        the points, the answer, ``n_evals`` and ``best_literal`` of scipy's Nelder–Mead over
        this objective. None for the robust cost (no compiled loop: the caller runs scipy).
        """
        if self.robust is not None:
            return None
        best = np.full(5, np.nan)
        best[0] = self.best_literal
        if self.best_literal_tilt is not None:
            best[1:] = self.best_literal_tilt
        hold = np.zeros(2) if fixed is None else np.ascontiguousarray(fixed, dtype=float)
        x, fun, nfev, status = nelder_mead_tilt(
            *self.arrays, np.ascontiguousarray(sim, dtype=float), hold, self.R_ref_h,
            self.R_ref_t, *self.params, self.work, self.counts, *self.constraint, float(tol_x),
            float(tol_f), int(max_evals), best)
        self.n_evals += int(nfev)
        if best[0] < self.best_literal:
            self.best_literal = float(best[0])
            self.best_literal_tilt = best[1:].copy()
        return SimplexResult(x, float(fun), int(nfev), status == 0)


# ------------------------------------------------------------- the search's Nelder–Mead loop

#: The Nelder–Mead loop's own arithmetic without fastmath: the operations of scipy.optimize's
#: (non-adaptive, unbounded) Nelder–Mead in the same order, so that a compiled polish visits the
#: same points and ends where scipy's would (tests/test_simplex.py compares them bit for bit).
_JIT_EXACT: dict[str, Any] = {"cache": True, "error_model": "numpy", "nogil": True}


class SimplexResult(NamedTuple):
    """The attributes of a ``scipy.optimize`` result that the search reads."""

    x: np.ndarray
    fun: float
    nfev: int
    success: bool


@nb.njit(cache=True)
def _argsort_like_numpy(fsim):
    """``np.argsort(fsim)`` (equal costs in numpy's order, which its sorting network decides)."""
    with nb.objmode(order="intp[:]"):
        order = np.argsort(fsim)
    return order


@nb.njit(inline="always", **_JIT_EXACT)
def _take_rows(sim, fsim, order) -> None:
    """``sim[:] = sim[order]``, ``fsim[:] = fsim[order]`` as loops (an array assigned to a
    slice would compile numba's shape-mismatch message formatting into the loop)."""
    s0 = sim.copy()
    f0 = fsim.copy()
    for i in range(fsim.shape[0]):
        fsim[i] = f0[order[i]]
        for j in range(sim.shape[1]):
            sim[i, j] = s0[order[i], j]


@nb.njit(inline="always", **_JIT_EXACT)
def _sort_simplex(sim, fsim, times) -> None:
    """Sort the vertices by cost, lowest first, as scipy does (``times`` argsorts in a row):
    an insertion sort when the costs are distinct, numpy's own argsort when two are equal."""
    n = fsim.shape[0]
    order = np.arange(n)
    for i in range(1, n):
        j = i
        while j > 0 and fsim[order[j - 1]] > fsim[order[j]]:
            order[j - 1], order[j] = order[j], order[j - 1]
            j -= 1
    distinct = True
    for i in range(1, n):
        if not fsim[order[i - 1]] < fsim[order[i]]:
            distinct = False
    for t in range(times if not distinct else 1):
        if not distinct:
            order = _argsort_like_numpy(fsim)
        _take_rows(sim, fsim, order)


@nb.njit(inline="always", **_JIT_EXACT)
def _simplex_eval(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, x, fixed, R_ref_h, R_ref_t, sigma2,
                  mu_d, sigma_d, method, work, counts, admissible, max_range, margin, tilt, lit,
                  best):
    """What ``TiltObjective.__call__`` gives at ``x`` (the whole tilt, or the AA tilt after the
    FE tilt ``fixed``), non-finite as ``BAD_COST``: :func:`batch_tilt_costs` of one candidate
    (``tilt`` (1, 4) and ``lit`` (1,) scratch); ``best`` = (lowest literal cost, its tilt)
    updated as :meth:`TiltObjective.batch` updates ``best_literal``. Inlined (numba) into the
    loop: the kernel it calls is compiled once, into :func:`batch_tilt_costs`."""
    if x.shape[0] == 4:
        for j in range(4):
            tilt[0, j] = x[j]
    else:
        tilt[0, 0], tilt[0, 1], tilt[0, 2], tilt[0, 3] = fixed[0], fixed[1], x[0], x[1]
    value = batch_tilt_costs(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, tilt, R_ref_h, R_ref_t,
                             sigma2, mu_d, sigma_d, method, work, counts, admissible, max_range,
                             margin, lit, np.empty((0, 15)))[0]
    if lit[0] < best[0]:
        best[0] = lit[0]
        for j in range(4):
            best[1 + j] = tilt[0, j]
    return value if math.isfinite(value) else BAD_COST


@nb.njit(**_JIT_EXACT)
def nelder_mead_tilt(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, sim0, fixed, R_ref_h, R_ref_t,
                     sigma2, mu_d, sigma_d, method, work, counts, admissible, max_range, margin,
                     tol_x, tol_f, max_evals, best):
    """Nelder–Mead over the search objective of :func:`batch_tilt_costs`, in one compiled call.

    The algorithm and its stopping rules are those of ``scipy.optimize.minimize(...,
    method="Nelder-Mead", options={"xatol": tol_x, "fatol": tol_f, "maxiter": max_evals,
    "maxfev": max_evals, "initial_simplex": sim0})`` (reflection 1, expansion 2, contraction
    and shrink 0.5), operation for operation.

    Parameters
    ----------
    sim0 : ndarray, shape (n + 1, n)
        Initial simplex: n = 4 (the whole tilt) or n = 2 (the AA tilt, the FE tilt held at
        ``fixed``).
    fixed : ndarray, shape (2,)
        The FE tilt when n = 2 (unused otherwise).
    best : ndarray, shape (5,)
        In and out: the lowest literal cost seen and its tilt (4,).
    (others as :func:`batch_tilt_costs`)

    Returns
    -------
    x : ndarray, shape (n,)
    fun : float
    nfev : int
    status : int
        0 converged, 1 ``max_evals`` evaluations, 2 ``max_evals`` iterations.
    """
    n = sim0.shape[1]
    sim = sim0.copy()
    fsim = np.full(n + 1, np.inf)
    tilt = np.empty((1, 4))
    lit = np.empty(1)
    xbar = np.empty(n)
    xr = np.empty(n)
    xt = np.empty(n)
    nfev = 0
    for k in range(n + 1):
        if nfev >= max_evals:
            break
        nfev += 1
        fsim[k] = _simplex_eval(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, sim[k], fixed,
                                R_ref_h, R_ref_t, sigma2, mu_d, sigma_d, method, work, counts,
                                admissible, max_range, margin, tilt, lit, best)
    _sort_simplex(sim, fsim, np.int64(2))
    iterations = 1
    while nfev < max_evals and iterations < max_evals:
        dx = 0.0
        df = 0.0
        for i in range(1, n + 1):
            df = max(df, abs(fsim[0] - fsim[i]))
            for j in range(n):
                dx = max(dx, abs(sim[i, j] - sim[0, j]))
        if dx <= tol_x and df <= tol_f:
            break
        for j in range(n):
            xbar[j] = sim[0, j]
        for i in range(1, n):
            for j in range(n):
                xbar[j] = xbar[j] + sim[i, j]
        for j in range(n):
            xbar[j] = xbar[j] / n
            xr[j] = 2.0 * xbar[j] - sim[n, j]
        if nfev >= max_evals:
            break
        nfev += 1
        fxr = _simplex_eval(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, xr, fixed, R_ref_h,
                            R_ref_t, sigma2, mu_d, sigma_d, method, work, counts, admissible,
                            max_range, margin, tilt, lit, best)
        aborted = False
        if fxr < fsim[0]:
            for j in range(n):
                xt[j] = 3.0 * xbar[j] - 2.0 * sim[n, j]
            if nfev >= max_evals:
                aborted = True
            else:
                nfev += 1
                fxe = _simplex_eval(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, xt, fixed,
                                    R_ref_h, R_ref_t, sigma2, mu_d, sigma_d, method, work,
                                    counts, admissible, max_range, margin, tilt, lit, best)
                if fxe < fxr:
                    for j in range(n):
                        sim[n, j] = xt[j]
                    fsim[n] = fxe
                else:
                    for j in range(n):
                        sim[n, j] = xr[j]
                    fsim[n] = fxr
        elif fxr < fsim[n - 1]:
            for j in range(n):
                sim[n, j] = xr[j]
            fsim[n] = fxr
        else:
            outside = fxr < fsim[n]
            for j in range(n):
                if outside:
                    xt[j] = 1.5 * xbar[j] - 0.5 * sim[n, j]
                else:
                    xt[j] = 0.5 * xbar[j] + 0.5 * sim[n, j]
            shrink = False
            if nfev >= max_evals:
                aborted = True
            else:
                nfev += 1
                fxc = _simplex_eval(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, xt, fixed,
                                    R_ref_h, R_ref_t, sigma2, mu_d, sigma_d, method, work,
                                    counts, admissible, max_range, margin, tilt, lit, best)
                if (fxc <= fxr) if outside else (fxc < fsim[n]):
                    for j in range(n):
                        sim[n, j] = xt[j]
                    fsim[n] = fxc
                else:
                    shrink = True
            if shrink:
                for i in range(1, n + 1):
                    for j in range(n):
                        sim[i, j] = sim[0, j] + 0.5 * (sim[i, j] - sim[0, j])
                    if nfev >= max_evals:
                        aborted = True
                        break
                    nfev += 1
                    fsim[i] = _simplex_eval(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, sim[i],
                                            fixed, R_ref_h, R_ref_t, sigma2, mu_d, sigma_d,
                                            method, work, counts, admissible, max_range, margin,
                                            tilt, lit, best)
        if not aborted:
            iterations += 1
        _sort_simplex(sim, fsim, np.int64(1))
    status = 1 if nfev >= max_evals else (2 if iterations >= max_evals else 0)
    return sim[0].copy(), fsim.min(), nfev, status


# ------------------------------------------------------------------ the robust anatomy cost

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


@nb.njit(**_JIT)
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


@nb.njit(inline="always", **_JIT)
def _lerp(a, b, g):
    """numpy's linear interpolation between neighbouring order statistics."""
    d = b - a
    return b - d * (1.0 - g) if g >= 0.5 else a + d * g


@nb.njit(inline="always", **_JIT)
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


@nb.njit(inline="always", **_JIT)
def _quantiles(x, n, q_lo, q_hi, buf):
    """numpy's ``quantile(x[:n], [q_lo, q_hi])`` (method ``linear``)."""
    ks = np.empty(4, dtype=np.int64)
    g_lo, g_hi = _quantile_ranks(n, q_lo, q_hi, ks)
    out = np.empty(4)
    _ranks(x, n, ks, out, buf)
    return _lerp(out[0], out[1], g_lo), _lerp(out[2], out[3], g_hi)


@nb.njit(inline="always", **_JIT)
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


@nb.njit(inline="always", **_JIT)
def _half_bin(a):
    """The 2.5° half-bin of an angle of (−π, π], as :func:`_histograms` bins it."""
    return min(max(int((a + _PI) / _HALF), 0), 2 * _NBINS - 1)


@nb.njit(inline="always", **_JIT)
def _t2_bins(n):
    """How many fine bins of θ2 :func:`_robust_bins` counts for ``n`` samples: a power of two
    near n / 4, from 64 to :data:`_NB2` (more bins than samples would only cost time)."""
    nb = 64
    while nb < _NB2 and 4 * nb < n:
        nb *= 2
    return nb


@nb.njit(inline="always", **_JIT)
def _t2_bin(a, nb):
    """The fine bin of a θ2 of [0, π], of ``nb`` bins."""
    return min(max(int(a * (nb / _PI)), 0), nb - 1)


@nb.njit(inline="always", **_JIT)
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


@nb.njit(**_JIT)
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


@nb.njit(inline="always", **_JIT)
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


@nb.njit(inline="always", **_JIT)
def _mad_bracket(n2, med, kk_lo, kk_hi):
    """A bracket [lo, hi] of the order statistics ``kk_lo`` ≤ ``kk_hi`` of ``|θ2 − med|`` from the
    fine bins of θ2: windows of bins widened about the median's bin until they hold more than
    ``kk_hi`` samples (the upper end: the farthest point of that window) and the widest holding
    at most ``kk_lo`` (the lower end: the nearest point outside it)."""
    nb = n2.shape[0]
    width = _PI / nb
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


@nb.njit(inline="always", **_JIT)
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


@nb.njit(**_JIT)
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
    for i in range(2 * _NBINS):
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
    g = lo[first] + _TWO_PI - hi[last]
    if g > gap:
        gap = g
        start = lo[first]
        i_start = first
    if not gap > _HALF:
        return _trimmed_arc_kernel(t, lo, hi, u, buf, trim, q_hi)
    ks = np.empty(4, dtype=np.int64)
    g_lo, g_hi = _quantile_ranks(N, trim, q_hi, ks)
    out = np.empty(4)
    _binned_ranks(t, bidx, n_h, i_start, ks, out, buf, buf2, np.bool_(True), _mod2pi(start))
    return _lerp(out[2], out[3], g_hi) - _lerp(out[0], out[1], g_lo)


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
            return _least_norm(A, r)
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


@nb.njit(inline="always", **_JIT)
def _ordinary_normal(Rs, Ps, s1, c1, Rh, sum_R, sum_p, sum_Rtp, A, r):
    """The unweighted normal equations of the 13 location unknowns, from the per-trial sums and
    the three u1-weighted ones of the anatomy kernel (:func:`_block_sums` of every sample:
    ``Σ b``, ``Σ b^T Rm``, ``Σ b · Σ_i p̃i``)."""
    N = Rs.shape[1]
    ss, sc, g0, g1, g2, h, _ = _block_sums(Rs, Ps, 0, N, s1, s1, c1, Rh[0, 0], Rh[1, 0],
                                           Rh[2, 0], Rh[0, 1], Rh[1, 1], Rh[2, 1])
    B, G = _b_and_g(ss, sc, g0, g1, g2, Rh)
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


@nb.njit(inline="always", **_JIT)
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


@nb.njit(inline="always", **_JIT)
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


@nb.njit(inline="always", **_JIT)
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


@nb.njit(**_JIT)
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
    H = 2 * _NBINS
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


#: ``fields`` of :func:`batch_robust_tilt_costs` when they are not wanted.
_NO_ROBUST_FIELDS = np.empty((0, 9))


def robust_scratch(n: int) -> tuple:
    """Scratch space of :func:`robust_candidate_cost` for ``n`` samples: work (7, n), buf and
    buf2 (3 n,), u (n,), E (3, n), idx (3 n,) int64, hb (3, n) int16."""
    return (np.empty((7, n)), np.empty(3 * n), np.empty(3 * n), np.empty(n), np.empty((3, n)),
            np.empty(3 * n, dtype=np.int64), np.empty((3, n), dtype=np.int16))


@nb.njit(**_JIT)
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
        _candidate_axes(tilts, m, R_ref_h, R_ref_t, zh, zt)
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


def _robust_params(weights, options) -> tuple:
    from cmcfit.fitting.costs import RobustOptions
    from cmcfit.options import Weights

    weights = weights or Weights()
    o = options or RobustOptions()
    return (*weights.kernel, float(o.trim), float(1 - o.trim), o.scale == "mad",
            float(o.huber_k), int(o.iterations))


def robust_cost_terms(motion, zh: np.ndarray, zt: np.ndarray, weights, options=None) -> dict:
    """Robust anatomy cost terms of one candidate by the kernel; the keys of
    :func:`cmcfit.fitting.costs.robust_terms` (``theta2_min``/``theta2_max``: the trimmed
    quantiles of θ2)."""
    ensure_compiled()
    axes = np.concatenate([_unit(zh), _unit(zt)])[None]
    fields = np.empty((1, len(ROBUST_FIELDS)))
    batch_robust_tilt_costs(*_robust_arrays(motion), axes, _EYE, _EYE,
                            *_robust_params(weights, options), False, 0.0, 0.0,
                            *robust_scratch(motion.n), fields)
    return dict(zip(ROBUST_FIELDS, (float(v) for v in fields[0])))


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
        ensure_compiled()
        self.arrays = _robust_arrays(motion)
        self.R_ref_h = np.ascontiguousarray(R_ref_h, dtype=float)
        self.R_ref_t = np.ascontiguousarray(R_ref_t, dtype=float)
        on = bool(admissible is not None and admissible.enabled)
        self.params = _robust_params(weights, options)
        self.constraint = (on, math.radians(admissible.max_range_deg) if on else 0.0,
                           math.radians(admissible.singularity_margin_deg) if on else 0.0)
        self.scratch = robust_scratch(motion.n)
        self.n_evals = 0
        self.best_literal = math.inf
        self.best_literal_tilt: np.ndarray | None = None
        self.last_literal: np.ndarray | None = None

    def batch(self, tilts: np.ndarray) -> np.ndarray:
        tilts = np.ascontiguousarray(tilts, dtype=float).reshape(-1, 4)
        self.n_evals += tilts.shape[0]
        return batch_robust_tilt_costs(*self.arrays, tilts, self.R_ref_h, self.R_ref_t,
                                       *self.params, *self.constraint, *self.scratch,
                                       _NO_ROBUST_FIELDS)

    def __call__(self, tilt: np.ndarray) -> float:
        return float(self.batch(tilt)[0])


def _tiny_motion():
    from cmcfit.fitting.motion import RelativeMotion

    k = np.arange(60.0)
    a = 0.02 * k
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((60, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    p = np.stack([np.stack([c, s, 0 * k], -1) * (10.0 + i) for i in range(3)], axis=1)
    return RelativeMotion.from_arrays(R, p + np.array([1.0, 2.0, 3.0]))


def _entry_calls() -> dict:
    """Per kernel entry point, a call of it with every specialization the library uses."""
    from cmcfit.fitting.costs import Admissible
    from cmcfit.options import Weights

    m = _tiny_motion()
    sub = m.subsample(30)
    w = Weights()
    eye = np.eye(3)
    tilts = np.array([[0.1, 0.2, 0.3, 0.4], [0.0, 0.0, 0.0, 0.0]])
    axes = np.array([[0.1, 0.2, 0.97, 0.3, -0.1, 0.9]])
    return {
        "batch_tilt_costs": lambda: [
            TiltObjective(mm, eye, eye, w, method, adm, literal=lit).batch(tilts)
            for mm in (m, sub) for method in METHOD_CODES
            for adm in (None, Admissible()) for lit in (False, True)],
        "batch_costs": lambda: [costs_of(m, axes, w, method, arc=arc)
                                for method in METHOD_CODES for arc in (False, True)],
        "cost_terms": lambda: [cost_terms(m, axes[0, :3], axes[0, 3:], w, two_dof=t, arc=a)
                               for t in (False, True) for a in (False, True)],
        "nelder_mead_tilt": lambda: [
            TiltObjective(m, eye, eye, w, "anatomy", Admissible()).nelder_mead(
                sim, tol_x=1e-3, tol_f=1e-3, max_evals=20, fixed=fixed)
            for sim, fixed in ((np.vstack([tilts[0], tilts[0] + 0.1 * np.eye(4)]), None),
                               (np.vstack([tilts[0, 2:], tilts[0, 2:] + 0.1 * np.eye(2)]),
                                tilts[0, :2]))],
        "batch_robust_tilt_costs": lambda: [
            RobustTiltKernel(mm, eye, eye, w, adm).batch(tilts)
            for mm in (m, sub) for adm in (None, Admissible())],
        "robust_cost_terms": lambda: robust_cost_terms(m, axes[0, :3], axes[0, 3:], w),
    }


#: The entry points a second process compiles on a cold cache (:func:`compile_all`): the robust
#: cost shares no compiled code with the anatomy cost's entry points but the small helpers, and
#: takes about as long to compile.
_SECOND_PROCESS = ("batch_robust_tilt_costs", "robust_cost_terms")


#: How many processes a cold compile may use (``1``: this one alone); the second process gets
#: ``1``, so it never starts another.
COMPILE_PROCESSES_ENV = "CMCFIT_COMPILE_PROCESSES"


def compile_entries(names) -> None:
    """Call the named entry points (:func:`_entry_calls`): what the second process of a cold
    :func:`compile_all` runs (it starts no warm-up of its own, nor a process)."""
    kernel_cache._checked = True
    calls = _entry_calls()
    for name in names:
        calls[name]()


def _compile_processes() -> int:
    """``CMCFIT_COMPILE_PROCESSES`` (default 2; not a positive integer: 1)."""
    import os

    value = os.environ.get(COMPILE_PROCESSES_ENV, "2")
    return int(value) if value.isdigit() and int(value) > 0 else 1


def _start_second_process():
    """A process that compiles the :data:`_SECOND_PROCESS` entry points into the same cache, or
    None when this machine has one core, ``CMCFIT_COMPILE_PROCESSES`` is 1 or the process cannot
    be started. Its environment is this one's (cache folder, ``NUMBA_CPU_NAME``), with this
    package first on its path."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    if min(cores, _compile_processes()) < 2:
        return None
    root = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, COMPILE_PROCESSES_ENV: "1", "PYTHONPATH": os.pathsep.join(
        [root, *filter(None, [os.environ.get("PYTHONPATH")])])}
    code = f"from cmcfit.fitting import kernels; kernels.compile_entries({_SECOND_PROCESS!r})"
    try:
        return subprocess.Popen([sys.executable, "-c", code], env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    except OSError:
        return None


def compile_all() -> dict[str, float]:
    """Call every entry point with every specialization the library uses (compiling them, or
    loading them from the cache); seconds per entry point.

    On a cold cache and a machine with two cores or more, the robust cost's entry points are
    compiled by a second process meanwhile (:func:`_start_second_process`) and then loaded here
    from the cache; whatever that process did not leave there (it failed, or could not start)
    is compiled here as usual.
    """
    import logging
    import time

    helper = None if kernel_cache.is_warm() else _start_second_process()
    entries = {}
    calls = _entry_calls()
    order = [n for n in calls if helper is None or n not in _SECOND_PROCESS]
    for name in [*order, *(n for n in calls if n not in order)]:
        t = time.perf_counter()
        if helper is not None and name in _SECOND_PROCESS:
            _, err = helper.communicate()
            if helper.returncode != 0:
                logging.getLogger(__name__).debug(
                    "the second compiling process failed (%s): %s", helper.returncode,
                    err.decode(errors="replace").strip().splitlines()[-1:])
            helper = None
        calls[name]()
        entries[name] = time.perf_counter() - t
    return entries


def ensure_compiled() -> None:
    """The first kernel call of a process compiles everything when the cache is cold, with
    notice (:func:`cmcfit.fitting.kernel_cache.ensure_compiled`)."""
    kernel_cache.ensure_compiled(_warm_up)


def _warm_up() -> None:
    import time

    t0 = time.perf_counter()
    entries = compile_all()
    kernel_cache.mark_warm(time.perf_counter() - t0, entries)
