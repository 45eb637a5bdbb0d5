"""The bootstrap of one fit: warm against cold starts, time for N = 200, and calibration.

Calibration (docs/validation.md): on phantom hands at two artifact levels, each repetition is
fitted alone and bootstrapped; the other repetition's axis (an independent draw of the same hand)
should fall inside the 95 % cone about as often as 95 % of the time if the cone described the
repetition-to-repetition spread; the cone is also held against the true error of the estimate.
Every fit is the published anatomy cost's (``method="anatomy"``), as in docs/validation.md's
tables.

    python benchmarks/bench_bootstrap.py [--hands 4] [--n 60] [--time-n 200] [--iid]
    python benchmarks/bench_bootstrap.py --only-timing --method hybrid --time-n 40
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from cmcfit.api import prepare
from cmcfit.fitting.fit import fit_hand
from cmcfit.io import MarkerMap
from cmcfit.simulate import PhantomOptions, marker_map_for, random_hand, simulate_repetition
from cmcfit.uncertainty import bootstrap

LEVELS = {"default": {"sta_mm": 0.5, "noise_mm": 0.2}, "hard": {"sta_mm": 1.5, "noise_mm": 0.5}}
MM = MarkerMap(labels=marker_map_for("right"))


def angle(a, b) -> float:
    return float(np.degrees(np.arccos(min(1.0, abs(np.dot(a, b)) / np.linalg.norm(a)
                                          / np.linalg.norm(b)))))


def hand(seed: int, n_samples: int = 4500, **level):
    rng = np.random.default_rng(seed)
    h = random_hand(rng)
    opts = PhantomOptions(n_samples=n_samples, **level)
    motions = [prepare(simulate_repetition(h, rng, opts, source=f"h{seed}r{r}")[0],
                       marker_map=MM).motion for r in range(2)]
    return h, motions


def warm_vs_cold(n: int, workers: int) -> None:
    _, motions = hand(100)
    fit = fit_hand(motions, seed=0, method="anatomy")
    t0 = time.perf_counter()
    warm = bootstrap(fit, motions, n=n, block_samples=[100, 100], seed=1, workers=workers)
    tw = time.perf_counter() - t0
    t0 = time.perf_counter()
    cold = bootstrap(fit, motions, n=n, block_samples=[100, 100], seed=1, workers=workers,
                     start="cold")
    tc = time.perf_counter() - t0
    assert warm.fe_axes is not None and cold.fe_axes is not None
    assert warm.aa_axes is not None and cold.aa_axes is not None
    d = np.array([max(angle(a, b), angle(c, e)) for a, b, c, e in
                  zip(warm.fe_axes, cold.fe_axes, warm.aa_axes, cold.aa_axes)])
    print(f"warm vs cold start, {n} replicates of one hand (2 x 4500 samples, "
          f"{workers} workers):")
    print(f"  same answer (both axes within 0.1 deg): {np.mean(d < 0.1) * 100:.0f} %; "
          f"largest difference {d.max():.2f} deg; median {np.median(d):.3g} deg")
    print(f"  cones warm FE {warm.fe.half_angle_deg:.2f} / AA {warm.aa.half_angle_deg:.2f} deg, "
          f"cold FE {cold.fe.half_angle_deg:.2f} / AA {cold.aa.half_angle_deg:.2f} deg; "
          f"other basin warm {warm.other_basin:.2f}, cold {cold.other_basin:.2f}")
    print(f"  time warm {tw:.1f} s, cold {tc:.1f} s")


def timing(n: int, workers: int, method: str = "anatomy") -> None:
    _, motions = hand(101)
    fit = fit_hand(motions, seed=0, method=method)
    c0 = os.times()
    u = bootstrap(fit, motions, n=n, block_samples=[100, 100], seed=2, workers=workers)
    c1 = os.times()
    cpu = (c1.user + c1.system + c1.children_user + c1.children_system
           - c0.user - c0.system - c0.children_user - c0.children_system)
    print(f"time for N = {n} on one hand ({method}, 2 x 4500 samples, {workers} workers): "
          f"{u.elapsed_s:.1f} s wall, {cpu:.1f} s CPU")
    # the replicates' axes, to hold one version's against another's
    print(f"  cones FE {u.fe.half_angle_deg:.6f} / AA {u.aa.half_angle_deg:.6f} deg, "
          f"mean AA axis {np.round(np.mean(u.aa_axes, axis=0), 9).tolist()}")


def calibration(hands: int, n: int, workers: int, block: int) -> None:
    print(f"calibration: {hands} hands per level, each repetition fitted alone, {n} "
          f"replicates, blocks of {block} samples ({block / 100:g} s at 100 Hz)")
    print(f"  {'level':<8} {'axis':<3} {'other rep in cone':>17} {'truth in cone':>13} "
          f"{'cone mean':>9} {'true err mean':>13} {'rep-rep mean':>12} {'other basin':>11}")
    for name, level in LEVELS.items():
        rows: dict[str, list] = {"fe": [], "aa": []}
        basins = []
        for k in range(hands):
            h, motions = hand(200 + k, **level)
            fits = [fit_hand([m], seed=k, method="anatomy") for m in motions]
            for r in range(2):
                u = bootstrap(fits[r], [motions[r]], n=n, block_samples=[block], seed=k,
                              workers=workers)
                basins.append(u.other_basin)
                other = fits[1 - r].model
                for ax, cone, est, oth, true in (
                        ("fe", u.fe, fits[r].model.fe_axis, other.fe_axis, h.model.fe_axis),
                        ("aa", u.aa, fits[r].model.aa_axis, other.aa_axis, h.model.aa_axis)):
                    rows[ax].append((cone.contains(oth), cone.contains(true),
                                     cone.half_angle_deg, angle(est, true), angle(est, oth)))
        for ax in ("fe", "aa"):
            a = np.array(rows[ax], dtype=float)
            print(f"  {name:<8} {ax.upper():<3} {a[:, 0].mean() * 100:16.0f}% "
                  f"{a[:, 1].mean() * 100:12.0f}% {a[:, 2].mean():9.1f} {a[:, 3].mean():13.1f} "
                  f"{a[:, 4].mean():12.1f} {np.mean(basins):11.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--hands", type=int, default=4)
    ap.add_argument("--n", type=int, default=60, help="replicates per calibration bootstrap")
    ap.add_argument("--time-n", type=int, default=200)
    ap.add_argument("--compare-n", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--iid", action="store_true", help="also calibrate blocks of one sample")
    ap.add_argument("--only-timing", action="store_true",
                    help="only the time for --time-n replicates (with --method)")
    ap.add_argument("--method", default="anatomy",
                    help="the method of the timed fit (the calibration's is anatomy)")
    args = ap.parse_args()
    if args.only_timing:
        timing(args.time_n, args.workers, args.method)
        return
    warm_vs_cold(args.compare_n, args.workers)
    timing(args.time_n, args.workers, args.method)
    calibration(args.hands, args.n, args.workers, 100)
    if args.iid:
        calibration(args.hands, args.n, args.workers, 1)


if __name__ == "__main__":
    main()
