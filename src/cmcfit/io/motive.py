"""Read OptiTrack Motive CSV exports (the multi-row header), called by the CSV reader.

Layout (Motive 1.x–3.x, "Markers" export option; blank cells are gaps)::

    Format Version,1.23,Take Name,T1,Capture Frame Rate,120.000000,Export Frame Rate,120.000000,
        ...,Length Units,Millimeters,Coordinate Space,Global
    <blank line>
    ,Type,,Marker,Marker,Marker,Rigid Body,...
    ,Name,,Hand:CMC1,Hand:CMC1,Hand:CMC1,Hand,...
    ,ID,,1,1,1,...
    ,,,Position,Position,Position,Rotation,...
    Frame,Time (Seconds),TimeCode,X,Y,Z,X,Y,Z,W,...
    0,0.000000,...,12.5,40.1,-3.2,...

The rows between the first line and the ``Frame`` row are found by their content (a row naming
``Marker`` or ``Rigid Body`` types, the names below it, a row of ``Position``/``Rotation``),
wherever Motive puts their own titles ("Type", "Name", "ID"), and with or without a TimeCode
column. Only the measured markers (type ``Marker``) are read, as (X, Y, Z) position triples;
rigid-body poses, "Rigid Body Marker" and "Bone Marker" columns (where Motive expects a marker,
not where it saw one) and quality columns are skipped, and said in the log. Rate from
``Export Frame Rate`` (else ``Capture Frame Rate``, else the Time column); unit from ``Length
Units`` (Motive's default, metres, with a warning when the line is missing). A damaged row
(fewer or more cells than the ``Frame`` row, a cell that is not a number, a last row cut off at
the end of the file) is dropped with a warning, and a file with more than a few is refused
(:func:`cmcfit.io._common.read_rows`).
"""

from __future__ import annotations

import csv
import logging
import math
from pathlib import Path

import numpy as np

from cmcfit.errors import InputError
from cmcfit.io._common import (
    check_expansion,
    check_has_data,
    parse_number,
    read_rows,
    to_mm,
    unit_scale,
    zero_gaps,
)
from cmcfit.io.trial import Trial, printable

__all__ = ["is_motive", "read_motive_text"]

logger = logging.getLogger(__name__)

_MEASURED = "marker"
_TYPES = {"marker", "rigid body", "rigid body marker", "bone", "bone marker", "skeleton"}


def is_motive(first_line: str) -> bool:
    """True if a CSV file's first line is a Motive export's ``Format Version,...`` line."""
    return first_line.lstrip("\ufeff").strip().lower().startswith("format version,")


def _row(path: Path, lineno: int, line: str) -> list[str]:
    try:
        return [c.strip() for c in next(csv.reader([line], strict=True))]
    except (csv.Error, StopIteration) as exc:
        raise InputError(path, f"line {lineno}: not a CSV row ({exc})") from None


def _cells(line: str) -> list[str]:
    """The stripped cells of a data row; a ValueError for a row that is not CSV."""
    try:
        return [c.strip() for c in next(csv.reader([line], strict=True))]
    except csv.Error as exc:
        raise ValueError(str(exc)) from None


