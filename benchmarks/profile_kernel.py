"""Where the time of one anatomy evaluation goes: the stages of ``candidate_cost``, now and in the
previous kernel (``benchmarks/_kernels_before.py``), in one process.

Run: ``python benchmarks/profile_kernel.py [--rounds 25]``. One thread, the 4500-sample phantom
repetition of ``bench_kernels.py`` (4395 samples kept) and 200 random candidates. Each stage is a
compiled loop over the candidates calling that stage alone, its inputs computed beforehand; the
stages are timed in interleaved rounds, CPU time of this thread, and the minimum and median over
the rounds are printed in µs per evaluation. The stages do not add up exactly to the whole
evaluation (caches, the frames, the small arrays, the 4 × 4 solve).
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import sys
import time
from pathlib import Path

import numba as nb
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _kernels_before as before
from _phantoms import phantom_repetitions

from cmcfit.fitting import kernels as now
from cmcfit.fitting.search import tilt_to_axis

_FLAGS = {"fastmath": {"reassoc", "contract", "nsz"}, "error_model": "numpy"}
_SIGMA2, _MU_D, _SIGMA_D = np.radians(5.0), 4.0, 2.0


@nb.njit(**_FLAGS)
def _coefficients(frame_from_z, zh, zt):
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
    return C, Rh


def _stages(k):
    """Compiled stage loops for kernel module ``k`` (each runs ``reps`` evaluations)."""

    @nb.njit(**_FLAGS)
    def whole(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, zhs, zts, work, reps):
        counts = np.zeros(72, dtype=np.int64)
        acc = 0.0
        for r in range(reps):
            i = r % zhs.shape[0]
            res = k.candidate_cost(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, zhs[i], zts[i],
                                   _SIGMA2, _MU_D, _SIGMA_D, False, work, counts, True)
            acc += res[0]
        return acc

    @nb.njit(**_FLAGS)
    def angles(Rs, Cs, work, reps):
        for r in range(reps):
            k._angles(Rs, Cs[r % Cs.shape[0]], work[0], work[1], work[2], work[3], work[4])

    return whole, angles


@nb.njit(**_FLAGS)
def _theta2_before(t2, reps):
    """mean, extremes and variance of θ2: three passes."""
    N = t2.shape[0]
    acc = 0.0
    for _ in range(reps):
        m2 = 0.0
        for k in range(N):
            m2 += t2[k]
        m2 /= N
        lo = np.inf
        hi = -np.inf
        for k in range(N):
            lo = min(lo, t2[k])
            hi = max(hi, t2[k])
        v2 = 0.0
        for k in range(N):
            e = t2[k] - m2
            v2 += e * e
        acc += v2 + lo + hi
    return acc


@nb.njit(**_FLAGS)
def _theta2_now(t2, reps):
    """mean and variance of θ2: two passes (the extremes come with the bins)."""
    N = t2.shape[0]
    acc = 0.0
    for _ in range(reps):
        m2 = 0.0
        for k in range(N):
            m2 += t2[k]
        m2 /= N
        v2 = 0.0
        for k in range(N):
            e = t2[k] - m2
            v2 += e * e
        acc += v2
    return acc


@nb.njit(**_FLAGS)
def _bins_before(t1, t3, t2, reps):
    counts = np.empty(72, dtype=np.int64)
    lo = np.empty(144)
    hi = np.empty(144)
    acc = 0.0
    for _ in range(reps):
        before._histogram(t1, counts, lo, hi)
        acc += lo[0]
        before._histogram(t3, counts, lo, hi)
        acc += lo[0]
    return acc


@nb.njit(**_FLAGS)
def _bins_now(t1, t3, t2, reps):
    counts1 = np.empty(72, dtype=np.int64)
    counts3 = np.empty(72, dtype=np.int64)
    b = np.empty((4, 144))
    acc = 0.0
    for _ in range(reps):
        lo2, _hi2 = now._bins(t1, t3, t2, counts1, b[0], b[1], counts3, b[2], b[3])
        acc += lo2
    return acc


@nb.njit(**_FLAGS)
def _sums_before(Rs, Ps, s1, c1, Rh, reps):
    """One pass of 8 sums and nine of 2 (the previous candidate_cost's loops)."""
    N = Rs.shape[1]
    acc = 0.0
    Ms = np.zeros(9)
    Mc = np.zeros(9)
    for _ in range(reps):
        ss = sc = hs0 = hs1 = hs2 = hc0 = hc1 = hc2 = 0.0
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
        acc += ss + sc + hs0 + hs1 + hs2 + hc0 + hc1 + hc2 + Ms[0] + Mc[8]
    return acc


@nb.njit(**_FLAGS)
def _sums_now(Rs, Ps, s1, c1, Rh, reps):
    acc = 0.0
    for _ in range(reps):
        B, G, h = now._location_sums(Rs, Ps, s1, c1, Rh)
        acc += B[0] + G[0] + h
    return acc


def _time(f, args, reps):
    t = time.thread_time()
    f(*args, reps)
    return (time.thread_time() - t) / reps * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=25)
    ap.add_argument("--reps", type=int, default=100, help="evaluations per stage and round")
    args = ap.parse_args()
    m = phantom_repetitions(11, 4500)[0]
    Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp = now.motion_arrays(m)
    rng = np.random.default_rng(0)
    tilts = rng.uniform(-1.5, 1.5, (200, 4))
    zhs = np.array([tilt_to_axis(t[:2], np.eye(3)) for t in tilts])
    zts = np.array([tilt_to_axis(t[2:], np.eye(3)) for t in tilts])
    pairs = [_coefficients(now.frame_from_z, zh, zt) for zh, zt in zip(zhs, zts)]
    Cs = np.stack([p[0] for p in pairs])
    work = np.empty((5, m.n))
    now._angles(Rs, Cs[0], *work)
    t1, t2, t3, s1, c1 = (w.copy() for w in work)
    Rh = pairs[0][1]
    whole = {"before": _stages(before)[0], "now": _stages(now)[0]}
    angles = {"before": _stages(before)[1], "now": _stages(now)[1]}
    table = {
        "candidate_cost (whole)": {v: (whole[v], (Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, zhs,
                                                  zts, work)) for v in whole},
        "angles (_angles)": {v: (angles[v], (Rs, Cs, work)) for v in angles},
        "theta2 passes": {"before": (_theta2_before, (t2,)), "now": (_theta2_now, (t2,))},
        "bins of theta1, theta3": {"before": (_bins_before, (t1, t3, t2)),
                                   "now": (_bins_now, (t1, t3, t2))},
        "u1-weighted sums": {"before": (_sums_before, (Rs, Ps, s1, c1, Rh)),
                             "now": (_sums_now, (Rs, Ps, s1, c1, Rh))},
    }
    for row in table.values():
        for f, a in row.values():
            f(*a, 2)
    times = {(name, v): [] for name, row in table.items() for v in row}
    for _ in range(args.rounds):
        for name, row in table.items():
            for v, (f, a) in row.items():
                times[name, v].append(_time(f, a, args.reps))
    print(f"µs per evaluation, {m.n} samples, {args.rounds} interleaved rounds of {args.reps} "
          f"(thread CPU time): min / median")
    print(f"{'stage':26s} {'before':>17s} {'now':>17s}")
    for name in table:
        b, n = times[name, "before"], times[name, "now"]
        print(f"{name:26s} {min(b):7.1f} / {np.median(b):7.1f} {min(n):7.1f} / {np.median(n):7.1f}")
    note = ("theta2 extremes: in their own pass before, in the bins' pass now; "
            "before's angles: three divisions per arctangent, now two")
    print(note)


if __name__ == "__main__":
    main()
