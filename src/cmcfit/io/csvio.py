"""Read and write marker trials as CSV files.

Layout::

    # units: mm
    # rate_hz: 100
    time,H1_x,H1_y,H1_z,H2_x,H2_y,H2_z,...
    0.00,12.5,40.1,-3.2,,,,...
    0.01,12.6,40.0,-3.1,NaN,NaN,NaN,...

- Optional comment lines starting with ``#`` come first. Two are understood, written
  ``# key: value`` (``=`` also works, keys in any case): ``units`` (``mm``, ``cm`` or ``m``; the
  default is ``mm``) and ``rate_hz`` (the sampling rate, Hz). Other comments are ignored, and so
  are blank lines and comment lines further down.
- A header row: optionally a frame-number column (``frame``, ``frame#``, ``sample``; ignored),
  then the time column (seconds: ``time``, ``time_s``, ``time (s)``, ``t``), then three columns
  ``<label>_x,<label>_y,<label>_z`` per marker, in that order. The axis letter (``x``/``y``/``z``,
  any case) may also follow a ``.``, ``:`` or a space (``H1.X``, ``H1 X``), or be glued to the
  label (``FT1X``, as Qualisys text exports write it); a label may itself contain these
  characters, the last one splits.
- The separator is the comma; a file whose header row has no comma but semicolons (or tabs) is
  read with those, and with semicolons a decimal comma (``12,5``) is understood.
- One row per sample: the time, then the coordinates in the stated unit, lab frame. An empty cell
  or ``NaN`` is a gap; an infinite coordinate is a gap (with a warning). A damaged row (fewer or
  more fields than the header, a cell that is not a number, a last row cut off at the end of
  the file) is dropped with a warning, and a file with more than a few is refused
  (:func:`cmcfit.io._common.read_rows`).
- An exact (0, 0, 0) triple is a gap (``zero_is_gap=True``, the default), as Qualisys, Vicon
  and Motive write a marker they did not see.
- An OptiTrack Motive export (first line ``Format Version,...``, then the Type / Name / ID /
  Position rows) is read by :mod:`cmcfit.io.motive`.
- Without a ``rate_hz`` line the rate comes from the median time step (refined as the mean of
  the steps within 1 % of the median, so that printed times round less and dropped rows do not
  count).

Positions are converted to mm on reading (``Trial.units`` keeps the stored unit). The writer
writes mm with six decimals, both comment lines, blank cells for gaps, atomically.
"""

from __future__ import annotations

import csv
import logging
import math
import os
import re
from pathlib import Path

import numpy as np

from cmcfit.errors import InputError
from cmcfit.io._common import rate_from_times
from cmcfit.io.motive import is_motive, read_motive_text
from cmcfit.io.trial import Trial, printable

__all__ = ["read_csv", "write_csv"]

logger = logging.getLogger(__name__)

_LINE_BREAK = re.compile(r"\r\n|\r|\n")
_COMMENT_KEY = re.compile(r"#\s*([A-Za-z_]+)\s*[:=]\s*(.*?)\s*$")
_TIME_COLUMNS = ("time", "time_s", "time (s)", "time(s)", "time [s]", "t")
_FRAME_COLUMNS = ("frame", "frame#", "frames", "sample", "sample#", "index")
_AXIS_SEPARATORS = "_.: "


def _split_axis(column: str) -> tuple[str, str]:
    """(label, axis letter) of a coordinate column name, splitting at the last separator."""
    at = max(column.rfind(sep) for sep in _AXIS_SEPARATORS)
    if at <= 0:
        return "", ""
    return column[:at].strip(), column[at + 1 :].strip()


