"""Structure counts of the package: what a change of its layout is held against.

Run: ``python benchmarks/structure.py [--before REV]``. For this checkout, and for the package of
the revision ``--before`` (extracted with ``git archive`` into a temporary folder), prints:

- the largest modules of ``src/cmcfit`` (lines);
- branches on a method's name outside ``cmcfit/names.py`` (``== "anatomy"``, ``in ("recon2", …)``
  and the like), where the method registry (``fitting/methods.py``) should be the one place;
- default refills (``x or SomeOptions()``, ``… if x is None else Weights()``): a setting filled
  again by a layer instead of once in the fit's spec;
- conversions of the σ2 weight from degrees to radians (``radians(….sigma_ps_deg)``);
- files that name the ``sigma_ps_deg`` weight.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _revision

_METHODS = "anatomy|constant|recon3|recon2|anatomy-robust|hybrid"
PATTERNS = {
    "method-name branches outside names.py": re.compile(
        rf'(==|!=) *"({_METHODS})"|(not )?in \("({_METHODS})"|\{{"({_METHODS})": "'),
    "default refills": re.compile(
        r"\bor [A-Za-z]*(Options|Weights|Thresholds|Admissible|Ranges|Reference)\(\)"
        r"|is None else [A-Za-z]*(Options|Weights|Thresholds)\(\)"),
    "deg→rad conversions of σ2": re.compile(r"radians\([a-z_.]*sigma_ps_deg\)"),
}


def counts(src: Path) -> dict[str, object]:
    files = sorted(src.rglob("*.py"))
    out: dict[str, object] = {}
    sizes = sorted(((len(p.read_text().splitlines()), str(p.relative_to(src))) for p in files),
                   reverse=True)
    out["largest modules"] = ", ".join(f"{name} {n}" for n, name in sizes[:3])
    for label, pattern in PATTERNS.items():
        hits = 0
        for p in files:
            if label.startswith("method") and p.name == "names.py" and p.parent == src:
                continue
            hits += sum(1 for line in p.read_text().splitlines() if pattern.search(line))
        out[label] = hits
    out["files naming sigma_ps_deg"] = sum("sigma_ps_deg" in p.read_text() for p in files)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", default=None, help="git revision to count as well")
    args = ap.parse_args()
    now = counts(_revision.REPO / "src" / "cmcfit")
    before = None
    if args.before:
        with tempfile.TemporaryDirectory(prefix="cmcfit-structure-") as tmp:
            archive = subprocess.run(["git", "-C", str(_revision.REPO), "archive",
                                      _revision.commit_of(args.before), "src"], check=True,
                                     capture_output=True).stdout
            subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
            before = counts(Path(tmp) / "src" / "cmcfit")
    for key, value in now.items():
        line = f"{key:40s} now: {value}"
        if before is not None:
            line += f"   before ({args.before}): {before[key]}"
        print(line)


if __name__ == "__main__":
    main()
