"""Read and write Qualisys Track Manager (QTM) 3-D TSV exports.

Layout: header lines ``KEY<TAB>value...``, then (in current QTM versions) a column-header row,
then one row per sample, tab-separated::

    NO_OF_FRAMES	450
    NO_OF_CAMERAS	8
    NO_OF_MARKERS	6
    FREQUENCY	100
    NO_OF_ANALOG	0
    ANALOG_FREQUENCY	0
    DESCRIPTION	--
    TIME_STAMP	2024-03-01, 10:12:31.123	1234.5678
    DATA_INCLUDED	3D
    MARKER_NAMES	H1	H2	H3	T1	T2	T3
    TRAJECTORY_TYPES	Measured	Measured	...
    Frame	Time	H1 X	H1 Y	H1 Z	H2 X	...
    1	0.00000	112.353	-43.236	20.101	...

- ``FREQUENCY`` is the rate (Hz, must be positive) and ``MARKER_NAMES`` the labels; both are
  required. ``DATA_INCLUDED`` must be ``3D`` when present (6-D rigid-body and skeleton exports
  are refused). Other keys (``EVENT`` lines included) are kept in ``meta["header"]``.
- Positions are in mm (QTM's unit; a ``UNITS`` line, if any, is honoured).
- The column-header row is optional: without it a row holds either the coordinates only (three
  per marker; times are ``(frame − 1) / rate``) or a frame number and a time first. With it,
  the ``<label> X/Y/Z`` columns are found by name and other columns (``Type``, ...) ignored.
- A gap is a blank cell, ``NaN``, or (unless ``zero_is_gap=False``) a marker at exactly
  (0, 0, 0) in all three coordinates, which is how QTM writes a marker that was not seen.
- A damaged row (fewer or more cells than the column-header row or the first row, a cell that
  is not a number, a last row cut off at the end of the file) is dropped with a warning, and a
  file with more than a few is refused (:func:`cmcfit.io._common.read_rows`).

The writer writes this layout (with Frame and Time columns), mm, gaps as blank cells,
atomically.
"""

from __future__ import annotations

import logging
import math
import os
import re
from pathlib import Path

import numpy as np

from cmcfit.errors import InputError
from cmcfit.io.trial import Trial, printable

__all__ = ["read_tsv", "write_tsv"]

logger = logging.getLogger(__name__)

_LINE_BREAK = re.compile(r"\r\n|\r|\n")
_KEY = re.compile(r"[A-Z][A-Z0-9_]*")


def _raw_cells(line: str) -> list[str]:
    """Every cell of a data row, blank ones at its end included."""
    return [c.strip() for c in line.split("\t")]


def _cells(line: str) -> list[str]:
    cells = [c.strip() for c in line.split("\t")]
    while cells and not cells[-1]:
        cells.pop()
    return cells


