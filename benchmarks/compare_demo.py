"""Compare two ``cmcfit demo`` output folders: every table file and every model file.

Run: ``python benchmarks/compare_demo.py OLD NEW``. Prints, per table (CSV and Markdown),
whether the bytes are the same, and per model file any key whose value differs once the fields
that are not results (wall times, process id, trial paths) are set aside; then, per approach,
how many hands changed and by how much (from ``hands.csv``: the angle between the old and new
FE and AA axes, and the absolute change of the RoM, d and skew; mean and max over the hands)
and the new verdicts' counts; exits 1 on any difference.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

#: A hand changed when an axis turned, or a RoM or the skew moved, by more than this (degrees),
#: or d by more than ``CHANGED_MM``; any difference at all (last bits) is counted apart.
CHANGED_DEG = 0.01
CHANGED_MM = 0.001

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
    for line in change_lines(old / "study" / "hands.csv", new / "study" / "hands.csv"):
        print(line)
    return 1 if bad else 0


def _rows(path: Path) -> dict[tuple[str, str, str], dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as fh:
        return {(r["subject"], r["side"], r["method"]): r for r in csv.DictReader(fh)}


def _axis_angle(a: dict[str, str], b: dict[str, str], axis: str) -> float:
    u = [float(a[f"{axis}_{k}"]) for k in "xyz"]
    v = [float(b[f"{axis}_{k}"]) for k in "xyz"]
    dot = abs(sum(x * y for x, y in zip(u, v)))
    norm = math.sqrt(sum(x * x for x in u) * sum(y * y for y in v))
    return math.degrees(math.acos(min(1.0, dot / norm)))


#: What is compared per hand: name, unit, how the change is measured.
QUANTITIES = (
    ("FE axis", "deg", lambda a, b: _axis_angle(a, b, "fe")),
    ("AA axis", "deg", lambda a, b: _axis_angle(a, b, "aa")),
    ("RoM FE", "deg", lambda a, b: abs(float(b["rom_fe_deg"]) - float(a["rom_fe_deg"]))),
    ("RoM AA", "deg", lambda a, b: abs(float(b["rom_aa_deg"]) - float(a["rom_aa_deg"]))),
    ("RoM PS", "deg", lambda a, b: abs(float(b["rom_ps_deg"]) - float(a["rom_ps_deg"]))),
    ("d", "mm", lambda a, b: abs(float(b["d_mm"]) - float(a["d_mm"]))),
    ("skew", "deg", lambda a, b: abs(float(b["skew_deg"]) - float(a["skew_deg"]))),
)


def change_lines(old_csv: Path, new_csv: Path) -> list[str]:
    """Per approach: hands changed, and the mean and max change of each quantity over the
    changed hands; then the new verdicts' counts (when ``hands.csv`` has a verdict)."""
    a, b = _rows(old_csv), _rows(new_csv)
    keys = [k for k in a if k in b]
    methods = list(dict.fromkeys(k[2] for k in keys))
    lines = [(f"Hands changed per approach ({len(keys)} hand-approach rows in both; change = "
             "new - old over the changed hands, mean / max):")]
    for method in methods:
        ks = [k for k in keys if k[2] == method]
        changes = {k: [f(a[k], b[k]) for _, _, f in QUANTITIES] for k in ks}
        limit = [CHANGED_MM if unit == "mm" else CHANGED_DEG for _, unit, _ in QUANTITIES]
        changed = [k for k, c in changes.items() if any(v > t for v, t in zip(c, limit))]
        differ = [k for k in ks if any(a[k][c] != b[k][c] for c in a[k] if c in b[k]
                                       and c not in ("verdict", "reasons"))]
        parts = []
        for j, (name, unit, _) in enumerate(QUANTITIES):
            vals = [changes[k][j] for k in changed]
            if vals:
                parts.append(f"{name} {sum(vals) / len(vals):.3g} / {max(vals):.3g} {unit}")
        lines.append(f"  {method:<9} {len(changed)} of {len(ks)} changed (> {CHANGED_DEG:g}° "
                     f"or {CHANGED_MM:g} mm), {len(differ)} differ in any digit of hands.csv"
                     + (": " + ", ".join(parts) if parts else ""))
    verdicts = [r.get("verdict", "") for r in b.values()]
    if any(verdicts):
        lines.append("Verdicts (new):")
        for method in methods:
            vs = [b[k].get("verdict", "") for k in b if k[2] == method]
            codes: dict[str, int] = {}
            for k in b:
                if k[2] == method:
                    for c in filter(None, b[k].get("reasons", "").split(";")):
                        codes[c] = codes.get(c, 0) + 1
            why = ", ".join(f"{c} {n}" for c, n in sorted(codes.items()))
            lines.append(f"  {method:<9} {vs.count('ok')} ok, {vs.count('warning')} warning, "
                         f"{vs.count('unreliable')} unreliable" + (f" ({why})" if why else ""))
    return lines


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), Path(sys.argv[2])))