def _labels_from_header(path: Path, cells: list[str]) -> tuple[list[str], bool]:
    """Marker labels of the header row, and whether a frame column comes first."""
    has_frame = bool(cells) and cells[0].lower() in _FRAME_COLUMNS
    if has_frame:
        cells = cells[1:]
    if not cells or cells[0].lower() not in _TIME_COLUMNS:
        got = cells[0] if cells else ""
        raise InputError(path, f"header row must start with a 'time' column, got {got!r}")
    first = 2 + has_frame
    columns = cells[1:]
    if not columns:
        raise InputError(path, "header row names no marker columns")
    if len(columns) % 3:
        raise InputError(
            path, f"header row has {len(columns)} coordinate columns, not a multiple of 3"
        )
    labels = []
    for i in range(0, len(columns), 3):
        triple = columns[i : i + 3]
        split = [_split_axis(column) for column in triple]
        glued = [(column[:-1].strip(), column[-1:]) for column in triple]
        good = [all(stem and suffix.lower() == axis for (stem, suffix), axis in zip(parts, "xyz"))
                for parts in (split, glued)]
        if not good[0] and good[1] and len({stem for stem, _ in glued}) == 1:
            # the axis letter glued to the label, as Qualisys text exports write it (FT1X)
            split = glued
        stems = []
        for column, (stem, suffix), axis in zip(triple, split, "xyz"):
            if not stem or suffix.lower() != axis:
                raise InputError(
                    path,
                    f"header column {i + first + 'xyz'.index(axis)} is {column!r}; expected "
                    f"'<label>_{axis}' (columns come as <label>_x,<label>_y,<label>_z, or "
                    "<label>X,<label>Y,<label>Z)",
                )
            stems.append(stem)
        if len(set(stems)) != 1:
            raise InputError(path, f"columns {', '.join(triple)} do not name one marker")
        labels.append(printable(stems[0]))
    return labels, has_frame


def _split(path: Path, lineno: int, line: str, delimiter: str = ",") -> list[str]:
    try:
        return [c.strip() for c in next(csv.reader([line], delimiter=delimiter, strict=True))]
    except csv.Error as exc:
        raise InputError(path, f"line {lineno}: not a CSV row ({exc})") from None


def _row_cells(line: str, delimiter: str) -> list[str]:
    """The stripped cells of a data row; a ValueError for a row that is not CSV."""
    try:
        return [c.strip() for c in next(csv.reader([line], delimiter=delimiter, strict=True))]
    except csv.Error as exc:
        raise ValueError(str(exc)) from None


def _delimiter(line: str) -> str:
    """The separator of a header row: a comma, unless there is none but semicolons or tabs."""
    if "," in line:
        return ","
    if ";" in line:
        return ";"
    if "\t" in line:
        return "\t"
    return ","


