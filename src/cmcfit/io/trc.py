"""Read and write TRC marker files (OpenSim, Vicon Nexus, OptiTrack Motive).

Layout, one header of five lines and then one row per sample::

    PathFileType  4  (X/Y/Z)  <file name>
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  OrigNumFrames
    100.0     100.0       450        6           mm     100.0         1                   450
    Frame#  Time  H1        H2 ...
                  X1  Y1  Z1  X2  Y2  Z2 ...
    <optional blank line>
    1       0.0   x   y   z   x   y   z ...

Cells are separated by tabs. A gap is a blank cell or ``NaN``; an infinite coordinate is a gap
too (with a warning). A damaged row (fewer or more fields than the header, a cell that is not a
number, a last row cut off at the end of the file) is dropped with a warning, and a file with
more than a few is refused (:func:`cmcfit.io._common.read_rows`). The reader
also takes CRLF line ends, trailing tabs, lines that use spaces instead of tabs (where no cell is
blank, so that the split is unambiguous), labels with spaces or a ``Subject:`` prefix (Motive,
Vicon Nexus), and Windows-1252 text (with a warning). The rate comes from ``DataRate`` (else
``CameraRate``, else the ``Time`` column, with a warning), the sample times from the ``Time``
column; ``Units`` may be ``mm``, ``cm`` or ``m`` and the positions are converted to mm
(``Trial.units`` keeps the stored unit). A file with fewer rows than ``NumFrames`` is read with
a warning.

Writers met in practice: OpenSim (``subject01_walk1.trc`` layout, mm), Motion Analysis Cortex
(the format's origin), OptiTrack Motive (``m`` or ``mm``, ``Asset:Marker`` labels, blank cells
for gaps) and Vicon Nexus (``Subject:Marker`` labels, CRLF); fixtures of each are in
``tests/data/trc/``.

The writer always writes mm, tab-separated, six decimals, blank cells for gaps, atomically.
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

__all__ = ["read_trc", "write_trc"]

logger = logging.getLogger(__name__)

_LINE_BREAK = re.compile(r"\r\n|\r|\n")
_HEADER_KEYS = (
    "DataRate",
    "CameraRate",
    "NumFrames",
    "NumMarkers",
    "Units",
    "OrigDataRate",
    "OrigDataStartFrame",
    "OrigNumFrames",
)


def _cells(line: str) -> list[str]:
    """Split one line into stripped cells: on tabs if it has any, else on runs of white space."""
    if "\t" in line:
        cells = [c.strip() for c in line.split("\t")]
        while cells and not cells[-1]:
            cells.pop()
        return cells
    return line.split()


def _raw_cells(line: str) -> list[str]:
    """Every cell of a data row, blank ones at its end included (:func:`_cells` drops those)."""
    if "\t" in line:
        return [c.strip() for c in line.split("\t")]
    return line.split()


def read_trc(path: str | os.PathLike, *, zero_is_gap: bool = True) -> Trial:
    """Read a TRC marker file.

    Parameters
    ----------
    path : str or path-like
        The ``.trc`` file (UTF-8 text). It is only read.

    Returns
    -------
    Trial
        ``markers`` of shape (n_samples, n_markers, 3), lab frame, mm (converted from the stored
        unit), NaN for gaps; ``time_s`` from the Time column, s; ``rate_hz`` from DataRate;
        ``units`` the stored unit; ``meta["header"]`` the header keys and values as text.

    Raises
    ------
    InputError
        If the file is missing, empty, not UTF-8, not laid out as a TRC file, holds a cell that is
        not a number, has no data rows or only gaps, or has a DataRate that is not positive.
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
    size = len(text)
    terminated = text.endswith(("\n", "\r"))
    lines = _LINE_BREAK.split(text)
    while lines and not lines[-1].strip():
        lines.pop()

    first = _cells(lines[0]) if lines else []
    if not first or first[0].lower() != "pathfiletype":
        raise InputError(path, "not a TRC file (line 1 does not start with 'PathFileType')")
    if len(lines) < 5:
        raise InputError(path, f"TRC header is incomplete ({len(lines)} lines, expected 5)")

    keys = _cells(lines[1])
    values = _cells(lines[2])
    header = {k: (values[i] if i < len(values) else "") for i, k in enumerate(keys) if k}
    lower = {k.lower(): v for k, v in header.items()}
    rate_hz: float | None = None
    rate_key = next((k for k in ("datarate", "camerarate") if lower.get(k)), None)
    if rate_key is not None:
        name = "DataRate" if rate_key == "datarate" else "CameraRate"
        if rate_key != "datarate":
            logger.warning("%s: no DataRate in the TRC header; using CameraRate", path)
        rate_hz = parse_number(path, 3, lower[rate_key], name)
        if not math.isfinite(rate_hz) or rate_hz <= 0:
            raise InputError(path, f"{name} must be positive, got {lower[rate_key]!r}")
    units = lower.get("units", "")
    if not units:
        logger.warning("%s: no Units in the TRC header; assuming mm", path)
        units = "mm"
    mm_per_unit = unit_scale(path, units)

    names = _cells(lines[3])
    if len(names) < 2 or not names[0].lower().startswith("frame") or names[1].lower() != "time":
        raise InputError(path, "line 4 does not start with 'Frame#' and 'Time'")
    labels = [printable(c) for c in names[2:] if c]
    if not labels:
        raise InputError(path, "line 4 names no markers")
    n_markers = len(labels)
    declared = lower.get("nummarkers", "")
    if declared and declared != str(n_markers):
        logger.warning(
            "%s: NumMarkers is %s but line 4 names %d markers; using the names",
            path,
            declared,
            n_markers,
        )

    body = 4
    axis_cells = [c for c in _cells(lines[4]) if c]
    if axis_cells and re.fullmatch(r"[XYZxyz]\d*", axis_cells[0]):
        body = 5

    n_cells = 2 + 3 * n_markers
    check_expansion(path, (len(lines) - body) * 3 * n_markers, size)
    data = read_rows(path, lines, body, width=n_cells, columns=range(1, n_cells),
                     split=_raw_cells, terminated=terminated, required=(1,), text_column=0)
    frames = data.text
    n_rows = len(frames)
    declared_frames = lower.get("numframes", "")
    if declared_frames.isdigit() and int(declared_frames) > n_rows:
        logger.warning(
            "%s: NumFrames is %s but the file holds %d rows (truncated?); reading those",
            path,
            declared_frames,
            n_rows,
        )
    if not n_rows:
        raise InputError(path, "no data rows")

    time_s = np.ascontiguousarray(data.values[:, 0])
    if not np.isfinite(time_s).all():
        raise InputError(path, "the Time column holds a value that is not finite")
    markers = np.ascontiguousarray(data.values[:, 1:]).reshape(n_rows, n_markers, 3)
    n_zero = zero_gaps(path, markers) if zero_is_gap else 0
    markers = to_mm(path, markers, mm_per_unit)
    if rate_hz is None:
        from cmcfit.io._common import rate_from_times

        rate_hz = rate_from_times(path, time_s, hint="no DataRate in the TRC header")
        logger.warning(
            "%s: no DataRate in the TRC header; %g Hz from the Time column", path, rate_hz
        )
    if len(time_s) >= 3:
        step = float(np.median(np.diff(time_s)))
        if step > 0 and abs(1.0 / step - rate_hz) > 0.01 * rate_hz:
            logger.warning(
                "%s: DataRate %g Hz but the Time column steps at %g Hz", path, rate_hz, 1.0 / step
            )
    meta: dict = {"header": header, "zero_gaps": n_zero,
                  "damaged_rows": [list(d) for d in data.dropped]}
    del data
    if len(first) > 3:
        meta["name"] = first[3]
    try:
        meta["first_frame"] = int(frames[0])
    except ValueError:
        pass
    trial = Trial(
        markers=markers,
        labels=tuple(labels),
        rate_hz=rate_hz,
        source=str(path),
        time_s=time_s,
        units=units,
        format="trc",
        meta=meta,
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
        if not label.strip() or any(ch in label for ch in "\t\r\n"):
            raise InputError(
                path,
                f"cannot write marker label {label!r} to TRC (empty, or holds a tab or line break)",
            )


def _format(value: float) -> str:
    return f"{value:.6f}" if math.isfinite(value) else ""


def write_trc(path: str | os.PathLike, trial: Trial) -> None:
    """Write a trial as a TRC file, atomically.

    Parameters
    ----------
    path : str or path-like
        Destination file; replaced atomically (temporary file in the same directory, then
        :func:`os.replace`).
    trial : Trial
        Markers (n_samples, n_markers, 3), lab frame, mm. Written in mm with six decimals, gaps
        as blank cells, times from ``trial.time_s`` (s).

    Raises
    ------
    InputError
        If a label is empty or holds a tab or line break, or the file cannot be written.
    """
    from cmcfit.io._common import atomic_write_bytes

    path = Path(path)
    _check_labels(path, trial.labels)
    n, m = trial.n_samples, len(trial.labels)
    rate = repr(float(trial.rate_hz))
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "\t".join(_HEADER_KEYS),
        "\t".join([rate, rate, str(n), str(m), "mm", rate, "1", str(n)]),
        "\t".join(["Frame#", "Time"] + [f"{label}\t\t" for label in trial.labels]),
        "\t".join(["", ""] + [f"X{i}\tY{i}\tZ{i}" for i in range(1, m + 1)]),
        "",
    ]
    flat = trial.markers.reshape(n, 3 * m)
    times = np.asarray(trial.time_s, dtype=float)
    for k in range(n):
        cells = [str(k + 1), _format(float(times[k]))]
        cells.extend(_format(v) for v in flat[k].tolist())
        lines.append("\t".join(cells))
    atomic_write_bytes(path, ("\n".join(lines) + "\n").encode("utf-8"))
    logger.debug("%s: wrote %d samples of %d markers", path, n, m)
