"""The kernels against those of another revision and the numpy robust reference, in one process.

Run: ``python benchmarks/bench_kernels.py [--before 7d21abc] [--rounds 7] [--seeds 5]``. One
thread. Prints:

- µs per anatomy evaluation (batches of 3000 random tilts over the admissible set on a 4500-sample
  phantom repetition, 4395 samples kept) for ``cmcfit.fitting.kernels`` and for the kernels of
  the revision ``--before`` (the kernels of that commit, imported beside
  this checkout's by ``benchmarks/_revision.py``), batches interleaved, CPU time of this
  thread, min and median;
- the same objective values: the largest relative difference over every benchmark phantom set,
  method and admissible setting, and the largest differences of the optima of ``search_axes``
  (anatomy with and without the admissible set, recon3, recon2; the cost, relative, and the
  axes, degrees) with either kernel, against the tolerances of the reproducibility contract
  (axes 0.01°, costs 1e-6 relative);
- µs per robust evaluation by the kernel and ms by the numpy reference, and the largest relative
  difference of the kernel's robust cost from the reference on random candidates;
- search time per repetition (median over seeds) for ``anatomy`` (and its literal-minimum
  search) and ``anatomy-robust``, and their ratio.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _revision
from _phantoms import PHANTOM_SETS, phantom_repetitions

from cmcfit.fitting import kernels
from cmcfit.fitting.costs import Admissible, robust_terms
from cmcfit.fitting.search import search_axes
from cmcfit.options import SearchOptions, Weights
from cmcfit.stats import line_angle_deg


def _per_eval_us(f, tilts) -> float:
    t = time.thread_time()
    f.batch(tilts)
    return (time.thread_time() - t) / tilts.shape[0] * 1e6


def _load() -> str:
    return "load " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def anatomy_speed(m, before, rounds: int) -> None:
    w = Weights()
    tilts = np.random.default_rng(0).uniform(-1.5, 1.5, (3000, 4))
    new = kernels.TiltObjective(m, np.eye(3), np.eye(3), w, "anatomy", Admissible())
    old = before.TiltObjective(m, np.eye(3), np.eye(3), w, "anatomy", Admissible())
    new.batch(tilts[:5])
    old.batch(tilts[:5])
    t_new, t_old = [], []
    for _ in range(rounds):
        t_old.append(_per_eval_us(old, tilts))
        t_new.append(_per_eval_us(new, tilts))
    print(f"anatomy µs/evaluation on {m.n} samples, {rounds} interleaved batches of 3000: "
          f"now min {min(t_new):.1f} median {np.median(t_new):.1f}; before min {min(t_old):.1f} "
          f"median {np.median(t_old):.1f} ({_load()})")


#: The searches the same-answers check runs with either kernel: (method, admissible set on).
SEARCHES = (("anatomy", True), ("anatomy", False), ("recon3", True), ("recon2", True))


def same_answers(before, n_samples: int) -> None:
    w = Weights()
    tilts = np.random.default_rng(1).uniform(-1.5, 1.5, (2000, 4))
    worst = 0.0
    worst_cost = 0.0
    worst_axis = 0.0
    same_evals = True
    for opts in PHANTOM_SETS.values():
        for rep in phantom_repetitions(100, n_samples, reps=2, **opts):
            for method in kernels.METHOD_CODES:
                for adm in (Admissible(), None):
                    a = kernels.TiltObjective(rep, np.eye(3), np.eye(3), w, method, adm)
                    b = before.TiltObjective(rep, np.eye(3), np.eye(3), w, method, adm)
                    x, y = a.batch(tilts), b.batch(tilts)
                    ok = np.isfinite(y) & (y != 0)
                    worst = max(worst, float(np.max(np.abs(x[ok] - y[ok]) / np.abs(y[ok]))))
                    assert np.array_equal(np.isfinite(x), np.isfinite(y))
            for method, adm_on in SEARCHES:
                opts = SearchOptions(admissible=Admissible(enabled=adm_on))
                s_new = search_axes(rep, method=method, seed=3, options=opts)
                with _revision.kernels_as(before):  # the search imports the kernels per call
                    s_old = search_axes(rep, method=method, seed=3, options=opts)
                worst_cost = max(worst_cost, abs(s_new.cost - s_old.cost) / abs(s_old.cost))
                worst_axis = max(worst_axis, float(line_angle_deg(s_new.zh, s_old.zh)),
                                 float(line_angle_deg(s_new.zt, s_old.zt)))
                same_evals = same_evals and s_new.n_evals == s_old.n_evals
    names = ", ".join(m if a else f"{m} literal" for m, a in SEARCHES)
    print(f"objective values, now against before, over {len(PHANTOM_SETS)} phantom sets x 2 "
          f"repetitions x 3 methods x admissible on/off x 2000 tilts: largest relative "
          f"difference {worst:.3g}; searches ({names}) with either kernel: optima differ by at "
          f"most {worst_cost:.3g} (cost, relative; tolerance 1e-6) and {worst_axis:.3g}° "
          f"(axes; tolerance 0.01°), evaluation counts "
          f"{'the same' if same_evals else 'not all the same'}")


def robust_speed(m, rounds: int) -> None:
    w = Weights()
    rng = np.random.default_rng(2)
    axes = [(rng.normal(size=3), rng.normal(size=3)) for _ in range(40)]
    worst = 0.0
    for zh, zt in axes:
        ref = robust_terms(m, zh, zt, w)["total"]
        got = kernels.robust_cost_terms(m, zh, zt, w)["total"]
        worst = max(worst, abs(got - ref) / abs(ref))
    tilts = np.random.default_rng(0).uniform(-1.5, 1.5, (300, 4))
    f = kernels.RobustTiltKernel(m, np.eye(3), np.eye(3), w, Admissible())
    f.batch(tilts[:2])
    t_k = [_per_eval_us(f, tilts) for _ in range(rounds)]
    t_n = []
    for zh, zt in axes[:10]:
        t = time.perf_counter()
        robust_terms(m, zh, zt, w)
        t_n.append((time.perf_counter() - t) * 1e3)
    print(f"robust per evaluation on {m.n} samples: kernel min {min(t_k):.0f} median "
          f"{np.median(t_k):.0f} µs; numpy reference median {np.median(t_n):.2f} ms; kernel "
          f"against reference: largest relative difference {worst:.2g} over {len(axes)} "
          f"candidates")


def search_speed(m, seeds: int) -> None:
    plain, lit, robust = [], [], []
    for s in range(seeds):
        r = search_axes(m, seed=s)
        plain.append(r.elapsed_s)
        lit.append(r.literal_time_s)
        t = time.perf_counter()
        search_axes(m, method="anatomy-robust", seed=s)
        robust.append(time.perf_counter() - t)
    p, q = float(np.median(plain)), float(np.median(robust))
    print(f"search per repetition ({m.n} samples, median of {seeds} seeds, interleaved): anatomy "
          f"{p:.2f} s (literal-minimum search {np.median(lit):.2f} s, "
          f"{np.median(lit) / p:.0%}), anatomy-robust {q:.2f} s ({q / p:.1f}x)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default="7d21abc", help="git revision of the kernels compared")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--check-samples", type=int, default=1500,
                    help="samples per repetition of the same-answers check")
    args = ap.parse_args()
    before = _revision.load_kernels(args.before)
    others = _revision.package_differences(args.before)
    print(f"before: {args.before} ({_revision.commit_of(args.before)[:12]}); other files of the "
          f"package that differ from it: {', '.join(others) if others else 'none'}")
    m = phantom_repetitions(11, 4500)[0]
    anatomy_speed(m, before, args.rounds)
    robust_speed(m, args.rounds)
    search_speed(m, args.seeds)
    same_answers(before, args.check_samples)


if __name__ == "__main__":
    main()
