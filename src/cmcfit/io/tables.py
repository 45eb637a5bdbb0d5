"""Tables as CSV (full precision, for tools) and Markdown (rounded, for people)."""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path

from cmcfit.io._common import atomic_write_bytes

__all__ = ["read_table", "write_table"]


def _columns(rows: list[dict]) -> list[str]:
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    return cols


def _csv_cell(v: object) -> str:
    if v is None:
        return ""
    if isinstance(v, float):  # numpy floats too: repr(float(v)), not "np.float64(...)"
        return "nan" if math.isnan(v) else repr(float(v))
    return str(v)


def _md_cell(v: object) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        if math.isnan(v):
            return "–"
        return f"{v:.3f}" if abs(v) < 1e4 else f"{v:.4g}"
    return str(v)


def write_table(
    stem: str | os.PathLike,
    rows: list[dict],
    *,
    markdown: bool = True,
    title: str | None = None,
    notes: str | None = None,
) -> Path:
    """Write ``rows`` to ``<stem>.csv`` and (``markdown``) ``<stem>.md``, atomically.

    Columns are the union of the rows' keys in order of first appearance; a missing cell is
    empty. Returns the CSV path.
    """
    stem = Path(stem)
    cols = _columns(rows)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for r in rows:
        w.writerow([_csv_cell(r.get(c)) for c in cols])
    path = stem.with_suffix(".csv")
    atomic_write_bytes(path, buf.getvalue().encode("utf-8"))
    if markdown:
        lines = [f"# {title}", ""] if title else []
        lines.append("| " + " | ".join(cols) + " |")
        lines.append("|" + "|".join("---" for _ in cols) + "|")
        for r in rows:
            lines.append("| " + " | ".join(_md_cell(r.get(c)) for c in cols) + " |")
        if notes:
            lines.append(notes)
        atomic_write_bytes(stem.with_suffix(".md"), ("\n".join(lines) + "\n").encode("utf-8"))
    return path


def read_table(path: str | os.PathLike) -> list[dict[str, str]]:
    """Read a CSV written by :func:`write_table` (cells as strings)."""
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))
