"""Start-up cost: ``import cmcfit``, ``cmcfit --help`` and a whole-process one-repetition fit.

Run: ``python benchmarks/bench_startup.py [--runs N]``. Each figure is the median wall time of
``N`` fresh interpreters (after one warm-up run, so that the OS file cache and numba's on-disk
cache are warm), for the cmcfit that the interpreter imports: set ``PYTHONPATH`` to time another
checkout (``PYTHONPATH=/path/to/checkout/src python benchmarks/bench_startup.py``). The fit is
``python -m cmcfit fit`` of one 4500-sample phantom repetition (TRC) with the default search.

Then the same fit split into its stages (median over the runs of the wall time between marks
set by a driver that runs the CLI in-process): numpy's import, the CLI's, the fit's modules
(numba and the kernels' module among them), reading and preparing the trial, the first kernel
call (numba loads its typing registries — and with them ``scipy.linalg``, for BLAS — and the
cached machine code), the search, and the rest (locations, verdict, summary); and the import
floor the search cannot go below: ``import numpy, numba, scipy.linalg``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: The in-process driver of the stage split: prints one "stage seconds" line per stage.
_STAGES = r'''
import sys, time
marks = [("start", time.perf_counter())]
def mark(name):
    marks.append((name, time.perf_counter()))
import numpy
mark("import numpy")
from cmcfit.cli import app
mark("import the CLI")
import cmcfit.workflows
mark("import the fit (numba, the kernels' module)")
from cmcfit.fitting import kernels
try:
    from cmcfit.fitting import refit as caller
except ImportError:  # a checkout from before the one refit
    from cmcfit.fitting import fit as caller
search = caller.search_axes
first = [True]
batch = kernels.batch_tilt_costs
def timed_batch(*args):
    if first[0]:
        first[0] = False
        mark("read and prepare the trial")
        out = batch(*args)
        mark("first kernel call (numba registries, scipy.linalg, cached code)")
        return out
    return batch(*args)
def timed_search(*args, **kwargs):
    out = search(*args, **kwargs)
    mark("the search")
    return out
kernels.batch_tilt_costs = timed_batch
caller.search_axes = timed_search
try:
    app.main(sys.argv[1:])
except SystemExit:
    pass
mark("the rest (locations, verdict, summary)")
for (_, a), (name, b) in zip(marks, marks[1:]):
    print(f"{name}\t{b - a}")
'''


def _stages(py: str, fit_args: list[str], runs: int) -> None:
    per: dict[str, list[float]] = {}
    for _ in range(runs + 1):
        out = subprocess.run([py, "-c", _STAGES, *fit_args], check=True, capture_output=True,
                             text=True).stdout
        for line in out.splitlines():
            if "\t" in line:
                name, sec = line.rsplit("\t", 1)
                per.setdefault(name, []).append(float(sec))
    total = 0.0
    print("  cmcfit fit, stages (median of the runs after the first):")
    for name, secs in per.items():
        med = statistics.median(secs[1:])
        total += med
        print(f"    {name:<66} {med:6.3f} s")
    print(f"    {'sum':<66} {total:6.3f} s")


def _median_time(cmd: list[str], runs: int) -> tuple[float, list[float]]:
    subprocess.run(cmd, check=True, capture_output=True)  # warm-up
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7, help="Timed runs per figure.")
    args = parser.parse_args()
    py = sys.executable
    where = subprocess.run([py, "-c", "import cmcfit; print(cmcfit.__file__)"], check=True,
                           capture_output=True, text=True).stdout.strip()
    print(f"cmcfit from {where}; {args.runs} runs each, median (min-max)")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        subprocess.run([py, "-m", "cmcfit", "simulate", str(out), "--samples", "4500"],
                       check=True, capture_output=True)
        trial = min(out.glob("*_right_rep1.trc"))
        protocol = out / "protocol_right.toml"
        cases = {
            "python -c 'import cmcfit'": [py, "-c", "import cmcfit"],
            "python -c 'import cmcfit; cmcfit.fit_hand'":
                [py, "-c", "import cmcfit; cmcfit.fit_hand"],
            "cmcfit --help": [py, "-m", "cmcfit", "--help"],
            "cmcfit fit (one 4500-sample repetition)":
                [py, "-m", "cmcfit", "fit", str(trial), "--map", str(protocol)],
            "python -c pass (interpreter alone)": [py, "-c", "pass"],
            "python -c 'import numpy, numba, scipy.linalg'":
                [py, "-c", "import numpy, numba, scipy.linalg"],
        }
        for name, cmd in cases.items():
            med, times = _median_time(cmd, args.runs)
            print(f"  {name:<46} {med:6.3f} s  ({min(times):.3f}-{max(times):.3f})")
        _stages(py, ["fit", str(trial), "--map", str(protocol)], args.runs)


if __name__ == "__main__":
    main()
