"""Per-fit observables and true errors on both phantom generators: the data the calibrated cone
and the verdict's thresholds are measured on (docs/validation.md, "Calibrated cones").

Run: ``python benchmarks/calibration.py --seed S --csv rows_S.csv`` (both generators, the levels
exact, default and moderate, 12 hands a level, every method, 2 workers; about 8 minutes), for
S = 0, 1, 2: the 36 hands a level the package's constants come from. Then
``--from-csv rows_0.csv rows_1.csv rows_2.csv`` prints coverage, sharpness, the verdict-vs-error
table and the pooled comparison from the rows without fitting again; with ``--fit`` the
constants (as the source of ``cmcfit.fitting.cone.CALIBRATION``) and the verdict thresholds they
allow, and with ``--fit --holdout ROWS`` what constants searched on some sets give on another.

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
        r = {"generator": generator, "level": level, "seed": seed, "hand": i, "approach": m,
             "repetitions_fitted": 2, **fit_row(fit, truth), "cpu_s": time.process_time() - t0}
        if n_boot:
            _bootstrapped(fit, trials, mm, n_boot, r)
        rows.append(r)
        if single and m != "constant":
            one = fit_hand(trials[:1], side="right", marker_map=mm, method=m, seed=i)
            r1 = {"generator": generator, "level": level, "seed": seed, "hand": i,
                  "approach": m, "repetitions_fitted": 1,
                  **fit_row(one, truth, other=fit.repetitions[1])}
            if n_boot:
                _bootstrapped(one, trials[:1], mm, n_boot, r1)
            rows.append(r1)
    return rows


#: The grid the constants are searched over (--fit): bias (deg), artifact (deg per mm rms),
#: between and two_dof (factors).
GRID = (np.arange(0.5, 30.01, 0.5), (0, 1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 20, 25, 30),
        (0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0),
        (0, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0), (0, 2, 4, 6, 8))
#: (the last: two_dof_free, degrees)


def _cells(rows: list[dict], method: str, repetitions: int) -> dict[tuple[str, str], list[dict]]:
    """``method``'s fits of ``repetitions`` repetitions at the held levels, by (generator,
    level)."""
    from cmcfit.trust import HELD_LEVELS

    cells: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        if (r["approach"] == method and r["level"] in HELD_LEVELS
                and int(r["repetitions_fitted"]) == repetitions):
            cells.setdefault((r["generator"], r["level"]), []).append(r)
    return cells


def fit_terms(rows: list[dict], method: str, axis: str, repetitions: int,
              margin: float = 1.15, sharp_limit: float = 0.9):
    """The constants (bias, artifact, between, two_dof, two_dof_free) of one method's cone on
    one axis.

    Over the held levels and both generators: the cone of every cell must stay sharp (median
    half-angle ≤ ``sharp_limit`` × (3 × median error + 2°)); among those, the constants that
    hold the truth in 90 % of the hands of every cell (or as near as they come), then cover the
    most hands in the worst cell with errors ``margin`` times larger (a margin for generators
    not seen here), then the most hands overall, then the narrowest cones.

    Returns
    -------
    ((worst share held, the same with the margin, total share with it, -sharpness), terms)
    or None
    """
    cells = _cells(rows, method, repetitions)
    B, A, K, C, X0 = np.meshgrid(GRID[0], GRID[1], GRID[2] if repetitions == 2 else (0.0,),
                                 GRID[3], GRID[4], indexing="ij")
    worst = np.full(B.shape, 1.0)
    held = np.full(B.shape, 1.0)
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
                                   + (C[..., None] * np.maximum(x - X0[..., None], 0)) ** 2))
        cov = np.mean(margin * e <= h, axis=-1)
        worst = np.minimum(worst, cov)
        held = np.minimum(held, np.mean(e <= h, axis=-1))
        total += cov / len(cells)
        ratio = np.median(h, axis=-1) / (3 * np.median(e) + 2)
        sharp = np.maximum(sharp, ratio)
        sharp_sum += ratio
    ok = sharp <= sharp_limit
    if not ok.any():
        return None
    score = np.where(ok, np.floor(np.minimum(held, 0.9) * 1e3) * 1e10
                     + np.floor(worst * 1e3) * 1e6 + np.floor(total * 1e3) * 1e1
                     - sharp_sum / len(cells), -np.inf)
    i = np.unravel_index(int(np.argmax(score)), score.shape)
    return ((float(held[i]), float(worst[i]), float(total[i]),
             -float(sharp_sum[i] / len(cells))),
            tuple(float(g[i]) for g in (B, A, K, C, X0)))


def typical_between(rows: list[dict], method: str, axis: str) -> tuple[float, float]:
    """The angle two repetitions of ``method`` are typically apart on ``axis``, as degrees at
    zero rms and per mm of rms: the least-squares line through the medians (rms, angle) of the
    held cells of both generators, neither part negative, rounded to 0.5."""
    pts = [(np.median([float(r["rms_mm"]) for r in c]),
            np.nanmedian([float(r[f"between_{axis}_deg"]) for r in c]))
           for c in _cells(rows, method, 2).values()]
    x, y = np.array(pts).T
    b, a = np.polyfit(x, y, 1)
    if b < 0:
        a, b = float(np.median(y)), 0.0
    elif a < 0:
        a, b = 0.0, float(np.sum(x * y) / np.sum(x * x))
    return float(np.round(2 * a) / 2), float(np.round(2 * b) / 2)


def fit_calibration(rows: list[dict], log=None) -> dict:
    """Every search method's constants from ``rows`` (:func:`fit_terms`: two repetitions held
    in 90 % of every cell, then with errors 15 % larger, the median half-angle at most 0.9 of
    the sharpness limit; one repetition as measured up to the limit; :func:`typical_between`),
    and ``constant``'s fixed cone: the 95th percentile of its errors in either generator times
    1.15, rounded up to 0.5°."""
    from cmcfit.fitting.cone import AxisTerms, MethodTerms

    out = {}
    for method in SEARCH_METHODS:
        t = {}
        for reps in (2, 1):
            for axis in ("fe", "aa"):
                best = fit_terms(rows, method, axis, reps, margin=1.15 if reps == 2 else 1.0,
                                 sharp_limit=0.9 if reps == 2 else 1.0)
                if best is None:  # no sharp constants: the narrowest bias alone
                    best = ((0.0, 0.0, 0.0, 0.0), (GRID[0][0], 0.0, 0.0, 0.0, 0.0))
                (held, worst, total, sharp), terms = best
                t[(reps, axis)] = AxisTerms(*terms)
                if log:
                    log(f"{method:15s} {reps} {axis}: {terms}  worst cell {held:.0%} "
                        f"({worst:.0%} with the margin), all {total:.0%}, "
                        f"sharpness {-sharp:.2f}")
        out[method] = MethodTerms(fe=t[(2, "fe")], aa=t[(2, "aa")], single_fe=t[(1, "fe")],
                                  single_aa=t[(1, "aa")],
                                  typical_between=(typical_between(rows, method, "fe"),
                                                   typical_between(rows, method, "aa")))
    two = [r for r in rows if r["approach"] == "constant" and int(r["repetitions_fitted"]) == 2]
    if two:
        fe, aa = (float(np.ceil(2 * 1.15 * max(
            np.percentile([float(r[f"{ax}_err_deg"]) for r in two if r["generator"] == g], 95)
            for g in {r["generator"] for r in two})) / 2) for ax in ("fe", "aa"))
        out["constant"] = MethodTerms(*(AxisTerms(v, 0.0, 0.0, 0.0) for v in (fe, aa, fe, aa)))
    return out


def literal(calibration: dict) -> str:
    """``calibration`` as the source of cone.CALIBRATION's entries."""
    def t(a) -> str:
        v = [a.bias, a.artifact, a.between, a.two_dof, a.two_dof_free]
        while len(v) > 4 and v[-1] == 0:
            v.pop()
        return "_t(" + ", ".join(f"{x:g}" for x in v) + ")"

    lines = []
    for m, mt in calibration.items():
        lines.append(f'    "{m}": MethodTerms(fe={t(mt.fe)}, aa={t(mt.aa)},\n'
                     f"        single_fe={t(mt.single_fe)}, single_aa={t(mt.single_aa)},\n"
                     f"        typical_between={mt.typical_between}),")
    return "\n".join(lines)


