"""The robust anatomy cost (``--method anatomy-robust``) against the plain one on corrupted
phantoms: how far each moves the axes from the truth, and what the robust cost costs.

Each phantom hand (one repetition) is fitted clean and with three corruptions of its thumb markers
(:func:`corrupt`): spikes, a burst of swapped labels, and a dropped-out marker whose gap a
recorder filled by holding its last position. Both costs run cmcfit's default search
(``search_axes``, the global search; ``--grid``/``--polish`` change it). Prints a table of the FE
and AA axis errors against the truth (degrees; mean and max over hands) per corruption and cost,
the search time per repetition of each cost, and the time per evaluation of the robust kernel
(against the robust kernel of the git revision ``--before``, default ae95912, the first compiled
robust cost: the kernels of that commit imported beside this checkout's by
benchmarks/_revision.py, in the same process), of its numpy reference and of the anatomy kernel.

``--json PATH`` writes every fit (hand, corruption, cost, the objective value the search reached,
the axis errors, seconds); ``--compare PATH`` reads such a file from an earlier run (the same
hands) and prints, fit by fit, how the objective values and axis errors moved.
``--heidelberg`` instead fits the public Heidelberg trials (tests/data/heidelberg/, both
repetitions of each movement) with ``cmcfit fit ... --method COST`` for both costs and prints
docs/robust.md's Markdown table (the wall time of each command, start-up included).
``--speed`` instead times the search per repetition on a 4500-sample phantom repetition, seeds
interleaved in one process: ``anatomy``; ``anatomy-robust`` as it searched before (the kernel
of ``--before``, and every covering cell polished on all samples), the same search with today's
kernel, and today's search.

    .venv/bin/python benchmarks/bench_robust.py [--hands 12] [--samples 1500] [--json F]
        [--compare F] [--before REV]
    .venv/bin/python benchmarks/bench_robust.py --heidelberg
    .venv/bin/python benchmarks/bench_robust.py --speed [--seeds 5] [--before REV]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _revision

from cmcfit.fitting import kernels
from cmcfit.fitting import search as search_module
from cmcfit.fitting.costs import Admissible, robust_terms
from cmcfit.fitting.motion import relative_motion
from cmcfit.fitting.search import SearchOptions, search_axes
from cmcfit.options import Weights
from cmcfit.simulate import PhantomOptions, random_hand, simulate_repetition
from cmcfit.stats import line_angle_deg

CORRUPTIONS = ("clean", "spikes", "swap", "dropout")
COSTS = ("anatomy", "anatomy-robust")


def corrupt(markers: np.ndarray, kind: str, rng: np.random.Generator) -> np.ndarray:
    """A copy of (n, 6, 3) protocol markers (lab, mm) with one kind of corruption.

    ``spikes``: 2 % of the samples, one random thumb marker each displaced by 30 mm in a random
    direction. ``swap``: the labels of T2 and T3 exchanged over one contiguous burst of 3 % of the
    samples. ``dropout``: T3 lost over a contiguous 8 % of the samples and the gap filled by
    holding its last seen position (what a naive gap fill does).
    """
    m = np.array(markers, dtype=float)
    n = m.shape[0]
    if kind == "spikes":
        k = rng.choice(n, size=max(1, n // 50), replace=False)
        i = rng.integers(3, 6, size=k.size)
        v = rng.normal(size=(k.size, 3))
        m[k, i] += 30.0 * v / np.linalg.norm(v, axis=1, keepdims=True)
    elif kind == "swap":
        length = max(1, int(0.03 * n))
        s = int(rng.integers(n // 5, n - length))
        m[s:s + length, [4, 5]] = m[s:s + length, [5, 4]]
    elif kind == "dropout":
        length = max(1, int(0.08 * n))
        s = int(rng.integers(n // 5, n - length))
        m[s:s + length, 5] = m[s - 1, 5]
    elif kind != "clean":
        raise ValueError(f"Expected a corruption in {CORRUPTIONS}, got {kind!r}")
    return m


def fits(hands: int, samples: int, opts: SearchOptions) -> list[dict]:
    """Every fit of the benchmark: each hand, corruption and cost."""
    rows = []
    for h in range(hands):
        rng = np.random.default_rng(1000 + h)
        hand = random_hand(rng)
        trial, _ = simulate_repetition(hand, rng, PhantomOptions(n_samples=samples),
                                       source=f"hand{h}")
        zh_true, zt_true = hand.model.fe_axis, hand.model.aa_axis
        for kind in CORRUPTIONS:
            markers = corrupt(trial.markers[:, :6], kind, np.random.default_rng(77 + h))
            motion = relative_motion(markers, source=f"hand{h}-{kind}")
            for method in COSTS:
                t0 = time.perf_counter()
                s = search_axes(motion, method=method, options=opts, seed=h)  # type: ignore[arg-type]
                rows.append({"hand": h, "data": kind, "cost": method, "objective": float(s.cost),
                             "fe_err": float(line_angle_deg(s.zh, zh_true)),
                             "aa_err": float(line_angle_deg(s.zt, zt_true)),
                             "seconds": time.perf_counter() - t0, "evaluations": int(s.n_evals)})
    return rows


def table(rows: list[dict], hands: int, samples: int, opts: SearchOptions) -> None:
    print(f"phantom hands: {hands}, samples per repetition: {samples}, search: global "
          f"{opts.grid_per_axis}² covering on {opts.coarse_samples} samples, {opts.polish} "
          f"polished cells")
    print(f"{'data':<9} {'cost':<15} {'FE err mean':>11} {'FE max':>7} {'AA err mean':>11} "
          f"{'AA max':>7}")
    for kind in CORRUPTIONS:
        for method in COSTS:
            e = np.array([(r["fe_err"], r["aa_err"]) for r in rows
                          if r["data"] == kind and r["cost"] == method])
            print(f"{kind:<9} {method:<15} {e[:, 0].mean():11.1f} {e[:, 0].max():7.1f} "
                  f"{e[:, 1].mean():11.1f} {e[:, 1].max():7.1f}")
    for method in COSTS:
        t = [r["seconds"] for r in rows if r["cost"] == method]
        print(f"search time per repetition, {method}: mean {np.mean(t):.2f} s, median "
              f"{np.median(t):.2f} s")


def compare(rows: list[dict], path: Path) -> None:
    """Fit by fit against an earlier run's ``--json`` file."""
    old = {(r["hand"], r["data"], r["cost"]): r for r in json.loads(path.read_text())}
    for method in COSTS:
        pairs = [(r, old[(r["hand"], r["data"], r["cost"])]) for r in rows
                 if r["cost"] == method and (r["hand"], r["data"], r["cost"]) in old]
        if not pairs:
            continue
        d = np.array([(a["objective"] - b["objective"]) / abs(b["objective"]) for a, b in pairs])
        fe = np.array([a["fe_err"] - b["fe_err"] for a, b in pairs])
        aa = np.array([a["aa_err"] - b["aa_err"] for a, b in pairs])
        t = np.array([a["seconds"] / b["seconds"] for a, b in pairs])
        print(f"{method} against {path.name} ({len(pairs)} fits): objective lower in "
              f"{int(np.sum(d < -1e-6))}, higher in {int(np.sum(d > 1e-6))}, the same in "
              f"{int(np.sum(abs(d) <= 1e-6))} (relative change median {np.median(d):+.2g}, "
              f"mean {d.mean():+.2g}, largest rise {d.max():+.3g}); FE error change mean "
              f"{fe.mean():+.2f}°, AA {aa.mean():+.2f}°; time ratio median {np.median(t):.2f}")


