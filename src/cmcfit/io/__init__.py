"""Marker input and output: TRC, CSV and C3D trials, and the marker map.

Every reader returns a :class:`~cmcfit.io.trial.Trial` whose marker array has shape
(n_samples, n_markers, 3), lab frame, millimetres, with NaN where a marker is missing; the unit
stored in the file is kept in ``Trial.units`` and converted at the reader. Every problem with an
input file is an :class:`~cmcfit.errors.InputError` whose one-line message starts with the file.

The format modules (:mod:`cmcfit.io.trc`, :mod:`cmcfit.io.csvio`, :mod:`cmcfit.io.c3dio`) are
imported only when a file of their kind is read or written, so ``import cmcfit.io`` stays cheap.

Helpers shared by every reader and writer of the package (also for result files):
:func:`check_input_file`, :func:`read_input_bytes`, :func:`read_input_text` (UTF-8, one-line
errors), :func:`unit_scale`, :func:`check_has_data` and :func:`atomic_write_bytes` (temporary file
in the same directory, then :func:`os.replace`).
"""

from __future__ import annotations

import os
import uuid
from pathlib import Path

import numpy as np

from cmcfit.errors import InputError
from cmcfit.io.markermap import MarkerMap, resolve_map
from cmcfit.io.trial import SEGMENT_MARKERS, Trial

__all__ = [
    "SEGMENT_MARKERS",
    "SUFFIXES",
    "MarkerMap",
    "Trial",
    "read_trial",
    "resolve_map",
    "write_trial",
]

#: File suffixes (lower case) understood by :func:`read_trial` and :func:`write_trial`.
SUFFIXES: tuple[str, ...] = (".trc", ".csv", ".c3d")

#: Length units a reader accepts, with their size in millimetres.
UNIT_TO_MM: dict[str, float] = {"mm": 1.0, "cm": 10.0, "m": 1000.0}


def _suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        shown = repr(path.suffix) if path.suffix else "no suffix"
        raise InputError(
            path, f"unknown marker file type ({shown}); expected one of {', '.join(SUFFIXES)}"
        )
    return suffix


def read_trial(path: str | os.PathLike) -> Trial:
    """Read a marker trial, choosing the reader from the file suffix.

    Parameters
    ----------
    path : str or path-like
        A ``.trc``, ``.csv`` or ``.c3d`` file (suffix case-insensitive). It is only read.

    Returns
    -------
    Trial
        Markers of shape (n_samples, n_markers, 3), lab frame, mm, NaN for gaps.

    Raises
    ------
    InputError
        If the file is missing, a directory, empty, of an unknown type, garbled, has no data
        rows or only gaps, or states a rate that is not positive.
    """
    path = Path(path)
    check_input_file(path)
    suffix = _suffix(path)
    if suffix == ".trc":
        from cmcfit.io.trc import read_trc

        return read_trc(path)
    if suffix == ".csv":
        from cmcfit.io.csvio import read_csv

        return read_csv(path)
    from cmcfit.io.c3dio import read_c3d

    return read_c3d(path)


def write_trial(path: str | os.PathLike, trial: Trial) -> None:
    """Write a marker trial, choosing the writer from the file suffix.

    The file is written atomically: a temporary file in the same directory is filled and then
    renamed over ``path``, so a failed write never leaves a half-written file.

    Parameters
    ----------
    path : str or path-like
        Destination ``.trc``, ``.csv`` or ``.c3d`` file (suffix case-insensitive).
    trial : Trial
        The trial to write; markers (n_samples, n_markers, 3), lab frame, mm, are written in mm.

    Raises
    ------
    InputError
        If the suffix is unknown, the trial cannot be expressed in the format (e.g. a label with
        a separator in it) or the file cannot be written.
    """
    path = Path(path)
    suffix = _suffix(path)
    if suffix == ".trc":
        from cmcfit.io.trc import write_trc

        write_trc(path, trial)
    elif suffix == ".csv":
        from cmcfit.io.csvio import write_csv

        write_csv(path, trial)
    else:
        from cmcfit.io.c3dio import write_c3d

        write_c3d(path, trial)


# ---------------------------------------------------------------------------------------------
# Helpers shared by the format modules.


def check_input_file(path: str | os.PathLike) -> Path:
    """Check that ``path`` is an existing, non-empty regular file and return it as a Path.

    Raises
    ------
    InputError
        If the file does not exist, is a directory (or other non-file) or is empty.
    """
    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise InputError(path, "file does not exist") from None
    except OSError as exc:
        raise InputError(path, f"cannot access file ({exc.strerror or exc})") from None
    if path.is_dir():
        raise InputError(path, "is a directory, not a marker file")
    if not path.is_file():
        raise InputError(path, "is not a regular file")
    if st.st_size == 0:
        raise InputError(path, "file is empty")
    return path


def read_input_bytes(path: str | os.PathLike) -> bytes:
    """Return the whole content of an input file, after :func:`check_input_file`."""
    path = check_input_file(path)
    try:
        return path.read_bytes()
    except OSError as exc:
        raise InputError(path, f"cannot read file ({exc.strerror or exc})") from None


def read_input_text(path: str | os.PathLike) -> str:
    """Return the content of a UTF-8 text input file (a byte-order mark is allowed).

    Raises
    ------
    InputError
        As :func:`check_input_file`, or if the bytes are not UTF-8 text.
    """
    path = Path(path)
    data = read_input_bytes(path)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(
            path, f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})"
        ) from None
    if "\x00" in text:
        raise InputError(path, "not a text file (contains NUL bytes)")
    if not text.strip():
        raise InputError(path, "file holds only white space")
    return text


def unit_scale(source: str | os.PathLike, unit: str) -> float:
    """Millimetres per stored unit for ``unit`` (``"mm"``, ``"cm"`` or ``"m"``, any case).

    Raises
    ------
    InputError
        If the unit is not a length unit cmcfit knows.
    """
    try:
        return UNIT_TO_MM[unit.strip().lower()]
    except KeyError:
        raise InputError(
            os.fspath(source),
            f"unknown length unit {unit!r}; expected one of {', '.join(UNIT_TO_MM)}",
        ) from None


def check_has_data(trial: Trial) -> Trial:
    """Return ``trial`` unchanged if it holds at least one marker position.

    Raises
    ------
    InputError
        If the trial has no samples, no markers, or only gaps (NaN everywhere).
    """
    if trial.n_samples == 0:
        raise InputError(trial.source, "no data rows")
    if trial.markers.shape[1] == 0:
        raise InputError(trial.source, "no markers")
    if not np.isfinite(trial.markers).any():
        raise InputError(trial.source, "no marker data: every sample of every marker is a gap")
    return trial


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically.

    The bytes go to a new temporary file in the destination directory, which is flushed to disk
    and then renamed over ``path`` with :func:`os.replace`. On any failure the temporary file is
    removed and ``path`` is left as it was. A new file gets the usual permissions (0666 less the
    umask); an existing file keeps its permission bits.

    Raises
    ------
    InputError
        If the file cannot be written (missing directory, no permission, ``path`` a directory).
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")
    try:
        mode = path.stat().st_mode & 0o7777 if path.is_file() else None
    except OSError:
        mode = None
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as exc:
        raise InputError(path, f"cannot write file ({exc.strerror or exc})") from None
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        if mode is not None:
            os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise InputError(path, f"cannot write file ({exc.strerror or exc})") from None
        raise
