"""Exactness of the two-stage estimator's stage 2: does every seed reach the AA-axis minimum?

Run: ``python benchmarks/bench_stage2.py`` (``--hands 8 --seeds 10``; ``--grid`` and
``--polish`` set the dense reference). For each phantom set — cmcfit's phantom at the benchmark
sets of benchmarks/_phantoms.py (``default``, ``moderate``, ``hard``) and the independent
generator of tests/phantom_b.py at the validation levels ``default``, ``moderate`` and ``hard``
(``b-default`` ...) — and each hand (two repetitions of 4500 samples), stage 1 (the anatomy
search on both repetitions) runs once; then stage 2 runs once per seed at its FE axis, and a dense
*reference search* — an exhaustive covering of the AA hemisphere on all samples (``--grid``
directions, default 6000, about 1.8° apart), then Nelder–Mead polishes of its ``--polish`` best
distinct cells (default 24) with tight tolerances — gives the best cost known (the lowest of the
reference and every run). A run *reaches* the minimum when its 2-DOF RMS is at most 0.1 % above
it.

Prints per hand: minimum (mm), share of runs within 0.1 %, worst run's excess, the angle between
the worst run's AA axis and the reference's, time per stage-2 run and of the reference; then per
set and overall: share of runs within 0.1 % (the task asks for at least 99 %), and time per run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT.parent / "tests"))

from _phantoms import PHANTOM_SETS, phantom_repetitions

from cmcfit.fitting.costs import Admissible
from cmcfit.fitting.hybrid import _FixedFE, search_aa_axis
from cmcfit.fitting.kernels import TiltObjective
from cmcfit.fitting.motion import concatenate
from cmcfit.fitting.search import (
    _distinct,
    axis_to_tilt,
    hemisphere_tilts,
    polish_tilt,
    search_axes,
    tilt_to_axis,
)
from cmcfit.joint import rotation_with_z
from cmcfit.options import Weights
from cmcfit.presets import DEFAULT
from cmcfit.stats import line_angle_deg

REL = 1e-3


def reference_aa(motion, zh, grid: int, polish: int, seed: int = 12345):
    """Dense covering of the AA hemisphere on all samples, then ``polish`` polishes."""
    t0 = time.perf_counter()
    R_h = rotation_with_z(DEFAULT.fe_hand)
    R_t = rotation_with_z(DEFAULT.aa_thumb)
    f = _FixedFE(TiltObjective(motion, R_h, R_t, Weights(), "recon2", Admissible()),
                 axis_to_tilt(zh, R_h))
    tt = hemisphere_tilts(grid, np.random.default_rng(seed))
    costs = f.batch(tt)
    spacing = float(np.sqrt(2 * np.pi / grid))
    cells = _distinct(f.full(tt), costs, R_h, R_t, polish, 1.5 * spacing)
    runs = [polish_tilt(f, tt[i], 2 * spacing, tol_x=1e-8, tol_f=1e-11, max_evals=4000)
            for i in cells]
    best = min(runs, key=lambda r: r.cost)
    return best.cost, tilt_to_axis(best.tilt, R_t), time.perf_counter() - t0


def hands_of(name: str, n_hands: int, samples: int):
    if name.startswith("b-"):
        from dataclasses import replace

        from phantom_b import LEVELS_B, random_case, trials_of

        from cmcfit.api import prepare

        opt = replace(LEVELS_B[name[2:]], n_samples=samples)
        for h in range(n_hands):
            case = random_case(np.random.default_rng(np.random.SeedSequence([7, h])), opt)
            yield [prepare(t).motion for t in trials_of(case, f"{name}-{h}")]
    else:
        for h in range(n_hands):
            yield phantom_repetitions(100 + h, samples, reps=2, **PHANTOM_SETS[name])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", nargs="+",
                    default=["default", "moderate", "hard", "b-default", "b-moderate", "b-hard"])
    ap.add_argument("--hands", type=int, default=8)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--samples", type=int, default=4500)
    ap.add_argument("--grid", type=int, default=6000)
    ap.add_argument("--polish", type=int, default=24)
    args = ap.parse_args()
    print(f"{'set':>10} {'hand':>4} {'min mm':>8} {'reach':>6} {'worst exc.':>10} "
          f"{'worst °':>7} {'s/run':>6} {'ref s':>6}")
    all_hits, all_t = [], []
    for name in args.sets:
        hits_set, t_set = [], []
        for h, motions in enumerate(hands_of(name, args.hands, args.samples)):
            joined = concatenate(motions)
            s1 = search_axes(joined, seed=h)
            runs = [search_aa_axis(joined, s1.zh, seed=s) for s in range(args.seeds)]
            ref_cost, ref_zt, ref_s = reference_aa(joined, s1.zh, args.grid, args.polish)
            best = min([ref_cost] + [r.cost for r in runs])
            hits = np.array([r.cost <= best * (1 + REL) for r in runs])
            worst = max(runs, key=lambda r: r.cost)
            t = [r.elapsed_s for r in runs]
            hits_set.append(hits)
            t_set += t
            print(f"{name:>10} {h:>4} {best:>8.4f} {hits.mean():>6.0%} "
                  f"{worst.cost - best:>10.2e} {line_angle_deg(worst.zt, ref_zt):>7.2f} "
                  f"{np.mean(t):>6.2f} {ref_s:>6.1f}", flush=True)
        hs = np.concatenate(hits_set)
        print(f"{name:>10}: runs within 0.1 % of the minimum {hs.mean():.1%} "
              f"({int(hs.sum())}/{hs.size}); stage 2 {np.mean(t_set):.2f} s per run", flush=True)
        all_hits.append(hs)
        all_t += t_set
    hs = np.concatenate(all_hits)
    print(f"\nall: runs within 0.1 % of the minimum {hs.mean():.1%} ({int(hs.sum())}/{hs.size}); "
          f"stage 2 {np.mean(all_t):.2f} s per run (max {np.max(all_t):.2f} s)")


if __name__ == "__main__":
    main()
