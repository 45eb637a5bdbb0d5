"""Reliability of the searches: do independent seeds reach the deepest basin of the cost?

Run: ``python benchmarks/bench_search.py`` (``--seeds 20 --repetitions 6`` by default). For each
phantom repetition (4500 samples, default noise), each search runs with every seed; the best cost
known for the repetition is the lowest any run found (either search). Prints, per repetition and
search: the share of runs within 1e-3 of that cost, the worst run's excess cost, the spread of the
axes over the runs (largest angle between a run's FE or AA axis and the best run's, degrees), the
mean number of distinct basins within 1 % of the best, and the mean time per run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _phantoms import phantom_repetitions

from cmcfit.fitting.search import SearchOptions, search_axes


def line_angle_deg(u: np.ndarray, v: np.ndarray) -> float:
    return float(np.degrees(np.arccos(min(1.0, abs(float(u @ v))))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--repetitions", type=int, default=6)
    ap.add_argument("--samples", type=int, default=4500)
    ap.add_argument("--sta-mm", type=float, default=None,
                    help="soft-tissue artifact of the phantom (default: the phantom's)")
    ap.add_argument("--noise-mm", type=float, default=None)
    args = ap.parse_args()
    opts = {k: v for k, v in (("sta_mm", args.sta_mm), ("noise_mm", args.noise_mm))
            if v is not None}
    searches = ("paper", "global")
    totals = {s: [] for s in searches}
    print(f"{'repetition':>10} {'search':>7} {'reach best':>11} {'worst excess':>13} "
          f"{'FE spread°':>11} {'AA spread°':>11} {'basins':>7} {'s/run':>6}")
    for r in range(args.repetitions):
        motion = phantom_repetitions(100 + r, args.samples, reps=1, **opts)[0]
        results = {}
        for s in searches:
            runs = []
            t0 = time.perf_counter()
            for seed in range(args.seeds):
                runs.append(search_axes(motion, options=SearchOptions(kind=s), seed=seed))
            results[s] = (runs, (time.perf_counter() - t0) / args.seeds)
        best = min(run.cost for runs, _ in results.values() for run in runs)
        best_run = min((run for runs, _ in results.values() for run in runs),
                       key=lambda q: q.cost)
        for s in searches:
            runs, per = results[s]
            costs = np.array([q.cost for q in runs])
            hit = float(np.mean(costs <= best + 1e-3))
            totals[s].append(hit)
            fe = max(line_angle_deg(q.zh, best_run.zh) for q in runs)
            aa = max(line_angle_deg(q.zt, best_run.zt) for q in runs)
            basins = np.mean([q.n_basins for q in runs])
            print(f"{r + 1:>10} {s:>7} {hit:>10.0%} {costs.max() - best:>13.2e} {fe:>11.2f} "
                  f"{aa:>11.2f} {basins:>7.1f} {per:>6.2f}")
    print()
    for s in searches:
        v = np.array(totals[s])
        print(f"{s:>7}: share of runs reaching the best known cost: mean {v.mean():.0%}, "
              f"worst repetition {v.min():.0%}")


if __name__ == "__main__":
    main()