def fit_thresholds(rows: list[dict], calibration: dict, margin: float = 1.1) -> list[tuple]:
    """Verdict thresholds (max_cone_fe_deg, max_cone_aa_deg) with no ``ok`` fit beyond the
    bounds at any generator and level, none either at thresholds ``margin`` times larger;
    best first by the smallest share of fits within the bounds that stay ``ok`` at the
    default level (the default method, either generator)."""
    from cmcfit.names import DEFAULT_METHOD
    from cmcfit.results import QualityThresholds
    from cmcfit.trust import recalibrated, verdict_rows

    def judged(fe: float, aa: float) -> list[dict]:
        th = QualityThresholds(max_cone_fe_deg=fe, max_cone_aa_deg=aa)
        return verdict_rows(recalibrated(rows, th, calibration=calibration))

    out = []
    for fe in np.arange(8.0, 20.01, 1.0):
        for aa in np.arange(14.0, 36.01, 2.0):
            v = judged(fe, aa)
            if any(r["ok beyond bounds"] for r in v):
                continue
            if any(r["ok beyond bounds"] for r in judged(margin * fe, margin * aa)):
                continue
            share = {r["generator"]: r["within bounds ok"] for r in v
                     if r["approach"] == DEFAULT_METHOD and r["level"] == "default"}
            out.append((min(share.values()), share, float(fe), float(aa)))
    out.sort(key=lambda t: (-t[0], -t[2] - t[3]))
    return out


