"""Where the time of one anatomy evaluation goes: the stages of ``candidate_cost`` now, and the
whole evaluation of another revision's kernel, in one process.

Run: ``python benchmarks/profile_kernel.py [--before 7d21abc] [--rounds 25]``. One thread, the
4500-sample phantom repetition of ``bench_kernels.py`` (4395 samples kept) and 200 random
candidates. Each stage is a compiled loop over the candidates calling that stage alone, its inputs
computed beforehand; the stages are timed in interleaved rounds, CPU time of this thread, and the
minimum and median over the rounds are printed in µs per evaluation. Now the samples are walked
once, block by block (``kernels.anatomy._fused_pass``): the stages are its loops, each over every block
(θ2 and the pseudo-angles of θ1 and θ3, the location sums and Σ θ2, the squared deviations of θ2,
the cells), and the extremes' conversion to angles; they do not add up exactly to the whole
evaluation (caches, the frames, the small arrays, the 4 × 4 solve, and the second pass of the
candidates with an arc above 175°). The revision ``--before`` is imported by ``benchmarks/_revision.py``.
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

import _revision
from _phantoms import phantom_repetitions

from cmcfit.fitting import kernels as now
from cmcfit.fitting.kernels import _common, anatomy
from cmcfit.fitting.search import tilt_to_axis

_FLAGS = {"fastmath": {"reassoc", "contract", "nsz"}, "error_model": "numpy"}
_SIGMA2, _MU_D, _SIGMA_D = np.radians(5.0), 4.0, 2.0
_B = _common.BLOCK


def _whole(k, work_shape):
    """A compiled loop of ``k.candidate_cost`` over the candidates (``reps`` evaluations)."""

    @nb.njit(**_FLAGS)
    def whole(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, zhs, zts, reps):
        work = np.empty(work_shape)
        counts = np.zeros(72, dtype=np.int64)
        acc = 0.0
        for r in range(reps):
            i = r % zhs.shape[0]
            res = k.candidate_cost(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, zhs[i], zts[i],
                                   _SIGMA2, _MU_D, _SIGMA_D, False, work, counts, True)
            acc += res[0]
        return acc

    return whole


@nb.njit(**_FLAGS)
def _angles_now(Rs, Rhs, Rtts, buf, reps):
    N = Rs.shape[1]
    for r in range(reps):
        i = r % Rhs.shape[0]
        for start in range(0, N, _B):
            anatomy._block_psi(Rs, Rhs[i], Rtts[i], start, min(start + _B, N), buf[0], buf[1],
                           buf[2], buf[3], buf[4], buf[5], buf[6])
    return 0.0


@nb.njit(**_FLAGS)
def _sums_now(Rs, Ps, Rh, buf, reps):
    N = Rs.shape[1]
    acc = 0.0
    for _ in range(reps):
        for start in range(0, N, _B):
            x = _common.block_sums(Rs, Ps, start, min(start + _B, N), buf[1], buf[3], buf[4],
                                Rh[0, 0], Rh[1, 0], Rh[2, 0], Rh[0, 1], Rh[1, 1], Rh[2, 1])
            acc += x[2] + x[5]
    return acc


@nb.njit(**_FLAGS)
def _theta2_now(Rs, buf, reps):
    N = Rs.shape[1]
    acc = 0.0
    for _ in range(reps):
        for start in range(0, N, _B):
            acc += anatomy._sq_dev(buf[1], min(_B, N - start), 1.5)
    return acc


@nb.njit(**_FLAGS)
def _bins_now(Rs, buf, reps):
    N = Rs.shape[1]
    n = np.zeros(288, dtype=np.int64)
    b = np.empty((4, 144))
    acc = 0.0
    for _ in range(reps):
        for start in range(0, N, _B):
            lo, _hi = anatomy._bin_block(buf[0], buf[2], buf[1], buf[5], buf[6], min(_B, N - start),
                                     n, b[0], b[1], b[2], b[3], np.inf, -np.inf)
            acc += lo
    return acc


@nb.njit(**_FLAGS)
def _extremes_now(Rs, buf, reps):
    b = np.empty((4, 144))
    acc = 0.0
    for _ in range(reps):
        b[:] = 2.5
        anatomy._extremes_to_angles(b[0], b[1], b[2], b[3])
        acc += b[0, 0]
    return acc


def _time(f, args, reps):
    t = time.thread_time()
    f(*args, reps)
    return (time.thread_time() - t) / reps * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default="7d21abc", help="git revision of the kernels compared")
    ap.add_argument("--rounds", type=int, default=25)
    ap.add_argument("--reps", type=int, default=100, help="evaluations per stage and round")
    args = ap.parse_args()
    before = _revision.load_kernels(args.before)
    m = phantom_repetitions(11, 4500)[0]
    arrays = now.motion_arrays(m)
    Rs, Ps = arrays[0], arrays[1]
    rng = np.random.default_rng(0)
    tilts = rng.uniform(-1.5, 1.5, (200, 4))
    zhs = np.array([tilt_to_axis(t[:2], np.eye(3)) for t in tilts])
    zts = np.array([tilt_to_axis(t[2:], np.eye(3)) for t in tilts])
    Rhs = np.stack([now.frame_from_z(z) for z in zhs])
    Rtts = np.stack([now.frame_from_z(z) for z in zts])
    buf = np.empty((7, _B))
    anatomy._block_psi(Rs, Rhs[0], Rtts[0], 0, _B, *buf)
    table = {
        "candidate_cost, before": (_whole(before, (5, m.n)), (*arrays, zhs, zts)),
        "candidate_cost, now": (_whole(now, (7, _B)), (*arrays, zhs, zts)),
        "now: θ2, pseudo-angles": (_angles_now, (Rs, Rhs, Rtts, buf)),
        "now: sums, Σ θ2": (_sums_now, (Rs, Ps, Rhs[0], buf)),
        "now: θ2 deviations": (_theta2_now, (Rs, buf)),
        "now: half-bins": (_bins_now, (Rs, buf)),
        "now: extremes to angles": (_extremes_now, (Rs, buf)),
    }
    for f, a in table.values():
        f(*a, 2)
    times: dict[str, list[float]] = {name: [] for name in table}
    for _ in range(args.rounds):
        for name, (f, a) in table.items():
            times[name].append(_time(f, a, args.reps))
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"µs per evaluation, {m.n} samples, {args.rounds} interleaved rounds of {args.reps} "
          f"(thread CPU time), load {load}: min / median")
    for name, t in times.items():
        print(f"{name:26s} {min(t):7.1f} / {np.median(t):7.1f}")


if __name__ == "__main__":
    main()
