"""Marker input and output: TRC, CSV, C3D and Qualisys TSV trials, and the marker map.

Every reader returns a :class:`~cmcfit.io.trial.Trial` whose marker array has shape
(n_samples, n_markers, 3), lab frame, millimetres, with NaN where a marker is missing; the unit
stored in the file is kept in ``Trial.units`` and converted at the reader. Every problem with an
input file is an :class:`~cmcfit.errors.InputError` whose one-line message starts with the file.

This package only re-exports. Where things live:

- :mod:`cmcfit.io.formats`: the suffix table, :func:`read_trial`, :func:`write_trial`;
- :mod:`cmcfit.io.trc`, :mod:`cmcfit.io.csvio`, :mod:`cmcfit.io.c3dio`, :mod:`cmcfit.io.qtsv`:
  one format each, imported only when a file of their kind is read or written;
- :mod:`cmcfit.io._common`: helpers every reader and writer shares (input checks, text
  decoding, number parsing, unit scaling, (0, 0, 0) gaps, atomic writes);
- :mod:`cmcfit.io.markermap`: marker maps and protocol files; :mod:`cmcfit.io.markersets`:
  known hand marker sets, from which ``cmcfit markers`` proposes a map;
- :mod:`cmcfit.io.describe`: :func:`describe`, what ``cmcfit markers`` reports.
"""

from __future__ import annotations

from cmcfit.io._common import (
    MAX_COORDINATE_MM,
    UNIT_TO_MM,
    atomic_write_bytes,
    check_expansion,
    check_has_data,
    check_input_file,
    parse_number,
    read_input_bytes,
    read_input_text,
    to_mm,
    unit_scale,
)
from cmcfit.io.describe import describe
from cmcfit.io.formats import FORMATS, SUFFIXES, read_trial, write_trial
from cmcfit.io.markermap import MarkerMap, resolve_map
from cmcfit.io.trial import SEGMENT_MARKERS, Trial

__all__ = [
    "FORMATS",
    "MAX_COORDINATE_MM",
    "SEGMENT_MARKERS",
    "SUFFIXES",
    "UNIT_TO_MM",
    "MarkerMap",
    "Trial",
    "atomic_write_bytes",
    "check_expansion",
    "check_has_data",
    "check_input_file",
    "describe",
    "parse_number",
    "read_input_bytes",
    "read_input_text",
    "read_trial",
    "resolve_map",
    "to_mm",
    "unit_scale",
    "write_trial",
]
