"""Whole-process timings: first and second fit after set-up, ``cmcfit fit`` against a numpy
implementation of the same search, and the demo with the share of each step.

Run: ``python benchmarks/bench_process.py [--runs 3] [--demo 12,48] [--numpy-runs 1]``. Every
figure is a fresh interpreter (``python -m cmcfit``) of whatever cmcfit the interpreter imports
(set ``PYTHONPATH`` to time another checkout). Prints:

- **set-up**: ``cmcfit warmup`` in an empty cache directory (``CMCFIT_CACHE_DIR``), then the
  first and the second ``cmcfit fit --method anatomy`` of two 4500-sample phantom repetitions in
  that cache;
- **fit against numpy**: ``cmcfit fit --method anatomy`` of one repetition (median of ``--runs``)
  against the same
  command with the compiled objectives replaced by the plain numpy costs
  (``cmcfit.fitting.costs.evaluate``, the reference the kernels are tested against; same search,
  same file, start-up included), and the ratio;
- **demo**: ``cmcfit demo --hands H`` wall time, and its shares: simulation, the study (split into
  the searches, the rest of the fits — cross-validation, locations and angles — and the
  preparation, by the model files' ``search_time_s``, ``elapsed_s`` and ``wall_s``), the report;
  with the CPU time, the load and the sha256 of the study's tables (the check that the answers
  did not move). ``benchmarks/bench_demo.py`` does the same for several checkouts, interleaved,
  and on a cold kernel cache.

A checkout without ``cmcfit warmup`` (before it existed) gets its first fit in an empty
``NUMBA_CACHE_DIR`` instead.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PY = sys.executable

#: What ``--numpy-run`` executes: the CLI with the kernels' objectives replaced by numpy.
_NUMPY_RUN = r'''
import sys
import numpy as np
from cmcfit.fitting import costs, kernels
from cmcfit.fitting.search import tilt_to_axis
from cmcfit.names import BAD_COST, INFEASIBLE


class NumpyTiltObjective:
    """kernels.TiltObjective with costs.evaluate (anatomy only)."""

    def __init__(self, motion, R_ref_h, R_ref_t, weights, method="anatomy", admissible=None, *,
                 literal=False):
        assert method == "anatomy"
        self.motion, self.R_h, self.R_t, self.w = motion, R_ref_h, R_ref_t, weights
        self.adm = admissible if (admissible is not None and admissible.enabled
                                  and not literal) else None
        self.n_evals = 0
        self.best_literal = np.inf
        self.best_literal_tilt = None
        self.last_literal = None

    def _one(self, tilt):
        zh = tilt_to_axis(tilt[:2], self.R_h)
        zt = tilt_to_axis(tilt[2:], self.R_t)
        ev = costs.evaluate(self.motion, zh, zt, self.w, arc=self.adm is not None)
        lit = costs._terms(ev.theta, ev.loc, self.w, arc=False)["total"]
        value = ev.total
        if self.adm is not None:
            v = ev.feasibility.violations(self.adm)
            if v:
                value = INFEASIBLE + sum(v.values())
        return value, lit

    def batch(self, tilts):
        tilts = np.asarray(tilts, dtype=float).reshape(-1, 4)
        self.n_evals += tilts.shape[0]
        pairs = [self._one(t) for t in tilts]
        out = np.array([p[0] for p in pairs])
        lit = np.array([p[1] for p in pairs])
        if lit.shape[0] > 1:
            self.last_literal = lit
        i = 0 if lit.shape[0] == 1 else int(np.argmin(np.where(np.isfinite(lit), lit, np.inf)))
        if lit[i] < self.best_literal:
            self.best_literal, self.best_literal_tilt = float(lit[i]), tilts[i].copy()
        return out

    def __call__(self, tilt):
        v = float(self.batch(tilt)[0])
        return v if np.isfinite(v) else BAD_COST


kernels.TiltObjective = NumpyTiltObjective
from cmcfit.cli import main
main(sys.argv[1:])
'''


def _run(cmd: list, env: dict | None = None) -> float:
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, env=env)
    return time.perf_counter() - t0


def _has_warmup() -> bool:
    r = subprocess.run([PY, "-m", "cmcfit", "warmup", "--help"], capture_output=True,
                       check=False)
    return r.returncode == 0


def setup_fits(data: Path, runs: int) -> None:
    fit = [PY, "-m", "cmcfit", "fit", str(data / "S01_right_rep1.trc"),
           str(data / "S01_right_rep2.trc"), "--map", str(data / "protocol_right.toml"),
           "--method", "anatomy"]
    with tempfile.TemporaryDirectory() as cache:
        if _has_warmup():
            env = dict(os.environ, CMCFIT_CACHE_DIR=cache)
            env.pop("NUMBA_CACHE_DIR", None)
            warm = _run([PY, "-m", "cmcfit", "warmup"], env)
            label = f"cmcfit warmup {warm:.1f} s; then"
        else:
            env = dict(os.environ, NUMBA_CACHE_DIR=cache)
            label = "no warmup command (empty NUMBA_CACHE_DIR);"
        times = [_run(fit + ["-o", str(Path(cache) / f"m{i}.json")], env) for i in range(runs)]
    print(f"set-up: {label} fits {', '.join(f'{t:.2f}' for t in times)} s "
          f"(first / second {times[0] / times[1]:.2f})")


def fit_against_numpy(data: Path, runs: int, numpy_runs: int) -> None:
    # the anatomy cost: the numpy implementation replaces its objective only
    args = ["fit", str(data / "S01_right_rep1.trc"), "--map", str(data / "protocol_right.toml"),
            "--method", "anatomy"]
    _run([PY, "-m", "cmcfit", *args])  # warm the caches
    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as fh:
        fh.write(_NUMPY_RUN)
    kernel, plain = [], []
    try:  # interleaved, so that both see the same load
        for i in range(max(runs, numpy_runs)):
            if i < runs:
                kernel.append(_run([PY, "-m", "cmcfit", *args]))
            if i < numpy_runs:
                plain.append(_run([PY, fh.name, *args]))
    finally:
        os.unlink(fh.name)
    k, n = statistics.median(kernel), statistics.median(plain)
    print(f"cmcfit fit, one 4500-sample repetition, whole process: {k:.2f} s (median of {runs}: "
          f"{', '.join(f'{t:.2f}' for t in kernel)}); numpy implementation {n:.1f} s (median "
          f"of {numpy_runs}, interleaved); "
          f"ratio {k / n:.3f}")


def demo(hands: int, workdir: Path) -> None:
    """One demo run with the shares of its steps (:func:`bench_demo.run_demo`)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_demo import run_demo

    print(run_demo(hands, workdir / f"demo{hands}").line())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--numpy-runs", type=int, default=1)
    ap.add_argument("--demo", default="12,48", help="hand counts of the demo runs ('' for none)")
    ap.add_argument("--skip", default="", help="comma list of setup,numpy to skip")
    args = ap.parse_args()
    where = subprocess.run([PY, "-c", "import cmcfit; print(cmcfit.__file__)"], check=True,
                           capture_output=True, text=True).stdout.strip()
    print(f"cmcfit from {where}")
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "phantom"
        subprocess.run([PY, "-m", "cmcfit", "simulate", str(data), "--samples", "4500",
                        "--seed", "1"], check=True, capture_output=True)
        skip = set(filter(None, args.skip.split(",")))
        if "setup" not in skip:
            setup_fits(data, max(args.runs, 2))
        if "numpy" not in skip:
            fit_against_numpy(data, args.runs, args.numpy_runs)
        for hands in filter(None, args.demo.split(",")):
            demo(int(hands), Path(tmp))


if __name__ == "__main__":
    main()
