"""The demo's throughput: ``cmcfit demo --hands H`` wall time and the share of each step.

Run: ``python benchmarks/bench_demo.py [--hands 12,48] [--src DIR ...] [--rounds 1] [--cold]
[--workers N]``. Every figure is a fresh interpreter (``python -m cmcfit demo`` in an empty
folder). With several ``--src`` (the ``src`` folders of checkouts to compare, e.g. an export of
an older commit), the runs are interleaved — round by round, hand count by hand count, one run of
each checkout in turn — so that all see the same load; each checkout gets its own kernel cache
(``CMCFIT_CACHE_DIR``), warmed by ``cmcfit warmup`` before the first run. Without ``--src`` the
cmcfit that the interpreter imports is timed.

Per run it prints the wall time and its steps, from the time each line of the demo's output
arrives:

- **simulate**: the phantom cohort written;
- **study**: the fits on the workers, split by the model files' timings (summed over the
  workers) into the searches (``search_time_s``), the rest of each fit (``elapsed_s`` less the
  searches: the joint fit, the cross-validation, the locations and angles of the model, the
  verdict) and the preparation of the task (``wall_s`` less ``elapsed_s``: conditioning and
  relative motion); what is left of the study's wall time after the fits (summed / workers) is
  the parent's own work (reading the trials is in the jobs: in "prepare");
- **report**: the page and the figures (``Writing the report`` to the end);
- the CPU time of the whole demo (its process and every worker), the machine's load average
  before and after, and the sha256 of the study's tables (CSV and Markdown: the check that the
  answers did not move).

``--cold`` also runs each demo on an empty kernel cache: the compile share is the difference
of the two studies' wall times, and the count of first-run lines ("compiling the kernels") in
the output says how many processes compiled.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

PY = sys.executable


@dataclass
class DemoRun:
    """One timed demo (seconds)."""

    hands: int
    wall: float
    simulate: float
    study: float
    report: float
    search: float
    rest_of_fit: float
    prepare: float
    workers: int
    tables: str
    compile_lines: int
    load: tuple[float, float]
    cpu: float

    def line(self, label: str = "") -> str:
        fits = self.search + self.rest_of_fit + self.prepare
        per_worker = fits / max(self.workers, 1)

        def pc(x: float) -> str:
            return f"{x / fits:.0%}" if fits else "–"

        return (f"{label}demo {self.hands} hands: {self.wall:.1f} s wall = simulate "
                f"{self.simulate:.1f} + study {self.study:.1f} (fits {fits:.0f} s over "
                f"{self.workers} workers: search {pc(self.search)}, rest of the fit "
                f"{pc(self.rest_of_fit)}, prepare {pc(self.prepare)}; idle or parent "
                f"{max(self.study - per_worker, 0.0):.1f}) + report {self.report:.1f}; "
                f"CPU {self.cpu:.0f} s; load {self.load[0]:.1f}->{self.load[1]:.1f}; "
                f"tables {self.tables}"
                + (f"; {self.compile_lines} first-run line(s)" if self.compile_lines else ""))


def tables_hash(study: Path) -> str:
    """sha256 (16 hex digits) of the study's tables, CSV and Markdown, by name."""
    h = hashlib.sha256()
    for p in sorted(study.iterdir()):
        if p.suffix in (".csv", ".md"):
            h.update(p.name.encode() + p.read_bytes())
    return h.hexdigest()[:16]