def per_evaluation(samples: int, before) -> None:
    """µs per evaluation on one phantom repetition: the robust kernel now and of ``before`` (the
    kernels module of a revision, :func:`_revision.load_kernels`), its numpy
    reference, the anatomy kernel (batches of random tilts, interleaved; min over rounds)."""
    rng = np.random.default_rng(1000)
    hand = random_hand(rng)
    trial, _ = simulate_repetition(hand, rng, PhantomOptions(n_samples=samples))
    m = relative_motion(trial.markers[:, :6])
    w = Weights()
    tilts = np.random.default_rng(0).uniform(-1.5, 1.5, (300, 4))
    now = kernels.RobustTiltKernel(m, np.eye(3), np.eye(3), w, Admissible())
    old = before.RobustTiltKernel(m, np.eye(3), np.eye(3), w, Admissible())
    plain = kernels.TiltObjective(m, np.eye(3), np.eye(3), w, "anatomy", Admissible())
    for f in (now, old, plain):
        f.batch(tilts[:2])
    t: dict[str, list[float]] = {"now": [], "before": [], "anatomy": []}
    for _ in range(7):
        for name, f in (("before", old), ("now", now), ("anatomy", plain)):
            t0 = time.perf_counter()
            f.batch(tilts)
            t[name].append((time.perf_counter() - t0) / tilts.shape[0] * 1e6)
    same = np.max(np.abs(now.batch(tilts) - old.batch(tilts)) / np.abs(old.batch(tilts)))
    zh, zt = np.array([0.1, 0.2, 0.97]), np.array([0.3, -0.1, 0.9])
    t0 = time.perf_counter()
    for _ in range(5):
        robust_terms(m, zh, zt, w)
    t_ref = (time.perf_counter() - t0) / 5 * 1e3
    print(f"per evaluation on {m.n} samples (min of 7 interleaved batches of 300): robust kernel "
          f"{min(t['now']):.0f} µs (before {min(t['before']):.0f} µs, {min(t['before']) / min(t['now']):.2f}x; "
          f"objectives {same:.1g} apart), numpy reference {t_ref:.1f} ms, anatomy kernel "
          f"{min(t['anatomy']):.0f} µs")