def read_tsv(path: str | os.PathLike, *, zero_is_gap: bool = True) -> Trial:
    """Read a Qualisys TSV 3-D export (layout in the module docstring).

    Parameters
    ----------
    path : str or path-like
        The ``.tsv`` file (text). It is only read.

    Returns
    -------
    Trial
        ``markers`` of shape (n_samples, n_markers, 3), lab frame, mm, NaN for gaps;
        ``rate_hz`` from FREQUENCY; ``time_s`` from the Time column (else from the rate);
        ``meta["header"]`` the header lines as ``{KEY: value text}``.

    Raises
    ------
    InputError
        If the file is missing, empty, not text, has no FREQUENCY or MARKER_NAMES line, is not
        a 3-D export, has a rate that is not positive, a cell that is not a number, rows of the
        wrong length, no data rows or only gaps.
    """
    from cmcfit.io._common import (
        check_expansion,
        check_has_data,
        parse_number,
        read_input_text,
        read_rows,
        to_mm,
        unit_scale,
        zero_gaps,
    )

    path = Path(path)
    text = read_input_text(path, legacy=True)
    lines = _LINE_BREAK.split(text)
    header: dict[str, str] = {}
    where: dict[str, int] = {}
    names: list[str] = []
    index = 0
    while index < len(lines):
        cells = _cells(lines[index])
        if not cells:
            index += 1
            continue
        if not _KEY.fullmatch(cells[0]):
            break
        key = cells[0]
        where.setdefault(key, index + 1)
        if key == "MARKER_NAMES":
            names = [printable(c) for c in cells[1:]]
        elif key == "EVENT":
            header.setdefault("EVENT", "")
            header["EVENT"] += ("; " if header["EVENT"] else "") + " ".join(cells[1:])
        else:
            header[key] = "\t".join(cells[1:])
        index += 1
    if not header and not names:
        raise InputError(
            path, "not a Qualisys TSV file (line 1 is not a header line such as NO_OF_FRAMES)"
        )
    if not names:
        raise InputError(path, "no MARKER_NAMES line (a 3-D TSV export names its markers)")
    included = header.get("DATA_INCLUDED", "3D").strip()
    if included.upper() != "3D":
        raise InputError(path, f"DATA_INCLUDED is {included!r}; only 3-D marker exports are read")
    if "FREQUENCY" not in header:
        raise InputError(path, "no FREQUENCY line (the sampling rate)")
    rate_text = header["FREQUENCY"].split("\t")[0]
    rate_hz = (parse_number(path, where["FREQUENCY"], rate_text, "FREQUENCY") if rate_text
               else math.nan)
    if not math.isfinite(rate_hz) or rate_hz <= 0:
        raise InputError(path, f"FREQUENCY must be positive, got {rate_text!r}")
    units = header.get("UNITS", "mm").split("\t")[0] or "mm"
    mm_per_unit = unit_scale(path, units)
    n_markers = len(names)
    declared = header.get("NO_OF_MARKERS", "")
    if declared and declared != str(n_markers):
        logger.warning(
            "%s: NO_OF_MARKERS is %s but MARKER_NAMES names %d; using the names",
            path,
            declared,
            n_markers,
        )

    # column layout: by name from a column-header row, else by the row length
    columns: list[int] | None = None
    time_col: int | None = None
    n_titles = 0
    titles = _cells(lines[index]) if index < len(lines) else []
    if titles and titles[0].lower() == "frame":
        n_titles = len(titles)
        lookup = {t.lower(): i for i, t in enumerate(titles)}
        time_col = lookup.get("time")
        columns = []
        for name in names:
            for axis in "xyz":
                key = f"{name} {axis}".lower()
                if key not in lookup:
                    raise InputError(
                        path,
                        f"line {index + 1}: no column {name + ' ' + axis.upper()!r} "
                        "in the column-header row",
                    )
                columns.append(lookup[key])
        index += 1
    check_expansion(path, (len(lines) - index) * 3 * n_markers, len(text))

    terminated = text.endswith(("\n", "\r"))
    if columns is None:  # by the row length: the coordinates, or a frame and a time first
        first = next((i for i in range(index, len(lines)) if _cells(lines[i])), None)
        if first is None:
            raise InputError(path, "no data rows")
        n_first = len(_cells(lines[first]))
        if n_first not in (3 * n_markers, 3 * n_markers + 2):
            raise InputError(
                path,
                f"line {first + 1}: {n_first} cells for {n_markers} markers (expected "
                f"{3 * n_markers}, or {3 * n_markers + 2} with frame and time)",
            )
        offset = n_first - 3 * n_markers
        width = n_first
        time_col = 1 if offset else None
        columns = list(range(offset, width))
    else:
        width = n_titles
    read = [time_col, *columns] if time_col is not None else list(columns)
    data = read_rows(path, lines, index, width=width, columns=read, split=_raw_cells,
                     terminated=terminated, required=() if time_col is None else (time_col,))
    if not data.linenos:
        raise InputError(path, "no data rows")
    values = data.values[:, 1:] if time_col is not None else data.values
    markers = np.ascontiguousarray(values).reshape(len(data.linenos), n_markers, 3)
    times = data.values[:, 0] if time_col is not None else None
    n_zero = zero_gaps(path, markers) if zero_is_gap else 0
    markers = to_mm(path, markers, mm_per_unit)
    if times is not None:
        time_s = np.ascontiguousarray(times)
        if not np.isfinite(time_s).all():
            raise InputError(path, "the Time column holds a value that is not finite")
    else:
        time_s = np.arange(markers.shape[0]) / rate_hz
    frames = header.get("NO_OF_FRAMES", "")
    if frames.isdigit() and int(frames) != markers.shape[0]:
        logger.warning(
            "%s: NO_OF_FRAMES is %s but the file holds %d rows", path, frames, markers.shape[0]
        )
    trial = Trial(
        markers=markers,
        labels=tuple(names),
        rate_hz=rate_hz,
        source=str(path),
        time_s=time_s,
        units=units,
        format="tsv",
        meta={"header": header, "zero_gaps": n_zero,
              "damaged_rows": [list(d) for d in data.dropped]},
    )
    logger.debug(
        "%s: %d samples of %d markers at %g Hz", path, trial.n_samples, n_markers, rate_hz
    )
    return check_has_data(trial)


def _format(value: float) -> str:
    return f"{value:.3f}" if math.isfinite(value) else ""


def write_tsv(path: str | os.PathLike, trial: Trial) -> None:
    """Write a trial as a Qualisys-style TSV 3-D export (mm, gaps blank), atomically.

    Parameters
    ----------
    path : str or path-like
        Destination file; replaced atomically.
    trial : Trial
        Markers (n_samples, n_markers, 3), lab frame, mm; written with three decimals
        (QTM's precision), times from ``trial.time_s`` (s).

    Raises
    ------
    InputError
        If a label is empty or holds a tab or line break, or the file cannot be written.
    """
    from cmcfit.io._common import atomic_write_bytes

    path = Path(path)
    for label in trial.labels:
        if not label.strip() or any(ch in label for ch in "\t\r\n"):
            raise InputError(
                path,
                f"cannot write marker label {label!r} to TSV (empty, or holds a tab or line "
                "break)",
            )
    n, m = trial.n_samples, len(trial.labels)
    rate = f"{float(trial.rate_hz):g}"
    lines = [
        f"NO_OF_FRAMES\t{n}",
        "NO_OF_CAMERAS\t0",
        f"NO_OF_MARKERS\t{m}",
        f"FREQUENCY\t{rate}",
        "NO_OF_ANALOG\t0",
        "ANALOG_FREQUENCY\t0",
        "DESCRIPTION\t--",
        "TIME_STAMP\t--",
        "DATA_INCLUDED\t3D",
        "\t".join(["MARKER_NAMES", *trial.labels]),
        "\t".join(["Frame", "Time"] + [f"{s} {a}" for s in trial.labels for a in "XYZ"]),
    ]
    flat = trial.markers.reshape(n, 3 * m)
    times = np.asarray(trial.time_s, dtype=float)
    for k in range(n):
        cells = [str(k + 1), f"{float(times[k]):.5f}"]
        cells.extend(_format(v) for v in flat[k].tolist())
        lines.append("\t".join(cells))
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode("utf-8"))
    logger.debug("%s: wrote %d samples of %d markers", path, n, m)
