"""Native against portable code generation: the reproducibility contract measured.

Run: ``python benchmarks/compare_targets.py [--hands 12] [--keep DIR] [--targets native,generic]``.

Each target runs in its own processes with its own kernel cache (``NUMBA_CPU_NAME=generic`` is
numba's portable x86-64 code, which rounds like another CPU; ``native`` is this CPU):

1. the reference fits of ``tests/data/reproducibility`` (every search method on a small phantom
   cohort, default settings) and the golden fits of ``tests/data/golden`` (the literal published
   problem, admissible off);
2. ``cmcfit demo --no-figures`` (the 12-hand phantom cohort, the manifest's default approaches:
   the published four and ``hybrid``; the tables).

Then prints, for the fits and for the demo's model files, the largest difference of each kind
(axis, angle, length, rms, cost, other) against its tolerance (``cmcfit.reproducibility``), the
verdicts of both targets, the largest difference of every numeric column of ``hands.csv``, and
whether every table is equal to its printed precision. Exits 1 on a breach of the contract.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cmcfit.reproducibility import compare_models, compare_tables, largest_differences

ROOT = Path(__file__).resolve().parents[1]

_FITS = r"""
import json, sys, tempfile
from pathlib import Path
sys.path.insert(0, sys.argv[2])
import make_reference
import cmcfit
from cmcfit.fitting.costs import Admissible
from cmcfit.simulate import PhantomOptions
out = Path(sys.argv[1])
with tempfile.TemporaryDirectory() as tmp:
    folder = Path(tmp).resolve()
    cohort = make_reference.phantom(folder)
    for case in make_reference.CASES:
        data = make_reference.fit(folder, cohort, case)
        (out / f"repro_{make_reference.name(case)}.json").write_text(json.dumps(data))
with tempfile.TemporaryDirectory() as tmp:
    folder = Path(tmp).resolve()
    ph = cmcfit.simulate_cohort(folder, n_subjects=1, seed=5,
                                options=PhantomOptions(n_samples=1200))
    hands = {h["side"]: h for h in ph["hands"]}
    for side in ("right", "left"):
        for method, search in (("anatomy", "global"), ("anatomy", "paper"),
                               ("constant", "global"), ("recon3", "global")):
            opts = cmcfit.SearchOptions(kind=search, restarts=3,
                                        admissible=Admissible(enabled=False))
            r = cmcfit.fit_hand([folder / t for t in hands[side]["trials"]],
                                marker_map=folder / f"protocol_{side}.toml", method=method,
                                options=opts, seed=11)
            text = json.dumps(r.to_dict()).replace(str(folder), "<data>")
            (out / f"golden_{side}_{method}_{search}.json").write_text(text)