def read_motive_text(path: Path, text: str, lines: list[str], *, zero_is_gap: bool) -> Trial:
    """Parse the lines of a Motive CSV export (layout in the module docstring).

    Returns
    -------
    Trial
        Measured markers (n_samples, n_markers, 3), lab frame, mm, NaN for gaps;
        ``meta["header"]`` the first line's key/value pairs.

    Raises
    ------
    InputError
        If there is no ``Frame`` row, no type row, no measured marker, a rate that is not
        positive, a cell that is not a number or no data rows.
    """
    first = _row(path, 1, lines[0].lstrip("\ufeff"))
    header = {first[i]: first[i + 1] for i in range(0, len(first) - 1, 2) if first[i]}
    titles_at = next(
        (i for i in range(1, len(lines)) if lines[i].split(",", 1)[0].strip().lower() == "frame"),
        None,
    )
    if titles_at is None:
        raise InputError(path, "Motive CSV without a 'Frame,Time,...' column row")
    block = [_row(path, i + 1, lines[i]) for i in range(1, titles_at) if lines[i].strip()]
    titles = _row(path, titles_at + 1, lines[titles_at])
    width = len(titles)

    def find(test) -> list[str] | None:
        for cells in block:
            if test({c.lower() for c in cells if c}):
                return cells + [""] * (width - len(cells))
        return None

    types = find(lambda s: bool(s & _TYPES))
    kinds = find(lambda s: "position" in s)
    if types is None or kinds is None:
        raise InputError(
            path, "Motive CSV header has no Type row (Marker, Rigid Body, ...) or no Position row"
        )
    names_row = None
    for k, cells in enumerate(block):
        padded = cells + [""] * (width - len(cells))
        if padded == types and k + 1 < len(block):
            names_row = block[k + 1] + [""] * (width - len(block[k + 1]))
            break
    if names_row is None:
        raise InputError(path, "Motive CSV header has no Name row below the Type row")

    labels: list[str] = []
    columns: list[int] = []
    skipped: dict[str, int] = {}
    j = 0
    while j < width:
        kind = types[j].lower()
        if (
            kind == _MEASURED
            and kinds[j].lower() == "position"
            and titles[j].upper() == "X"
            and j + 2 < width
            and [t.upper() for t in titles[j + 1 : j + 3]] == ["Y", "Z"]
            and names_row[j] == names_row[j + 1] == names_row[j + 2]
        ):
            labels.append(printable(names_row[j]) or f"marker{len(labels) + 1}")
            columns.extend([j, j + 1, j + 2])
            j += 3
            continue
        if kind in _TYPES and kind != _MEASURED:
            skipped[types[j]] = skipped.get(types[j], 0) + 1
        j += 1
    if not labels:
        found = sorted({t for t in types if t.lower() in _TYPES})
        raise InputError(
            path,
            f"Motive CSV holds no measured markers (type 'Marker'; found {', '.join(found)}); "
            "export with the Markers option",
        )
    if skipped:
        logger.info(
            "%s: skipped Motive columns that are not measured markers: %s",
            path,
            ", ".join(f"{k} ({v})" for k, v in skipped.items()),
        )

    lower = {k.lower(): v for k, v in header.items()}
    units_text = lower.get("length units")
    if units_text is None:
        logger.warning("%s: no 'Length Units' in the Motive header; assuming metres", path)
        units_text = "Meters"
    mm_per_unit = unit_scale(path, units_text)
    time_col = next((i for i, t in enumerate(titles) if t.lower().startswith("time")), None)
    check_expansion(path, (len(lines) - titles_at) * len(columns), len(text))

    read = [time_col, *columns] if time_col is not None else list(columns)
    data = read_rows(path, lines, titles_at + 1, width=width, columns=read, split=_cells,
                     terminated=text.endswith(("\n", "\r")),
                     required=() if time_col is None else (time_col,))
    if not data.linenos:
        raise InputError(path, "no data rows")
    values = data.values[:, 1:] if time_col is not None else data.values
    markers = np.ascontiguousarray(values).reshape(len(data.linenos), len(labels), 3)
    times = data.values[:, 0] if time_col is not None else None
    n_zero = zero_gaps(path, markers) if zero_is_gap else 0
    markers = to_mm(path, markers, mm_per_unit)

    rate_hz: float | None = None
    for key in ("export frame rate", "capture frame rate"):
        if key in lower:
            rate_hz = parse_number(path, 1, lower[key], key)
            if not math.isfinite(rate_hz) or rate_hz <= 0:
                raise InputError(path, f"{key} must be positive, got {lower[key]!r}")
            break
    time_s = np.ascontiguousarray(times) if times is not None else None
    if time_s is not None and not np.isfinite(time_s).all():
        raise InputError(path, "the Time column holds a value that is not finite")
    if rate_hz is None:
        if time_s is None:
            raise InputError(path, "Motive CSV with no frame rate and no Time column")
        from cmcfit.io._common import rate_from_times

        rate_hz = rate_from_times(path, time_s, hint="no frame rate in the Motive header")
    trial = Trial(
        markers=markers,
        labels=tuple(labels),
        rate_hz=rate_hz,
        source=str(path),
        time_s=time_s,
        units=units_text,
        format="csv",
        meta={"header": header, "layout": "motive", "zero_gaps": n_zero,
              "damaged_rows": [list(d) for d in data.dropped]},
    )
    logger.debug(
        "%s: Motive CSV, %d samples of %d markers at %g Hz (%s)",
        path,
        trial.n_samples,
        len(labels),
        rate_hz,
        units_text,
    )
    return check_has_data(trial)
