"""The search with the compiled Nelder–Mead loop against the same search with scipy's loop.

Run: ``python benchmarks/bench_simplex.py [--seeds 5] [--samples 4500]``. One thread, one
process, the two loops interleaved seed by seed. For each compiled method and both searches
(``global``, ``paper``) it prints the median search time per repetition with either loop, the
ratio, the evaluations per search, and whether the two searches agree bit for bit (answer, cost,
every restart's cost, evaluation count, literal minimum) — they must.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _phantoms import phantom_repetitions

from cmcfit.fitting import kernels
from cmcfit.fitting.search import search_axes
from cmcfit.options import SearchOptions

_COMPILED = kernels.TiltObjective.nelder_mead


def _search(m, method: str, kind: str, seed: int, compiled: bool):
    kernels.TiltObjective.nelder_mead = _COMPILED if compiled else None
    try:
        t = time.perf_counter()
        r = search_axes(m, method=method, seed=seed, options=SearchOptions(kind=kind))
        return time.perf_counter() - t, r
    finally:
        kernels.TiltObjective.nelder_mead = _COMPILED


def _same(a, b) -> bool:
    lit = (a.literal is None and b.literal is None) or (
        a.literal is not None and b.literal is not None and a.literal.cost == b.literal.cost)
    return bool(a.cost == b.cost and np.array_equal(a.zh, b.zh) and np.array_equal(a.zt, b.zt)
                and a.n_evals == b.n_evals and lit
                and [r.cost for r in a.restarts] == [r.cost for r in b.restarts])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--samples", type=int, default=4500)
    args = ap.parse_args()
    m = phantom_repetitions(11, args.samples)[0]
    _search(m, "anatomy", "global", 0, True)  # load the kernels
    _search(m, "anatomy", "global", 0, False)
    print(f"search per repetition on {m.n} samples, median of {args.seeds} seeds, the two loops "
          f"interleaved:")
    for method in ("anatomy", "recon3", "recon2"):
        for kind in ("global", "paper"):
            fast, slow, evals, same = [], [], [], True
            for seed in range(args.seeds):
                ts, rs = _search(m, method, kind, seed, False)
                tf, rf = _search(m, method, kind, seed, True)
                slow.append(ts)
                fast.append(tf)
                evals.append(rf.n_evals)
                same = same and _same(rf, rs)
            f, s = statistics.median(fast), statistics.median(slow)
            print(f"  {method:8s} {kind:6s}: compiled loop {f:.3f} s, scipy loop {s:.3f} s "
                  f"({f / s:.2f}x); {statistics.median(evals):.0f} evaluations "
                  f"({f / statistics.median(evals) * 1e6:.0f} µs each with the loop); "
                  f"{'identical' if same else 'DIFFERENT'} answers")


if __name__ == "__main__":
    main()
