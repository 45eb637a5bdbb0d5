"""Start-up cost: ``import cmcfit``, ``cmcfit --help`` and a whole-process one-repetition fit.

Run: ``python benchmarks/bench_startup.py [--runs N]``. Each figure is the median wall time of
``N`` fresh interpreters (after one warm-up run, so that the OS file cache and numba's on-disk
cache are warm), for the cmcfit that the interpreter imports: set ``PYTHONPATH`` to time another
checkout (``PYTHONPATH=/path/to/checkout/src python benchmarks/bench_startup.py``). The fit is
``python -m cmcfit fit`` of one 4500-sample phantom repetition (TRC) with the default search.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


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
        }
        for name, cmd in cases.items():
            med, times = _median_time(cmd, args.runs)
            print(f"  {name:<46} {med:6.3f} s  ({min(times):.3f}-{max(times):.3f})")


if __name__ == "__main__":
    main()