def run_demo(hands: int, out: Path, env: dict | None = None,
             workers: int | None = None) -> DemoRun:
    """Run ``cmcfit demo out --hands hands`` in a fresh interpreter and time its steps."""
    cmd = [PY, "-m", "cmcfit", "demo", str(out), "--hands", str(hands)]
    if workers:
        cmd += ["--workers", str(workers)]
    load0 = os.getloadavg()[0]
    cpu0 = _children_cpu()
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env)
    marks: dict[str, float] = {}
    n_workers = workers or os.cpu_count() or 1
    lines = []
    assert proc.stdout is not None
    for line in proc.stdout:
        lines.append(line)
        now = time.perf_counter() - t0
        if line.startswith("Fitting them"):
            marks["study"] = now
            if " on " in line and " worker(s)" in line:
                n_workers = int(line.split(" on ")[-1].split()[0])
        elif line.startswith("Writing the report"):
            marks["report"] = now
    proc.wait()
    wall = time.perf_counter() - t0
    if proc.returncode:
        raise SystemExit(f"demo failed ({proc.returncode}):\n{''.join(lines[-20:])}")
    search = fit = task = 0.0
    for p in (out / "study" / "models").glob("*.json"):
        d = json.loads(p.read_text())
        fit += float(d.get("elapsed_s", 0.0))
        task += float(d.get("study", {}).get("wall_s", 0.0))
        search += sum(float(r.get("search_time_s", 0.0)) for r in d.get("repetitions", []))
    return DemoRun(hands=hands, wall=wall, simulate=marks["study"],
                   study=marks["report"] - marks["study"], report=wall - marks["report"],
                   search=search, rest_of_fit=fit - search, prepare=max(task - fit, 0.0),
                   workers=n_workers, tables=tables_hash(out / "study"),
                   compile_lines=sum("compiling the kernels" in x for x in lines),
                   load=(load0, os.getloadavg()[0]), cpu=_children_cpu() - cpu0)


def _children_cpu() -> float:
    """CPU time (user + system) of the finished child processes (and theirs), s."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _env(src: Path | None, cache: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["CMCFIT_CACHE_DIR"] = str(cache)
    if src is not None:
        env["PYTHONPATH"] = str(src)
    return env


def _where(env: dict) -> str:
    return subprocess.run([PY, "-c", "import cmcfit; print(cmcfit.__file__)"], check=True,
                          capture_output=True, text=True, env=env).stdout.strip()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hands", default="12,48", help="hand counts, comma-separated")
    ap.add_argument("--src", action="append", type=Path, default=[],
                    help="src folder of a checkout to time (repeat to interleave several)")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--cold", action="store_true",
                    help="also run each demo on an empty kernel cache")
    ap.add_argument("--keep", type=Path, default=None,
                    help="write the demos' folders here and keep them (default: a temporary "
                         "folder)")
    ap.add_argument("--cache-root", type=Path, default=None,
                    help="where the warm caches of the checkouts live (default: a temporary "
                         "folder; a folder kept between runs saves the warm-ups)")
    args = ap.parse_args()
    hand_counts = [int(h) for h in args.hands.split(",") if h]
    srcs: list[Path | None] = [s.resolve() for s in args.src] or [None]
    with tempfile.TemporaryDirectory() as tmp:
        root = args.cache_root or Path(tmp) / "caches"
        envs = []
        for i, src in enumerate(srcs):
            key = hashlib.sha256(str(src).encode()).hexdigest()[:8]
            env = _env(src, root / f"warm-{key}")
            t0 = time.perf_counter()
            subprocess.run([PY, "-m", "cmcfit", "warmup"], check=True, capture_output=True,
                           env=env)
            print(f"[{i}] cmcfit from {_where(env)}; warm-up {time.perf_counter() - t0:.1f} s",
                  flush=True)
            envs.append(env)
        for r in range(args.rounds):
            for hands in hand_counts:
                for i, env in enumerate(envs):
                    out = (args.keep or Path(tmp)) / f"r{r}-h{hands}-s{i}"
                    run = run_demo(hands, out, env, args.workers)
                    print(run.line(f"[{i}] round {r + 1}: "), flush=True)
                    if args.cold:
                        cold_env = dict(env, CMCFIT_CACHE_DIR=str(Path(tmp) / f"cold-{out.name}"))
                        cold = run_demo(hands, Path(tmp) / f"{out.name}-cold", cold_env,
                                        args.workers)
                        print(cold.line(f"[{i}] round {r + 1}, cold cache: ")
                              + f"; compile share {cold.study - run.study:.1f} s of the study",
                              flush=True)


if __name__ == "__main__":
    main()
