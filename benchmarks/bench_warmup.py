"""``cmcfit warmup`` on a cold cache: this checkout against another revision, alternately.

Run: ``python benchmarks/bench_warmup.py [--before 7d21abc] [--rounds 3]``. The package of the
revision ``--before`` is extracted (``git archive``) into a temporary folder; each round runs
``python -m cmcfit warmup`` once with each package (``PYTHONPATH``), in a fresh empty
``CMCFIT_CACHE_DIR``, one thread, the order alternating from round to round. Prints the seconds
the command reports and its wall time, each run with the load average, then min and median of
either, and the CPU time of the command and of the processes it started (a cold warm-up
compiles in two processes on a machine with two cores or more).
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _revision

REPO = _revision.REPO


def _extract(rev: str, into: Path) -> Path:
    archive = subprocess.run(["git", "-C", str(REPO), "archive", _revision.commit_of(rev), "src"],
                             check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into / "src"


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _warmup(src: Path, cache: Path) -> tuple[float, float, float]:
    env = {**os.environ, "PYTHONPATH": str(src), "CMCFIT_CACHE_DIR": str(cache),
           "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    env.pop("NUMBA_CACHE_DIR", None)
    t = time.perf_counter()
    cpu = _children_cpu()
    out = subprocess.run([sys.executable, "-m", "cmcfit", "warmup"], env=env, check=True,
                         capture_output=True, text=True).stdout
    wall = time.perf_counter() - t
    cpu = _children_cpu() - cpu  # the command's, and its second compiling process's
    m = re.search(r"compiled in ([0-9.]+) s", out)
    if m is None:
        raise RuntimeError(f"not a cold compile: {out!r}")
    return float(m.group(1)), wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default="7d21abc", help="git revision compared")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="cmcfit-warmup-") as tmp:
        root = Path(tmp)
        (root / "before").mkdir()
        sources = {"before": _extract(args.before, root / "before"), "now": REPO / "src"}
        runs: dict[str, list[tuple[float, float, float]]] = {"before": [], "now": []}
        for r in range(args.rounds):
            order = ("before", "now") if r % 2 == 0 else ("now", "before")
            for which in order:
                cache = root / f"cache-{which}-{r}"
                load = os.getloadavg()[0]
                seconds, wall, cpu = _warmup(sources[which], cache)
                runs[which].append((seconds, wall, cpu))
                print(f"round {r + 1} {which:6s}: {seconds:5.1f} s reported, {wall:5.1f} s wall, "
                      f"{cpu:5.1f} s CPU (load {load:.2f} before, {os.getloadavg()[0]:.2f} "
                      "after)", flush=True)
    for which, vals in runs.items():
        rep = [v[0] for v in vals]
        print(f"{which:6s}: reported min {min(rep):.1f} median {np.median(rep):.1f} s; wall min "
              f"{min(v[1] for v in vals):.1f} s; CPU median {np.median([v[2] for v in vals]):.1f} s")
    ratio = np.median([v[0] for v in runs["now"]]) / np.median([v[0] for v in runs["before"]])
    print(f"now / before (medians): {ratio:.2f}")


if __name__ == "__main__":
    main()
