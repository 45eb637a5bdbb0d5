"""Per-fit observables and true errors on both phantom generators: the data the calibrated cone
and the verdict's thresholds are measured on (docs/validation.md, "Calibrated cones").

Run: ``python benchmarks/calibration.py --csv rows.csv`` (both generators, the levels exact,
default and moderate, 12 hands a level, every method, seed 0, 2 workers), then
``python benchmarks/calibration.py --from-csv rows.csv`` to print coverage, sharpness and the
verdict-vs-error table from the rows without fitting again.

Every hand is fitted as ``cmcfit fit`` fits two files (:func:`cmcfit.api.fit_hand`, seeded with
the hand's index) and, for the single-repetition cone, as ``cmcfit fit`` fits its first
repetition alone. A row holds what a fit can observe (each repetition's own axes and rms, the
fit's rms and ranges, its verdict and calibrated cone) beside its true errors; ``cmcfit.cone``
turns the observables into the cone, so the coverage can be recomputed from the rows.

Generators: ``cmcfit`` is the package's phantom with the hands of ``cmcfit validate``; ``b`` is
the independent generator of tests/phantom_b.py (hand i from the seed sequence (seed, 1000 + i)).
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from cmcfit.executors import map_jobs

SEARCH_METHODS = ("anatomy", "recon3", "recon2", "anatomy-robust", "hybrid")
METHODS = ("constant", *SEARCH_METHODS)


def case(generator: str, level: str, i: int, seed: int, n_samples: int):
    """(trials, marker map, truth) of hand ``i`` of ``generator`` at ``level``."""
    if generator == "cmcfit":
        from cmcfit.validation import LEVELS, phantom_hand

        ph = phantom_hand({x.name: x for x in LEVELS}[level], i, seed=seed, n_samples=n_samples)
        return ph.trials, ph.marker_map, ph.truth
    from dataclasses import replace

    from phantom_b import LEVELS_B, random_case, trials_of

    opt = replace(LEVELS_B[level], n_samples=n_samples)
    c = random_case(np.random.default_rng(np.random.SeedSequence([seed, 1000 + i])), opt)
    return trials_of(c, f"b-{level}-{i}"), None, c.truth


def hand_rows(args: tuple) -> list[dict]:
    generator, level, i, seed, n_samples, methods, single = args
    from cmcfit.api import fit_hand
    from cmcfit.validation import fit_row

    trials, mm, truth = case(generator, level, i, seed, n_samples)
    rows = []
    for m in methods:
        t0 = time.process_time()
        fit = fit_hand(trials, side="right", marker_map=mm, method=m, seed=i)
        r = {"generator": generator, "level": level, "hand": i, "approach": m,
             "repetitions_fitted": 2, **fit_row(fit, truth), "cpu_s": time.process_time() - t0}
        rows.append(r)
        if single and m != "constant":
            one = fit_hand(trials[:1], side="right", marker_map=mm, method=m, seed=i)
            r1 = {"generator": generator, "level": level, "hand": i, "approach": m,
                  "repetitions_fitted": 1, **fit_row(one, truth, other=fit.repetitions[1])}
            rows.append(r1)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generator", choices=["cmcfit", "b", "both"], default="both")
    ap.add_argument("--levels", nargs="+", default=["exact", "default", "moderate"])
    ap.add_argument("--hands", type=int, default=12)
    ap.add_argument("--samples", type=int, default=4500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    ap.add_argument("--no-single", action="store_true",
                    help="skip the fits of the first repetition alone")
    ap.add_argument("--csv", type=Path, help="write the per-fit rows here")
    ap.add_argument("--from-csv", type=Path, nargs="+", help="report on rows written before")
    args = ap.parse_args()
    from cmcfit.validation import read_rows, trust_report

    if args.from_csv:
        rows = [r for f in args.from_csv for r in read_rows(f)]
        print(trust_report(rows))
        return
    gens = ["cmcfit", "b"] if args.generator == "both" else [args.generator]
    tasks = [(g, lv, i, args.seed, args.samples, tuple(args.methods), not args.no_single)
             for g in gens for lv in args.levels for i in range(args.hands)]
    t0 = time.perf_counter()
    rows = [r for part in map_jobs(hand_rows, tasks, workers=args.workers) for r in part]
    wall = time.perf_counter() - t0
    if args.csv:
        keys = list(dict.fromkeys(k for r in rows for k in r))
        with args.csv.open("w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)
    print(f"{len(tasks)} hands in {wall:.0f} s wall ({args.workers} workers)\n")
    print(trust_report(rows))


if __name__ == "__main__":
    main()
