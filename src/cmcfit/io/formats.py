"""The marker-file formats, dispatched by suffix from one table.

:data:`FORMATS` maps a file suffix (lower case) to the module that reads and writes it and the
names of its two functions. :func:`read_trial` and :func:`write_trial` look the suffix up and
import the format module only then, so ``import cmcfit.io`` stays cheap. Adding a format is one
row here and one module with a ``read_*(path, *, zero_is_gap=True)`` and a ``write_*(path,
trial)``.
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from typing import NamedTuple

from cmcfit.errors import InputError
from cmcfit.io._common import check_input_file
from cmcfit.io.trial import Trial

__all__ = ["FORMATS", "SUFFIXES", "Format", "read_trial", "write_trial"]


class Format(NamedTuple):
    """One row of :data:`FORMATS`."""

    module: str
    reader: str
    writer: str
    description: str


#: Suffix (lower case) → format module and its reader and writer.
FORMATS: dict[str, Format] = {
    ".trc": Format("cmcfit.io.trc", "read_trc", "write_trc", "TRC (OpenSim, Vicon, Motive, Cortex)"),
    ".csv": Format(
        "cmcfit.io.csvio", "read_csv", "write_csv",
        "CSV or tab-separated text (cmcfit, Qualisys text export, OptiTrack Motive)",
    ),
    ".c3d": Format("cmcfit.io.c3dio", "read_c3d", "write_c3d", "C3D (Intel, DEC, MIPS)"),
    ".tsv": Format("cmcfit.io.qtsv", "read_tsv", "write_tsv", "Qualisys Track Manager 3-D TSV"),
}

#: File suffixes (lower case) understood by :func:`read_trial` and :func:`write_trial`.
SUFFIXES: tuple[str, ...] = tuple(FORMATS)


def _format(path: Path) -> Format:
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        shown = repr(path.suffix) if path.suffix else "no suffix"
        raise InputError(
            path, f"unknown marker file type ({shown}); expected one of {', '.join(SUFFIXES)}"
        )
    return FORMATS[suffix]


def read_trial(path: str | os.PathLike, *, zero_is_gap: bool = True) -> Trial:
    """Read a marker trial, choosing the reader from the file suffix.

    Parameters
    ----------
    path : str or path-like
        A ``.trc``, ``.csv``, ``.c3d`` or ``.tsv`` (Qualisys) file (suffix case-insensitive).
        It is only read.
    zero_is_gap : bool, keyword-only
        Read a marker at exactly (0, 0, 0) as a gap (how Vicon, Qualisys and Motive write a
        marker they did not see). On by default, in every format; the count is in
        ``Trial.meta["zero_gaps"]``.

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
    fmt = _format(path)
    reader = getattr(importlib.import_module(fmt.module), fmt.reader)
    return reader(path, zero_is_gap=zero_is_gap)


def write_trial(path: str | os.PathLike, trial: Trial) -> None:
    """Write a marker trial, choosing the writer from the file suffix.

    The file is written atomically: a temporary file in the same directory is filled and then
    renamed over ``path``, so a failed write never leaves a half-written file.

    Parameters
    ----------
    path : str or path-like
        Destination ``.trc``, ``.csv``, ``.c3d`` or ``.tsv`` file (suffix case-insensitive).
    trial : Trial
        The trial to write; markers (n_samples, n_markers, 3), lab frame, mm, are written in mm.

    Raises
    ------
    InputError
        If the suffix is unknown, the trial cannot be expressed in the format (e.g. a label with
        a separator in it) or the file cannot be written.
    """
    path = Path(path)
    fmt = _format(path)
    writer = getattr(importlib.import_module(fmt.module), fmt.writer)
    writer(path, trial)
