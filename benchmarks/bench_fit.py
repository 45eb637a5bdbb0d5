"""Speed of one cost evaluation, of one search, and of one hand, on phantom repetitions.

Run: ``python benchmarks/bench_fit.py`` (``--quick`` for fewer repeats). Prints, for N = 1000,
4500 and 20000 samples: µs per anatomy-cost evaluation for the straightforward implementation
(numpy angles and a dense 9N × 13 least squares in every evaluation) and for the compiled kernel
(median of many), their ratio measured in the same run; seconds per fit of one repetition for each
search; seconds per hand (two repetitions, cross-validation, final model); and how time grows with
N. It also reports the kernels' first-call compile time (fresh cache) and their load time from the
on-disk cache, each in a new interpreter. BLAS is kept to one thread (the targets are per core).
"""

from __future__ import annotations

import os

# The targets are for one core: keep BLAS (used by the straightforward implementation's dense
# least squares) single-threaded too, before numpy is imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import subprocess
import sys
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _phantoms import phantom_repetitions

from cmcfit.fitting import kernels
from cmcfit.fitting.costs import _terms
from cmcfit.fitting.fit import fit_hand
from cmcfit.fitting.locate import locate_dense
from cmcfit.fitting.search import SearchOptions, search_axes
from cmcfit.joint import joint_angles
from cmcfit.options import Weights

SIZES = (1000, 4500, 20000)


def straightforward_cost(motion, zh, zt, w) -> float:
    """The cost as a direct port computes it: numpy angles, dense 9N × 13 least squares."""
    theta, R_h, _ = joint_angles(motion.R, zh, zt)
    loc = locate_dense(motion, R_h, theta[:, 0])
    return _terms(theta, loc, w)["total"]


def median_time(f, repeats: int) -> float:
    f()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def compile_times() -> tuple[float, float]:
    """Seconds for the first kernel call in a new interpreter: fresh cache, then warm cache."""
    code = ("import time, numpy as np; t=time.perf_counter();"
            "from cmcfit.fitting import kernels; from cmcfit.options import Weights;"
            "from cmcfit.fitting.motion import RelativeMotion;"
            "from scipy.spatial.transform import Rotation;"
            "m=RelativeMotion.from_arrays(Rotation.random(50,random_state=0).as_matrix(),"
            "np.ones((50,3,3)));"
            "kernels.TiltObjective(m,np.eye(3),np.eye(3),Weights())(np.zeros(4));"
            "kernels.costs_of(m,np.ones((1,6)),Weights());"
            "print(time.perf_counter()-t)")
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for _ in range(2):
            r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                               text=True, check=True)
            out.append(float(r.stdout.strip().splitlines()[-1]))
    return out[0], out[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    args = ap.parse_args()
    w = Weights()
    cold, warm = compile_times()
    print(f"kernel first call in a new interpreter: {cold:.2f} s with an empty cache, "
          f"{warm:.2f} s from the cache")
    print()
    header = (f"{'N':>6} {'straight µs':>12} {'kernel µs':>10} {'ratio':>7} {'paper s/rep':>12}"
              f" {'global s/rep':>13} {'global s/hand':>14} {'paper s/hand':>13}")
    print(header)
    print("-" * len(header))
    rows = []
    for n in SIZES:
        reps = phantom_repetitions(11, n)
        m = reps[0]
        rng = np.random.default_rng(0)
        axes = rng.normal(size=(64, 6))
        axes[:, :3] /= np.linalg.norm(axes[:, :3], axis=1, keepdims=True)
        axes[:, 3:] /= np.linalg.norm(axes[:, 3:], axis=1, keepdims=True)
        f = kernels.TiltObjective(m, np.eye(3), np.eye(3), w)
        tilts = rng.uniform(-1.5, 1.5, (64, 4))
        cycle = iter(range(10**9))

        def kernel_eval(f=f, tilts=tilts, cycle=cycle):
            return f(tilts[next(cycle) % 64])

        def straight_eval(m=m, axes=axes, cycle=cycle):
            return straightforward_cost(m, *np.split(axes[next(cycle) % 64], 2), w)

        k_us = 1e6 * median_time(kernel_eval, 50 if args.quick else 400)
        s_rep = 3 if args.quick else (15 if n <= 4500 else 5)
        s_us = 1e6 * median_time(straight_eval, s_rep)
        fit_rep = 1 if args.quick else 3
        paper_opts = SearchOptions(kind="paper")
        paper = median_time(partial(search_axes, m, options=paper_opts, seed=1), fit_rep)
        glob = median_time(partial(search_axes, m, seed=1), fit_rep)
        hand = median_time(partial(fit_hand, reps, search="global", seed=1), fit_rep)
        hand_p = median_time(partial(fit_hand, reps, search="paper", seed=1), fit_rep)
        rows.append((n, s_us, k_us, paper, glob, hand))
        print(f"{m.n:>6} {s_us:>12.0f} {k_us:>10.1f} {s_us / k_us:>6.0f}x {paper:>12.3f}"
              f" {glob:>13.3f} {hand:>14.3f} {hand_p:>13.3f}")
    print()
    (n0, _, k0, p0, g0, h0), (n1, _, k1, p1, g1, h1) = rows[1], rows[2]
    growth = np.log(n1 / n0)
    print("growth from N = 4500 to 20000 (exponent b in time ∝ N^b):")
    print(f"  kernel evaluation b = {np.log(k1 / k0) / growth:.2f}; paper search "
          f"b = {np.log(p1 / p0) / growth:.2f}; global search b = {np.log(g1 / g0) / growth:.2f};"
          f" hand b = {np.log(h1 / h0) / growth:.2f}")
    print("(the global search evaluates its covering on a fixed-size subsample, so only its "
          "polish grows with N)")


if __name__ == "__main__":
    main()