"""


def _env(target: str, cache: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CPU_NAME", "NUMBA_CACHE_DIR")}
    env["CMCFIT_CACHE_DIR"] = str(cache)
    env["PYTHONPATH"] = str(ROOT / "src")
    if target != "native":
        env["NUMBA_CPU_NAME"] = target
    return env


def _run(target: str, work: Path, hands: int) -> dict[str, float]:
    """Warm-up, the fits and the demo of one target into ``work/target``; seconds per step."""
    out = work / target
    (out / "fits").mkdir(parents=True, exist_ok=True)
    env = _env(target, work / f"cache-{target}")
    py = sys.executable
    times = {}
    for step, cmd in (
        ("warmup", [py, "-m", "cmcfit", "warmup"]),
        ("fits", [py, "-c", _FITS, str(out / "fits"), str(ROOT / "tests/data/reproducibility")]),
        ("demo", [py, "-m", "cmcfit", "demo", str(out / "demo"), "--hands", str(hands),
                  "--no-figures"]),
    ):
        t = time.perf_counter()
        subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
        times[step] = time.perf_counter() - t
    return times


def _load(path: Path, folder: Path) -> dict:
    return json.loads(path.read_text().replace(str(folder), "<out>"))


def _models(a: Path, b: Path, pairs: list[tuple[Path, Path]], label: str) -> int:
    worst: dict[str, tuple[float, float, str]] = {}
    breaches = 0
    verdicts_a: dict[str, int] = {}
    verdicts_b: dict[str, int] = {}
    differ = 0
    for pa, pb in pairs:
        x, y = _load(pa, a), _load(pb, b)
        for br in compare_models(x, y):
            breaches += 1
            print(f"  BREACH {pa.name}{br}")
        for kind, (d, lim, path) in largest_differences(x, y).items():
            old = worst.get(kind)
            if old is None or d / (lim or 1.0) > old[0] / (old[1] or 1.0):
                worst[kind] = (d, lim, f"{pa.stem}:{path}")
        va, vb = x.get("quality", {}).get("verdict"), y.get("quality", {}).get("verdict")
        verdicts_a[str(va)] = verdicts_a.get(str(va), 0) + 1
        verdicts_b[str(vb)] = verdicts_b.get(str(vb), 0) + 1
        differ += x != y
    print(f"{label}: {len(pairs)} model files, {differ} differ in any digit, {breaches} breaches")
    for kind in ("axis", "angle", "length", "rms", "cost", "other", "mismatch"):
        if kind in worst:
            d, lim, path = worst[kind]
            print(f"  {kind:<8} largest {d:.3g} (tolerance {lim:.3g}) at {path}")
    print(f"  verdicts: {verdicts_a} against {verdicts_b}")
    return breaches


def _hands_columns(a: Path, b: Path) -> None:
    with a.open(newline="") as fa, b.open(newline="") as fb:
        ra, rb = list(csv.DictReader(fa)), list(csv.DictReader(fb))
    print(f"hands.csv: {len(ra)} rows; largest difference per numeric column:")
    cols = [c for c in ra[0] if c not in ("subject", "side", "method", "verdict", "reasons")]
    parts = []
    for c in cols:
        try:
            d = max(abs(float(x[c]) - float(y[c])) for x, y in zip(ra, rb))
        except ValueError:
            continue
        parts.append(f"{c} {d:.2g}")
    for i in range(0, len(parts), 6):
        print("  " + ", ".join(parts[i:i + 6]))
    same = sum(x["verdict"] == y["verdict"] and x["reasons"] == y["reasons"]
               for x, y in zip(ra, rb))
    print(f"  verdict and reasons equal in {same} of {len(ra)} rows")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hands", type=int, default=12)
    ap.add_argument("--targets", default="native,generic")
    ap.add_argument("--keep", type=Path, help="write the runs here (default: a temporary folder)")
    args = ap.parse_args()
    t1, t2 = args.targets.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        work = (args.keep or Path(tmp)).resolve()
        for t in (t1, t2):
            times = _run(t, work, args.hands)
            print(f"{t}: " + ", ".join(f"{k} {v:.1f} s" for k, v in times.items()))
        a, b = work / t1, work / t2
        bad = 0
        fits = sorted((a / "fits").glob("*.json"))
        bad += _models(a, b, [(p, b / "fits" / p.name) for p in fits],
                       f"reference and golden fits, {t1} against {t2}")
        demo = sorted((a / "demo" / "study" / "models").glob("*.json"))
        bad += _models(a, b, [(p, b / "demo" / "study" / "models" / p.name) for p in demo],
                       f"demo ({args.hands} hands) model files")
        _hands_columns(a / "demo" / "study" / "hands.csv", b / "demo" / "study" / "hands.csv")
        tables = sorted(p for p in (a / "demo" / "study").iterdir()
                        if p.suffix in (".csv", ".md"))
        for p in tables:
            q = b / "demo" / "study" / p.name
            same = p.read_bytes() == q.read_bytes()
            diffs = compare_tables(q.read_text(), p.read_text(), name=p.name)
            bad += len(diffs)
            state = "byte-identical" if same else (
                "equal to printed precision" if not diffs else f"{len(diffs)} cells differ")
            print(f"table {p.name}: {state}")
            for line in diffs[:5]:
                print("  " + line)
    print("contract holds" if not bad else f"{bad} breaches of the contract")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
