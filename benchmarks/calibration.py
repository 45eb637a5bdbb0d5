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
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from cmcfit.executors import map_jobs

SEARCH_METHODS = ("anatomy", "recon3", "recon2", "anatomy-robust", "hybrid")
METHODS = ("constant", *SEARCH_METHODS)


def _bootstrapped(fit, trials, mm, n: int, row: dict) -> None:
    """Add the bootstrap's cones (``boot_fe_deg``, ``boot_aa_deg``) and the calibrated cone
    widened by them (``cone_boot_fe_deg``, ``cone_boot_aa_deg``) to ``row``."""
    from cmcfit.fitting.cone import widened
    from cmcfit.uncertainty import bootstrap_trials

    unc = bootstrap_trials(fit, trials, marker_map=mm, n=n, seed=0, workers=1)
    row["boot_fe_deg"], row["boot_aa_deg"] = unc.fe.half_angle_deg, unc.aa.half_angle_deg
    row["boot_fe_from_deg"] = unc.fe.from_estimate_deg
    row["boot_aa_from_deg"] = unc.aa.from_estimate_deg
    if fit.cone is not None:
        w = widened(fit.cone, unc)
        row["cone_boot_fe_deg"], row["cone_boot_aa_deg"] = w.fe_deg, w.aa_deg


def hand_rows(args: tuple) -> list[dict]:
    generator, level, i, seed, n_samples, methods, single, n_boot = args
    from _phantoms import phantom_case

    from cmcfit.api import fit_hand
    from cmcfit.validation import fit_row

    trials, mm, truth = phantom_case(generator, level, i, seed, n_samples)
    rows = []
    for m in methods:
        t0 = time.process_time()
        fit = fit_hand(trials, side="right", marker_map=mm, method=m, seed=i)
        r = {"generator": generator, "level": level, "hand": i, "approach": m,
             "repetitions_fitted": 2, **fit_row(fit, truth), "cpu_s": time.process_time() - t0}
        if n_boot:
            _bootstrapped(fit, trials, mm, n_boot, r)
        rows.append(r)
        if single and m != "constant":
            one = fit_hand(trials[:1], side="right", marker_map=mm, method=m, seed=i)
            r1 = {"generator": generator, "level": level, "hand": i, "approach": m,
                  "repetitions_fitted": 1, **fit_row(one, truth, other=fit.repetitions[1])}
            if n_boot:
                _bootstrapped(one, trials[:1], mm, n_boot, r1)
            rows.append(r1)
    return rows


#: The grid the constants are searched over (--fit): bias (deg), artifact (deg per mm rms),
#: between and two_dof (factors).
GRID = (np.arange(0.5, 30.01, 0.5), (0, 1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 20, 25, 30),
        (0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0),
        (0, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0), (0, 2, 4, 6, 8), (0, 2, 4, 6))


def fit_terms(rows: list[dict], method: str, axis: str, repetitions: int,
              margin: float = 1.15, sharp_limit: float = 0.9, per_mm: bool = False):
    """The constants (bias, artifact, between, two_dof) of one method's cone on one axis.

    Over the held levels and both generators: the cone of every cell must stay sharp (median
    half-angle ≤ ``sharp_limit`` × (3 × median error + 2°)); among those, the constants that
    cover the most hands in the worst cell with errors ``margin`` times larger (a margin for
    generators not seen here), then the most hands overall, then the narrowest cones.

    Returns
    -------
    ((worst, total, -sharpness), (bias, artifact, between, two_dof, two_dof_free)) or None
    """
    from cmcfit.trust import HELD_LEVELS

    sel = [r for r in rows if r["approach"] == method and r["level"] in HELD_LEVELS
           and int(r["repetitions_fitted"]) == repetitions]
    cells: dict = {}
    for r in sel:
        cells.setdefault((r["generator"], r["level"]), []).append(r)
    B, A, K, C, X0, X1 = np.meshgrid(GRID[0], GRID[1],
                                     GRID[2] if repetitions == 2 else (0.0,), GRID[3], GRID[4],
                                     GRID[5] if per_mm else (0.0,), indexing="ij")
    worst = np.full(B.shape, 10**9)
    total = np.zeros(B.shape)
    sharp = np.zeros(B.shape)
    sharp_sum = np.zeros(B.shape)
    for c in cells.values():
        def col(k, c=c):
            return np.nan_to_num(np.array([float(r[k]) for r in c]))

        e, rms = col(f"{axis}_err_deg"), col("rms_mm")
        d, x = col(f"between_{axis}_deg"), col(f"two_dof_{axis}_deg")
        h = np.minimum(90, np.sqrt(B[..., None] ** 2 + (A[..., None] * rms) ** 2
                                   + (K[..., None] * d) ** 2
                                   + (C[..., None] * np.maximum(
                                       x - X0[..., None] - X1[..., None] * rms, 0)) ** 2))
        cov = np.sum(margin * e <= h, axis=-1)
        worst = np.minimum(worst, cov)
        total += cov
        ratio = np.median(h, axis=-1) / (3 * np.median(e) + 2)
        sharp = np.maximum(sharp, ratio)
        sharp_sum += ratio
    ok = sharp <= sharp_limit
    if not ok.any():
        return None
    score = np.where(ok, worst * 1e6 + total * 1e2 - sharp_sum / len(cells), -np.inf)
    i = np.unravel_index(int(np.argmax(score)), score.shape)
    return ((int(worst[i]), int(total[i]), -float(sharp_sum[i] / len(cells))),
            (float(B[i]), float(A[i]), float(K[i]), float(C[i]), float(X0[i]), float(X1[i])))


