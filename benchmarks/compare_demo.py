"""Compare two ``cmcfit demo`` output folders: every table file and every model file.

Run: ``python benchmarks/compare_demo.py OLD NEW``. Prints, per table (CSV and Markdown),
whether the bytes are the same, and per model file any key whose value differs once the fields
that are not results (wall times, process id, trial paths) are set aside; exits 1 on any
difference.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

NOT_RESULTS = {"elapsed_s", "search_time_s", "wall_s", "pid", "source"}


def _strip(obj):
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in NOT_RESULTS}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def main(old: Path, new: Path) -> int:
    bad = 0
    tables = sorted(p.name for p in (old / "study").iterdir() if p.suffix in (".csv", ".md"))
    for name in tables:
        same = (old / "study" / name).read_bytes() == (new / "study" / name).read_bytes()
        print(("same " if same else "DIFF ") + name)
        bad += not same
    models = sorted((old / "study" / "models").glob("*.json"))
    for p in models:
        a = json.loads(p.read_text())
        b = json.loads((new / "study" / "models" / p.name).read_text())
        keys = [k for k in a if _strip(a.get(k)) != _strip(b.get(k)) and k not in NOT_RESULTS]
        if list(a) != list(b):
            keys.append("(key order)")
        if keys:
            bad += 1
            print(f"DIFF {p.name}: {', '.join(keys)}")
    print(f"{len(tables)} tables and {len(models)} model files compared; {bad} differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), Path(sys.argv[2])))
