"""The two-stage estimator against the published approaches, on two phantom generators.

Run: ``python benchmarks/bench_hybrid.py`` (both generators, the levels exact, default and
moderate, 12 hands a level, seed 0, 2 workers; ``--levels exact default moderate hard``,
``--generator cmcfit|b|both``, ``--hands``, ``--workers``, ``--csv FILE``, ``--diagnostics``).

Generators: ``cmcfit`` is the package's phantom (:mod:`cmcfit.simulate`) with the hands, levels
and preparation of ``cmcfit validate`` (hand i from the seed sequence (seed, i), the fit seeded
with i), so its ``anatomy`` and ``recon2`` rows are the validation's; ``b`` is the independent
generator of tests/phantom_b.py at the same artifact levels. Approaches, all on the same hands:
``constant`` (the Cooney axes), ``anatomy`` and ``recon2`` (published, two-fold
cross-validation), ``hybrid`` on request (cmcfit's fit with ``method="hybrid"``: both stages and
the warm diagnostics), ``joint`` (the anatomy search
on both repetitions at once, stage 1) and ``two-stage`` (stage 2 at stage 1's FE axis).

Per approach and level: mean, SD and max of the FE and AA axis errors (degrees), mean |d error|
(mm), mean |skew error| (degrees), the share of the AA error in the skew direction (the mean of
|its component along the direction that changes θ2| over the mean AA error), and time per hand
(the ``anatomy`` fit; stage 1 + stage 2 + the final evaluation for ``two-stage``). Then the
limits set for two-stage (on the cmcfit phantom). With ``--diagnostics search|warm``, also the
time of the diagnostics (2-DOF over both axes, each repetition's own two-stage answer) in that
mode and how often they flag a hand.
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

APPROACHES = ("constant", "anatomy", "recon2", "joint", "two-stage", "hybrid")
#: What runs without --approaches (``hybrid``, the wired fit with its diagnostics, on request).
DEFAULT_APPROACHES = APPROACHES[:-1]
LIMITS = {"exact": (2.5, 2.5), "default": (4.5, 10.5), "moderate": (9.5, 18.0)}


def _cases(generator: str, level: str, i: int, seed: int, n_samples: int):
    """(motions, truth) of hand i: prepared as ``cmcfit fit`` prepares a file."""
    from _phantoms import phantom_case

    from cmcfit.api import prepare

    trials, mm, truth = phantom_case(generator, level, i, seed, n_samples)
    return [prepare(t, marker_map=mm).motion for t in trials], truth


def _skew_share(motion, zh_true, zt_true, zt_fit) -> tuple[float, float]:
    """AA error (deg) and its component along the direction that changes θ2 (deg, absolute)."""
    a = np.asarray(zt_true, float) / np.linalg.norm(zt_true)
    b = np.asarray(zt_fit, float) / np.linalg.norm(zt_fit)
    b = b if a @ b >= 0 else -b
    ang = float(np.arccos(min(1.0, a @ b)))
    # dθ2/dzt ∝ −(Rm^T zh)⊥: the mean over samples, projected off zt, is the skew direction
    u = np.einsum("nji,j->i", motion.R, np.asarray(zh_true, float)) / motion.n
    u = u - (u @ a) * a
    u /= np.linalg.norm(u)
    v = b - (b @ a) * a
    nv = np.linalg.norm(v)
    comp = 0.0 if nv < 1e-15 else ang * abs(v @ u) / nv
    return np.rad2deg(ang), np.rad2deg(comp)


def hand_rows(args: tuple) -> list[dict]:
    generator, level, i, seed, n_samples, diagnostics, approaches = args
    from cmcfit.fitting.fit import fit_hand, signed_evaluation
    from cmcfit.fitting.hybrid import hybrid_diagnostics, two_stage
    from cmcfit.fitting.motion import concatenate
    from cmcfit.stats import line_angle_deg

    motions, truth = _cases(generator, level, i, seed, n_samples)
    joined = concatenate(motions)
    rows = []

    def row(name: str, zh, zt, d_mm: float, skew_deg: float, t: float,
            cpu: float = float("nan")) -> dict:
        _, aa_skew = _skew_share(joined, truth["fe_axis"], truth["aa_axis"], zt)
        r = {"generator": generator, "level": level, "hand": i, "approach": name,
             "fe_err_deg": line_angle_deg(zh, truth["fe_axis"]),
             "aa_err_deg": line_angle_deg(zt, truth["aa_axis"]), "aa_skew_deg": aa_skew,
             "d_err_mm": d_mm - truth["d_mm"], "skew_err_deg": skew_deg - truth["skew_deg"],
             "time_s": t, "cpu_s": cpu}
        rows.append(r)
        return r

    for m in ("constant", "anatomy", "recon2"):
        if m not in approaches:
            continue
        t0, c0 = time.perf_counter(), time.process_time()
        f = fit_hand(motions, method=m, seed=i)
        row(m, f.model.fe_axis, f.model.aa_axis, f.model.d_mm, f.skew_deg,
            time.perf_counter() - t0, time.process_time() - c0)
    if "hybrid" in approaches:
        t0, c0 = time.perf_counter(), time.process_time()
        f = fit_hand(motions, method="hybrid", seed=i)
        row("hybrid", f.model.fe_axis, f.model.aa_axis, f.model.d_mm, f.skew_deg,
            time.perf_counter() - t0, time.process_time() - c0)
    if "two-stage" not in approaches and "joint" not in approaches:
        return rows
    t0, c0 = time.perf_counter(), time.process_time()
    ts = two_stage(motions, seed=i)
    ev = signed_evaluation(joined, ts.zh, ts.zt)
    t_two, c_two = time.perf_counter() - t0, time.process_time() - c0
    ev1 = signed_evaluation(joined, ts.stage1.zh, ts.stage1.zt)
    row("joint", ev1.zh, ev1.zt, float(ev1.loc.d_physical),
        float(np.rad2deg(ev1.theta[:, 1].mean())), ts.stage1.elapsed_s)
    r = row("two-stage", ev.zh, ev.zt, float(ev.loc.d_physical),
            float(np.rad2deg(ev.theta[:, 1].mean())), t_two, c_two)
    if diagnostics:
        c0 = time.process_time()
        dg = hybrid_diagnostics(motions, ts, seeds=[i * 2, i * 2 + 1], recon2_seed=i,
                                mode=diagnostics)
        r.update(diag_s=dg.elapsed_s, diag_cpu_s=time.process_time() - c0,
                 aa_to_recon2_deg=dg.aa_to_recon2_deg,
                 fe_apart_deg=dg.fe_apart_deg, aa_apart_deg=dg.aa_apart_deg)
    return rows


def summarise(rows: list[dict], generators, levels) -> list[dict]:
    out = []
    for g in generators:
        for lv in levels:
            for a in APPROACHES:
                sel = [r for r in rows if r["generator"] == g and r["level"] == lv
                       and r["approach"] == a]
                if not sel:
                    continue

                def col(k, sel=sel):
                    return np.array([r[k] for r in sel], float)

                fe, aa = col("fe_err_deg"), col("aa_err_deg")
                out.append({"generator": g, "level": lv, "approach": a, "hands": len(sel),
                            "fe_mean": fe.mean(), "fe_sd": fe.std(ddof=1) if len(sel) > 1 else 0,
                            "fe_max": fe.max(), "aa_mean": aa.mean(),
                            "aa_sd": aa.std(ddof=1) if len(sel) > 1 else 0, "aa_max": aa.max(),
                            "d_abs": np.abs(col("d_err_mm")).mean(),
                            "skew_abs": np.abs(col("skew_err_deg")).mean(),
                            "skew_share": col("aa_skew_deg").mean() / max(aa.mean(), 1e-12),
                            "time_s": col("time_s").mean(),
                            "cpu_s": col("cpu_s").mean() if "cpu_s" in sel[0] else np.nan})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generator", choices=["cmcfit", "b", "both"], default="both")
    ap.add_argument("--levels", nargs="+", default=["exact", "default", "moderate"])
    ap.add_argument("--hands", type=int, default=12)
    ap.add_argument("--samples", type=int, default=4500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--diagnostics", choices=["search", "warm"],
                    help="also compute the diagnostics in this mode")
    ap.add_argument("--approaches", nargs="+", choices=APPROACHES,
                    default=list(DEFAULT_APPROACHES),
                    help="joint and two-stage run together; hybrid is cmcfit's fit "
                         "(method hybrid: the two stages and the warm diagnostics)")
    ap.add_argument("--csv", type=Path, help="write the per-hand rows here")
    ap.add_argument("--from-csv", type=Path, nargs="+",
                    help="report on per-hand rows written before (no fits)")
    args = ap.parse_args()
    gens = ["cmcfit", "b"] if args.generator == "both" else [args.generator]
    if args.from_csv:
        rows = [_typed(r) for f in args.from_csv for r in csv.DictReader(f.open())]
        report(rows, gens, args.levels)
        return
    tasks = [(g, lv, i, args.seed, args.samples, args.diagnostics, tuple(args.approaches))
             for g in gens for lv in args.levels for i in range(args.hands)]
    t0 = time.perf_counter()
    rows = [r for part in map_jobs(hand_rows, tasks, workers=args.workers) for r in part]
    wall = time.perf_counter() - t0
    if args.csv:
        from _phantoms import write_rows

        write_rows(args.csv, rows)
    print(f"{len(tasks)} hands in {wall:.0f} s wall ({args.workers} workers)\n")
    report(rows, gens, args.levels)


def _typed(r: dict) -> dict:
    out = {}
    for k, v in r.items():
        try:
            out[k] = int(v) if k == "hand" else (v if k in ("generator", "level", "approach")
                                                 else float(v))
        except ValueError:
            out[k] = float("nan")
    return out


def paired(rows: list[dict], g: str, lv: str, key: str, a: str, b: str,
           n_boot: int = 10000) -> tuple[float, float, float]:
    """Mean per-hand difference a − b of ``key`` and its 95 % bootstrap interval (hands
    resampled, seed 0)."""
    def col(name):
        sel = sorted((r for r in rows if r["generator"] == g and r["level"] == lv
                      and r["approach"] == name), key=lambda r: r["hand"])
        return np.array([r[key] for r in sel], float)

    d = col(a) - col(b)
    idx = np.random.default_rng(0).integers(0, d.size, (n_boot, d.size))
    lo, hi = np.percentile(d[idx].mean(axis=1), [2.5, 97.5])
    return float(d.mean()), float(lo), float(hi)


PUBLISHED = ("constant", "anatomy", "recon2")


def report(rows: list[dict], gens, levels) -> None:
    print("| generator | level | approach | FE mean ± SD (max) ° | AA mean ± SD (max) ° "
          "| |d err| mm | |skew err| ° | AA err in skew | s/hand |")
    print("|---|---|---|---|---|---|---|---|---|")
    summ = summarise(rows, gens, levels)
    for s in summ:
        print(f"| {s['generator']} | {s['level']} | {s['approach']} | {s['fe_mean']:.1f} ± "
              f"{s['fe_sd']:.1f} ({s['fe_max']:.1f}) | {s['aa_mean']:.1f} ± {s['aa_sd']:.1f} "
              f"({s['aa_max']:.1f}) | {s['d_abs']:.2f} | {s['skew_abs']:.1f} | "
              f"{s['skew_share']:.0%} | {s['time_s']:.2f} |")
    print("\nPaired: two-stage minus the best published approach of the level (by mean), per "
          "hand; 95 % bootstrap interval\n")
    print("| generator | level | FE: vs | FE diff ° | AA: vs | AA diff ° | as good on both |")
    print("|---|---|---|---|---|---|---|")
    for g in gens:
        for lv in levels:
            get = {s["approach"]: s for s in summ if s["generator"] == g and s["level"] == lv}
            pub = [a for a in PUBLISHED if a in get]
            if "two-stage" not in get or not pub:
                continue
            cells, good = [], True
            for key, mk in (("fe_err_deg", "fe_mean"), ("aa_err_deg", "aa_mean")):
                best = min(pub, key=lambda a, mk=mk: get[a][mk])
                m, lo, hi = paired(rows, g, lv, key, "two-stage", best)
                cells += [best, f"{m:+.1f} [{lo:+.1f}, {hi:+.1f}]"]
                good = good and get["two-stage"][mk] <= get[best][mk]
            print(f"| {g} | {lv} | " + " | ".join(cells) + f" | {'yes' if good else 'no'} |")
    print()
    for g in gens:
        for lv in levels:
            get = {s["approach"]: s for s in summ if s["generator"] == g and s["level"] == lv}
            if not {"two-stage", "anatomy", "recon2"} <= set(get):
                continue
            if "hybrid" in get and np.isfinite(get["hybrid"].get("cpu_s", np.nan)):
                print(f"{g:>7} {lv:>9}: hybrid fit (with its diagnostics) "
                      f"{get['hybrid']['cpu_s'] / get['anatomy']['cpu_s']:.2f}x anatomy's CPU")
            h = get["two-stage"]
            line = f"{g:>7} {lv:>9}: two-stage {h['fe_mean']:.2f}/{h['aa_mean']:.2f}"
            if lv in LIMITS:
                fe_lim, aa_lim = LIMITS[lv]
                ok = h["fe_mean"] <= fe_lim and h["aa_mean"] <= aa_lim
                line += f"  limit {fe_lim}/{aa_lim} {'met' if ok else 'MISSED'}"
            if lv in ("default", "moderate"):
                fe_ok = h["fe_mean"] <= get["anatomy"]["fe_mean"]
                aa_ok = h["aa_mean"] <= get["recon2"]["aa_mean"]
                line += (f"; FE vs anatomy {get['anatomy']['fe_mean']:.2f} "
                         f"{'ok' if fe_ok else 'WORSE'}; AA vs recon2 "
                         f"{get['recon2']['aa_mean']:.2f} {'ok' if aa_ok else 'WORSE'}")
            tr = h["time_s"] / get["anatomy"]["time_s"]
            line += f"; time {tr:.2f}x anatomy"
            if np.isfinite(h.get("cpu_s", np.nan)):
                line += f" (CPU {h['cpu_s'] / get['anatomy']['cpu_s']:.2f}x)"
            print(line)
    d = [r for r in rows if r["approach"] == "two-stage" and np.isfinite(r.get("diag_s", np.nan))]
    if d:
        an = np.mean([r["time_s"] for r in rows if r["approach"] == "anatomy"])
        print(f"\ndiagnostics: {np.mean([r['diag_s'] for r in d]):.2f} s/hand ("
              f"{np.mean([r['diag_s'] for r in d]) / an:.2f}x anatomy); AA to the 2-DOF search "
              f"over both axes > 15° in {sum(r['aa_to_recon2_deg'] > 15 for r in d)}/{len(d)} "
              f"hands; repetitions' own answers apart (FE > 20° or AA > 35°) in "
              f"{sum(r['fe_apart_deg'] > 20 or r['aa_apart_deg'] > 35 for r in d)}/{len(d)}")
        for g in gens:
            for lv in levels:
                sel = [r for r in d if r["generator"] == g and r["level"] == lv]
                if not sel:
                    continue
                flag = np.array([r["aa_to_recon2_deg"] > 15 or r["fe_apart_deg"] > 20
                                 or r["aa_apart_deg"] > 35 for r in sel])
                err = np.array([r["aa_err_deg"] for r in sel])
                fl = f"{err[flag].mean():.1f}" if flag.any() else "-"
                ok = f"{err[~flag].mean():.1f}" if (~flag).any() else "-"
                print(f"  {g:>7} {lv:>9}: flagged {int(flag.sum())}/{len(sel)}, AA error of the "
                      f"flagged {fl}°, of the others {ok}°")


if __name__ == "__main__":
    main()