def print_fit(rows: list[dict]) -> None:
    """--fit: the constants of every method, axis and number of repetitions."""
    for method in SEARCH_METHODS:
        for reps in (2, 1):
            for axis in ("fe", "aa"):
                best = fit_terms(rows, method, axis, reps, margin=1.15 if reps == 2 else 1.0,
                                 sharp_limit=0.9 if reps == 2 else 1.0)
                if best is None:
                    print(f"{method:15s} {reps} {axis}: no constants keep every cell sharp")
                    continue
                (worst, total, sharp), terms = best
                print(f"{method:15s} {reps} {axis}: bias, artifact, between, two_dof, free = "
                      f"{terms}  worst cell {worst}, all {total}, sharpness {-sharp:.2f}")


def print_bootstrap(rows: list[dict]) -> None:
    """With --bootstrap: the bootstrap's own cones (as before the calibration) and the
    calibrated cones widened by them, as coverage tables."""
    from cmcfit.trust import COVERAGE_COLUMNS, coverage_rows, table

    booted = [r for r in rows if np.isfinite(float(r.get("boot_fe_deg", "nan") or "nan"))]
    print("\nThe bootstrap's cones (before the calibration):\n")
    print(table(coverage_rows(booted, cone="boot"), COVERAGE_COLUMNS))
    print("\nThe calibrated cones widened by the bootstrap:\n")
    print(table(coverage_rows(booted, cone="cone_boot"), COVERAGE_COLUMNS))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generator", choices=["cmcfit", "b", "both"], default="both")
    ap.add_argument("--levels", nargs="+", default=["exact", "default", "moderate"])
    ap.add_argument("--hands", type=int, default=12)
    ap.add_argument("--samples", type=int, default=4500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    ap.add_argument("--bootstrap", type=int, default=0, metavar="N",
                    help="also bootstrap every fit with N replicates (the cones before the "
                         "calibration, and the calibrated cone widened by them)")
    ap.add_argument("--no-single", action="store_true",
                    help="skip the fits of the first repetition alone")
    ap.add_argument("--csv", type=Path, help="write the per-fit rows here")
    ap.add_argument("--from-csv", type=Path, nargs="+", help="report on rows written before")
    ap.add_argument("--fit", action="store_true",
                    help="with --from-csv: search the cone's constants per method and axis")
    args = ap.parse_args()
    from cmcfit.trust import read_rows, recalibrated, trust_markdown

    if args.from_csv:
        rows = recalibrated([r for f in args.from_csv for r in read_rows(f)])
        if args.fit:
            print_fit(rows)
            return
        print(trust_markdown(rows))
        if any("boot_fe_deg" in r for r in rows):
            print_bootstrap(rows)
        return
    gens = ["cmcfit", "b"] if args.generator == "both" else [args.generator]
    tasks = [(g, lv, i, args.seed, args.samples, tuple(args.methods), not args.no_single,
              args.bootstrap)
             for g in gens for lv in args.levels for i in range(args.hands)]
    t0 = time.perf_counter()
    rows = [r for part in map_jobs(hand_rows, tasks, workers=args.workers) for r in part]
    wall = time.perf_counter() - t0
    if args.csv:
        from _phantoms import write_rows

        write_rows(args.csv, rows)
    print(f"{len(tasks)} hands in {wall:.0f} s wall ({args.workers} workers)\n")
    print(trust_markdown(recalibrated(rows)))
    if args.bootstrap:
        print_bootstrap(recalibrated(rows))


if __name__ == "__main__":
    main()
