"""Weight sensitivity on the 12-hand demo cohort: time of ``hands x draws`` warm refits, and
how often the warm start gives the cold (whole-search) answer.

The cohort is the one ``cmcfit demo`` simulates (6 subjects, both hands, 4500 samples per
repetition, seed 0). Prints the wall and CPU time of the warm run, the sensitivity summary
(the table of docs/sensitivity.md), and for the first ``--check-hands`` hands and
``--check-draws`` draws the largest FE/AA axis difference and cost difference between the warm
and the cold refit.

    python benchmarks/bench_sensitivity.py [--draws 200] [--workers 2] [--out DIR]
                                           [--check-hands 3] [--check-draws 10]
"""

from __future__ import annotations

import argparse
import csv
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from cmcfit.io.manifest import read_manifest
from cmcfit.sensitivity import Ranges, run_sensitivity, summary_markdown, write_outputs
from cmcfit.simulate import PhantomOptions, simulate_cohort


def _axes(row: dict, key: str) -> np.ndarray:
    return np.array([float(row[f"{key}_{c}"]) for c in "xyz"])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--check-hands", type=int, default=3)
    ap.add_argument("--check-draws", type=int, default=10)
    a = ap.parse_args()
    root = a.out or Path(tempfile.mkdtemp(prefix="cmcfit-sens-"))
    phantom = root / "phantom"
    if not (phantom / "study.toml").is_file():
        simulate_cohort(phantom, n_subjects=6, options=PhantomOptions(n_samples=4500), seed=0)
    manifest = read_manifest(phantom / "study.toml")
    ranges = Ranges()
    r = run_sensitivity(manifest, root / "warm", draws=a.draws, ranges=ranges,
                        workers=a.workers)
    write_outputs(r, ranges, 0, "warm")
    print(summary_markdown(r, ranges, 0, "warm"))
    print(f"warm: {len(r.rows)} refits ({r.refitted} in this run) on {a.workers} workers: "
          f"wall {r.wall_s:.1f} s, CPU {r.cpu_s:.1f} s")

    # warm against cold on a few hands and draws (the cold run is the whole search per draw)
    if a.check_hands < 1 or a.check_draws < 1:
        return
    sub = replace(manifest, hands=manifest.hands[:a.check_hands])
    w = run_sensitivity(sub, root / "check-warm", draws=a.check_draws, workers=a.workers)
    t0 = time.perf_counter()
    c = run_sensitivity(sub, root / "check-cold", draws=a.check_draws, workers=a.workers,
                        start="cold")
    cold_s = time.perf_counter() - t0
    fe = [np.degrees(np.arccos(min(1.0, abs(_axes(x, "fe") @ _axes(y, "fe")))))
          for x, y in zip(w.rows, c.rows)]
    aa = [np.degrees(np.arccos(min(1.0, abs(_axes(x, "aa") @ _axes(y, "aa")))))
          for x, y in zip(w.rows, c.rows)]
    dc = [float(x["cost_total"]) - float(y["cost_total"]) for x, y in zip(w.rows, c.rows)]
    same = sum(max(f, g) < 1.0 for f, g in zip(fe, aa))
    print(f"warm vs cold, {a.check_hands} hands x {a.check_draws} draws: {same} of {len(fe)} "
          f"within 1 deg on both axes; largest FE {max(fe):.3f} deg, AA {max(aa):.3f} deg; "
          f"cost warm - cold from {min(dc):+.2e} to {max(dc):+.2e}; cold run {cold_s:.1f} s "
          f"wall, CPU {c.cpu_s:.1f} s (warm {w.wall_s:.1f} s, CPU {w.cpu_s:.1f} s)")
    with open(root / "check-cold" / "warm_vs_cold.csv", "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(["subject", "side", "draw", "fe_deg", "aa_deg", "cost_warm_minus_cold"])
        for x, f, g, d in zip(w.rows, fe, aa, dc):
            out.writerow([x["subject"], x["side"], x["draw"], f, g, d])


if __name__ == "__main__":
    main()