def print_fit(rows: list[dict], holdout: list[dict] | None = None) -> None:
    """--fit: the constants of every method, axis and number of repetitions, as the source of
    cone.CALIBRATION; the verdict's thresholds they allow; with ``holdout``, the coverage and
    the verdict tables they give on those rows."""
    from cmcfit.trust import recalibrated, trust_markdown

    cal = fit_calibration(rows, log=print)
    print("\n" + literal(cal) + "\n")
    ranked = fit_thresholds(rows, cal)
    print("verdict thresholds (FE, AA deg) with no ok fit beyond the bounds, a 10 % margin:")
    for share, per, fe, aa in ranked[:5]:
        print(f"  {fe:.0f} / {aa:.0f}: within the bounds ok at the default level "
              + ", ".join(f"{g} {v:.0%}" for g, v in sorted(per.items())))
    if holdout and ranked:
        from cmcfit.results import QualityThresholds

        _, _, fe, aa = ranked[0]
        th = QualityThresholds(max_cone_fe_deg=fe, max_cone_aa_deg=aa)
        print(f"\nOn the held-out rows, with these constants and {fe:.0f} / {aa:.0f}:\n")
        print(trust_markdown(recalibrated(holdout, th, calibration=cal)))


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
                    help="with --from-csv: search the cone's constants per method and axis, "
                         "and the verdict's thresholds")
    ap.add_argument("--holdout", type=Path, nargs="+",
                    help="with --fit: the tables the fitted constants give on these rows")
    args = ap.parse_args()
    from cmcfit.trust import read_rows, recalibrated, trust_markdown

    if args.from_csv:
        rows = recalibrated([r for f in args.from_csv for r in read_rows(f)])
        if args.fit:
            print_fit(rows, [r for f in args.holdout or () for r in read_rows(f)])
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
    judged = recalibrated(rows)
    print(trust_markdown(judged))
    if args.bootstrap:
        print_bootstrap(judged)


if __name__ == "__main__":
    main()