def _previous_search(f, motion, make, rng, R_ref_h, R_ref_t, opts):
    """The robust global search before it polished on the subsample first: the covering by the
    robust cost on the subsample, every distinct cell polished on all samples (the published
    methods' global search)."""
    coarse = make(motion.subsample(opts.coarse_samples), None)
    return search_module._global_search(f, coarse, rng, R_ref_h, R_ref_t, grid=opts.grid_per_axis,
                                        polish=opts.polish, tol_x=opts.tol_x, tol_f=opts.tol_f,
                                        max_evals=opts.max_evals)


def speed(seeds: int, before) -> None:
    """Search seconds per repetition (median over seeds, interleaved in one process); ``before``
    is the kernels module of a revision (:func:`_revision.load_kernels`)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _phantoms import phantom_repetitions

    m = phantom_repetitions(11, 4500)[0]
    today_kernel, today_search = kernels.RobustTiltKernel, search_module._robust_global_search
    ways = {"anatomy": ("anatomy", today_kernel, today_search),
            "robust before": ("anatomy-robust", before.RobustTiltKernel, _previous_search),
            "robust, previous search, today's kernel": ("anatomy-robust", today_kernel,
                                                        _previous_search),
            "robust today": ("anatomy-robust", today_kernel, today_search)}
    t: dict[str, list[float]] = {k: [] for k in ways}
    evals: dict[str, list[int]] = {k: [] for k in ways}
    for method, kern, srch in ways.values():  # compile or load everything first
        kernels.RobustTiltKernel, search_module._robust_global_search = kern, srch
        search_axes(m.subsample(300), method=method, seed=0)  # type: ignore[arg-type]
    try:
        for seed in range(seeds):
            for name, (method, kern, srch) in ways.items():
                kernels.RobustTiltKernel, search_module._robust_global_search = kern, srch
                t0 = time.perf_counter()
                r = search_axes(m, method=method, seed=seed)  # type: ignore[arg-type]
                t[name].append(time.perf_counter() - t0)
                evals[name].append(r.n_evals)
    finally:
        kernels.RobustTiltKernel, search_module._robust_global_search = today_kernel, today_search
    plain = float(np.median(t["anatomy"]))
    print(f"search per repetition ({m.n} samples, median of {seeds} seeds, interleaved):")
    for name in ways:
        q = float(np.median(t[name]))
        print(f"  {name:<40} {q:6.2f} s ({q / plain:.1f}x anatomy), evaluations on all samples "
              f"median {int(np.median(evals[name]))}")


HEIDELBERG = Path(__file__).resolve().parent.parent / "tests" / "data" / "heidelberg"


def heidelberg() -> None:
    """docs/robust.md's table of the Heidelberg trials, each movement's two repetitions fitted
    by ``cmcfit fit`` with either cost."""
    print("| trials | cost | verdict | FE/AA/PS RoM ° | skew ° | d mm | rms mm | robust objective "
          "| FE, AA axis vs plain ° | fit time s |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    with tempfile.TemporaryDirectory() as tmp:
        for movement in ("abduction", "flexion"):
            plain = None
            for method in COSTS:
                out = Path(tmp) / f"{movement}-{method}.json"
                cmd = [sys.executable, "-m", "cmcfit", "fit",
                       *(str(HEIDELBERG / f"Thumb_{movement}_trial{i}.csv") for i in (0, 1)),
                       "--map", "preset:qualisys-heidelberg", "--method", method, "-o", str(out)]
                t0 = time.perf_counter()
                subprocess.run(cmd, capture_output=True, text=True, check=True)
                seconds = time.perf_counter() - t0
                m = json.loads(out.read_text(encoding="utf-8"))
                fe, aa = np.asarray(m["fe_axis"]), np.asarray(m["aa_axis"])
                plain = plain or (fe, aa)
                rom = m["rom_deg"]
                objective = (f"{m['objective']['value']:.3f}" if method == "anatomy-robust"
                             else "–")
                print(f"| {movement} 0+1 | {method} | {m['quality']['verdict']} | "
                      f"{rom['fe']:.0f} / {rom['aa']:.0f} / {rom['ps']:.0f} | "
                      f"{m['skew_deg']:.0f} | {m['d_mm']:.1f} | {m['rms_mm']:.2f} | {objective} | "
                      f"{line_angle_deg(fe, plain[0]):.0f}, {line_angle_deg(aa, plain[1]):.0f} | "
                      f"{seconds:.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hands", type=int, default=12)
    ap.add_argument("--samples", type=int, default=1500)
    ap.add_argument("--grid", type=int, default=SearchOptions().grid_per_axis)
    ap.add_argument("--polish", type=int, default=SearchOptions().polish)
    ap.add_argument("--json", type=Path, help="write every fit to this file")
    ap.add_argument("--compare", type=Path, help="an earlier run's --json file")
    ap.add_argument("--timing-samples", type=int, default=4500)
    ap.add_argument("--heidelberg", action="store_true",
                    help="the Heidelberg trials' table instead of the phantoms")
    ap.add_argument("--speed", action="store_true",
                    help="search time per repetition, before and today, instead of the phantoms")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--before", default="ae95912",
                    help="git revision of the robust kernel compared (default: the first "
                         "compiled robust cost)")
    args = ap.parse_args()
    if args.heidelberg:
        heidelberg()
        return
    before = _revision.load_kernels(args.before)
    others = _revision.package_differences(args.before)
    print(f"before: {args.before} ({_revision.commit_of(args.before)[:12]}); "
          f"{len(others)} other files of the package differ from it")
    if args.speed:
        per_evaluation(args.timing_samples, before)
        speed(args.seeds, before)
        return
    opts = SearchOptions(grid_per_axis=args.grid, polish=args.polish)
    rows = fits(args.hands, args.samples, opts)
    table(rows, args.hands, args.samples, opts)
    if args.compare is not None:
        compare(rows, args.compare)
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1))
    per_evaluation(args.timing_samples, before)


if __name__ == "__main__":
    main()