def read_csv(path: str | os.PathLike, *, zero_is_gap: bool = True) -> Trial:
    """Read a marker trial from a CSV file (layout in the module docstring).

    Parameters
    ----------
    path : str or path-like
        The ``.csv`` file (UTF-8 text). It is only read.

    Returns
    -------
    Trial
        ``markers`` of shape (n_samples, n_markers, 3), lab frame, mm (converted from the stored
        unit), NaN for gaps; ``time_s`` from the time column, s; ``units`` the stored unit.

    Raises
    ------
    InputError
        If the file is missing, empty, not UTF-8, has a malformed header, a cell that is not a
        number, no data rows, only gaps, or a rate that is not positive (stated or inferred).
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

    settings: dict[str, tuple[int, str]] = {}
    index = 0
    while index < len(lines) and (not lines[index].strip() or lines[index].lstrip()[:1] == "#"):
        match = _COMMENT_KEY.match(lines[index].strip())
        if match:
            settings[match.group(1).lower()] = (index + 1, match.group(2))
        index += 1
    if index == len(lines):
        raise InputError(path, "no header row (only comments or blank lines)")
    if index == 0 and is_motive(lines[0]):
        return read_motive_text(path, text, lines, zero_is_gap=zero_is_gap)

    delimiter = _delimiter(lines[index])
    comma = delimiter == ";"
    header = _split(path, index + 1, lines[index], delimiter)
    while header and not header[-1]:
        header.pop()
    labels, has_frame = _labels_from_header(path, header)
    skip = int(has_frame)
    n_markers = len(labels)
    n_cells = 1 + 3 * n_markers
    check_expansion(path, (len(lines) - index) * 3 * n_markers, len(text))

    units = "mm"
    if "units" in settings:
        units = settings["units"][1]
    mm_per_unit = unit_scale(path, units)
    rate_hz: float | None = None
    if "rate_hz" in settings:
        lineno, value = settings["rate_hz"]
        rate_hz = parse_number(path, lineno, value, "rate_hz")
        if not math.isfinite(rate_hz) or rate_hz <= 0:
            raise InputError(path, f"rate_hz must be positive, got {value!r}")

    width = len(header)
    data = read_rows(
        path, lines, index + 1, width=width, columns=range(skip, skip + n_cells),
        split=lambda line: _row_cells(line, delimiter), terminated=text.endswith(("\n", "\r")),
        required=(skip,), decimal_comma=comma, skip=lambda line: line.lstrip()[:1] == "#",
    )
    if not data.linenos:
        raise InputError(path, "no data rows")
    dropped = [list(d) for d in data.dropped]

    time_s = np.ascontiguousarray(data.values[:, 0])
    if not np.isfinite(time_s).all():
        raise InputError(path, "the time column holds a value that is not finite")
    if rate_hz is None:
        rate_hz = rate_from_times(path, time_s)
    markers = np.ascontiguousarray(data.values[:, 1:]).reshape(len(time_s), n_markers, 3)
    del data
    n_zero = zero_gaps(path, markers) if zero_is_gap else 0
    markers = to_mm(path, markers, mm_per_unit)
    trial = Trial(
        markers=markers,
        labels=tuple(labels),
        rate_hz=rate_hz,
        source=str(path),
        time_s=time_s,
        units=units,
        format="csv",
        meta={"comments": {k: v for k, (_, v) in settings.items()}, "zero_gaps": n_zero,
              "damaged_rows": dropped},
    )
    logger.debug(
        "%s: %d samples of %d markers at %g Hz (%s)",
        path,
        trial.n_samples,
        n_markers,
        rate_hz,
        units,
    )
    return check_has_data(trial)


def _check_labels(path: Path, labels: tuple[str, ...]) -> None:
    for label in labels:
        if not label.strip() or label != label.strip() or any(ch in label for ch in ',"\r\n'):
            raise InputError(
                path,
                f"cannot write marker label {label!r} to CSV (empty, padded, "
                "or holds a comma, quote or line break)",
            )


def _format(value: float) -> str:
    return f"{value:.6f}" if math.isfinite(value) else ""


def write_csv(path: str | os.PathLike, trial: Trial) -> None:
    """Write a trial as a CSV file (layout in the module docstring), atomically.

    Parameters
    ----------
    path : str or path-like
        Destination file; replaced atomically (temporary file in the same directory, then
        :func:`os.replace`).
    trial : Trial
        Markers (n_samples, n_markers, 3), lab frame, mm. Written in mm with six decimals, gaps
        as blank cells, with ``# units: mm`` and ``# rate_hz:`` comment lines.

    Raises
    ------
    InputError
        If a label cannot be written (empty, padded, or with a comma, quote or line break), or
        the file cannot be written.
    """
    from cmcfit.io._common import atomic_write_bytes

    path = Path(path)
    _check_labels(path, trial.labels)
    n, m = trial.n_samples, len(trial.labels)
    lines = [
        "# units: mm",
        f"# rate_hz: {float(trial.rate_hz)!r}",
        ",".join(["time"] + [f"{lab}_{axis}" for lab in trial.labels for axis in "xyz"]),
    ]
    flat = trial.markers.reshape(n, 3 * m)
    times = np.asarray(trial.time_s, dtype=float)
    for k in range(n):
        cells = [_format(float(times[k]))]
        cells.extend(_format(v) for v in flat[k].tolist())
        lines.append(",".join(cells))
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode("utf-8"))
    logger.debug("%s: wrote %d samples of %d markers", path, n, m)
