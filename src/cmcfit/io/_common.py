"""Helpers shared by every reader and writer of :mod:`cmcfit.io` (and the result files).

Nothing here knows a file format. The format modules import these; nothing in this module
imports them back, so the arrows inside ``cmcfit.io`` run one way: ``_common`` and ``trial`` at
the bottom, the format modules above them, :mod:`cmcfit.io.formats` (the suffix table) on top.

- :func:`check_input_file`, :func:`read_input_bytes`, :func:`read_input_text`: an input file
  that exists, is a regular non-empty file, and decodes (UTF-8, UTF-16 with a byte-order mark,
  or Windows-1252 with a warning); every problem a one-line :class:`~cmcfit.errors.InputError`.
- :func:`parse_number`, :func:`unit_scale`, :func:`to_mm`: numbers and units, converted to mm
  at the reader.
- :func:`zero_gaps`: exact (0, 0, 0) triples, the way Vicon, Qualisys and Motive write a
  marker they did not see, made gaps.
- :func:`check_expansion` (memory bounded by the file size), :func:`check_has_data`.
- :func:`read_rows`: the data rows of every text format, each checked whole (its field count,
  its numbers, a last row cut off at the end of the file); a damaged row is dropped with a
  warning naming the file, the line and why, and a file with more than
  :data:`MAX_DAMAGED_ROWS` of them is refused.
- :func:`atomic_write_bytes`: temporary file in the same directory, then :func:`os.replace`.
"""

from __future__ import annotations

import logging
import math
import os
import re
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cmcfit.errors import InputError
from cmcfit.io.trial import Trial

__all__ = [
    "EXPANSION_FLOOR",
    "EXPANSION_PER_BYTE",
    "MAX_COORDINATE_MM",
    "MAX_DAMAGED_ROWS",
    "UNIT_TO_MM",
    "TextRows",
    "atomic_write_bytes",
    "check_expansion",
    "check_has_data",
    "check_input_file",
    "parse_number",
    "rate_from_times",
    "read_input_bytes",
    "read_input_text",
    "read_rows",
    "to_mm",
    "unit_scale",
    "zero_gaps",
]

logger = logging.getLogger("cmcfit.io")

#: Length units a reader accepts, with their size in millimetres (the short names are the ones
#: files use; the spelled-out ones are accepted too).
UNIT_TO_MM: dict[str, float] = {
    "mm": 1.0,
    "cm": 10.0,
    "m": 1000.0,
    "millimeter": 1.0,
    "millimeters": 1.0,
    "millimetre": 1.0,
    "millimetres": 1.0,
    "centimeter": 10.0,
    "centimeters": 10.0,
    "centimetre": 10.0,
    "centimetres": 10.0,
    "meter": 1000.0,
    "meters": 1000.0,
    "metre": 1000.0,
    "metres": 1000.0,
}
_UNIT_NAMES = ("mm", "cm", "m")

#: Largest coordinate magnitude a reader keeps, mm (1000 km). A value beyond it (or infinite)
#: makes its marker a gap in that sample, so that no later product of coordinates overflows.
MAX_COORDINATE_MM = 1e9

#: Values a text reader may expand a file into: at most this many per byte of the file, plus
#: :data:`EXPANSION_FLOOR` (a real file spends at least one byte, a separator, per value).
EXPANSION_PER_BYTE = 4
EXPANSION_FLOOR = 1_000_000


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


def read_input_text(path: str | os.PathLike, *, legacy: bool = False) -> str:
    """Return the content of a text input file.

    UTF-8 (a byte-order mark is allowed) is read. With ``legacy`` (marker files, which come
    from lab exporters), a file with a UTF-16 byte-order mark (Excel's "Unicode text") is read
    as UTF-16, and one that is not UTF-8 as Windows-1252, with a warning, if it decodes as
    such. Protocol and model files (TOML, JSON) must be UTF-8.

    Raises
    ------
    InputError
        As :func:`check_input_file`, or if the bytes are none of these encodings, hold NUL
        bytes or only white space.
    """
    import codecs

    path = Path(path)
    data = read_input_bytes(path)
    if legacy and data.startswith((codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE)):
        try:
            text = data.decode("utf-16")
        except UnicodeDecodeError:
            raise InputError(path, "not UTF-16 text, although it starts with a UTF-16 mark") from None
    else:
        if b"\x00" in data:
            raise InputError(path, "not a text file (contains NUL bytes)")
        try:
            text = data.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            where = f"byte 0x{data[exc.start]:02x} at offset {exc.start}"
            if not legacy:
                raise InputError(path, f"not UTF-8 text ({where})") from None
            try:
                text = data.decode("cp1252")
            except UnicodeDecodeError:
                raise InputError(path, f"not UTF-8 text ({where}), nor Windows-1252") from None
            logger.warning(
                "%s: not UTF-8 (byte 0x%02x at offset %d); read as Windows-1252",
                path,
                data[exc.start],
                exc.start,
            )
    if "\x00" in text:
        raise InputError(path, "not a text file (contains NUL bytes)")
    if not text.strip():
        raise InputError(path, "file holds only white space")
    return text


def parse_number(
    source: str | os.PathLike, lineno: int, cell: str, what: str, decimal_comma: bool = False
) -> float:
    """A number from a text cell; an InputError naming the file, line and cell otherwise."""
    try:
        return float(cell.replace(",", ".") if decimal_comma else cell)
    except ValueError:
        raise InputError(source, f"line {lineno}: {what} {cell!r} is not a number") from None


def unit_scale(source: str | os.PathLike, unit: str) -> float:
    """Millimetres per stored unit for ``unit`` (``"mm"``, ``"cm"`` or ``"m"``, any case, or
    spelled out: ``"millimeters"``, ``"metres"``, ...; a spelled-out name cut short to three or
    more letters, such as ``"mete"``, is read with a warning).

    Raises
    ------
    InputError
        If the unit is not a length unit cmcfit knows.
    """
    key = unit.strip().lower()
    if key in UNIT_TO_MM:
        return UNIT_TO_MM[key]
    # a unit cut short by a fixed-width field ("mete", as c3d.org's FP1.C3D stores it)
    scales = {v for k, v in UNIT_TO_MM.items() if len(key) >= 3 and k.startswith(key)}
    if len(scales) == 1:
        scale = scales.pop()
        logger.warning(
            "%s: length unit %r read as %s (a unit name cut short)",
            os.fspath(source),
            unit,
            {1.0: "mm", 10.0: "cm", 1000.0: "m"}[scale],
        )
        return scale
    try:
        return UNIT_TO_MM[key]
    except KeyError:
        raise InputError(
            os.fspath(source),
            f"unknown length unit {unit!r}; expected one of {', '.join(_UNIT_NAMES)}",
        ) from None


def to_mm(source: str | os.PathLike, values: np.ndarray, mm_per_unit: float) -> np.ndarray:
    """Convert stored coordinates to mm, in place, and turn implausible ones into gaps.

    Parameters
    ----------
    values : ndarray, shape (n_samples, n_markers, 3)
        Coordinates in the stored unit; NaN for gaps. Modified and returned.
    mm_per_unit : float
        From :func:`unit_scale`.

    Returns
    -------
    ndarray
        ``values`` in mm. A marker with an infinite coordinate, or one beyond
        :data:`MAX_COORDINATE_MM`, is NaN in that sample (logged as a warning with the count).
    """
    with np.errstate(over="ignore", invalid="ignore"):
        values *= mm_per_unit
        bad = ~(np.abs(values) <= MAX_COORDINATE_MM) & ~np.isnan(values)
    if bad.any():
        logger.warning(
            "%s: %d coordinates are infinite or beyond %g mm; read as gaps",
            os.fspath(source),
            int(np.count_nonzero(bad)),
            MAX_COORDINATE_MM,
        )
        values[bad.any(axis=-1)] = np.nan
    return values


def check_expansion(source: str | os.PathLike, n_values: int, file_size: int) -> None:
    """Refuse to expand a text file into far more values than it can hold.

    A header naming many markers above short rows would ask for far more values than the file
    holds (and have each row checked and dropped in turn). Real files spend at least one byte (a
    separator) on every value, blank or not, so this is refused before any row is read.

    Parameters
    ----------
    n_values : int
        Values the reader would allocate (samples × markers × 3).
    file_size : int
        Size of the file, bytes.

    Raises
    ------
    InputError
        If ``n_values`` exceeds ``EXPANSION_PER_BYTE * file_size + EXPANSION_FLOOR``.
    """
    limit = EXPANSION_PER_BYTE * file_size + EXPANSION_FLOOR
    if n_values > limit:
        raise InputError(
            os.fspath(source),
            f"the rows hold far fewer cells than the header's markers need ({n_values} values "
            f"from a {file_size}-byte file); refusing to read it",
        )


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


def zero_gaps(source: str | os.PathLike, values: np.ndarray) -> int:
    """Make every marker at exactly (0, 0, 0) a gap, in place, and log how many there were.

    Vicon Nexus, Qualisys Track Manager and OptiTrack Motive write a marker they did not see
    as three exact zeros. A real marker at the lab origin to the last printed digit in all
    three coordinates does not happen in a hand trial; readers call this unless the caller
    asks them not to (``zero_is_gap=False``).

    Parameters
    ----------
    values : ndarray, shape (n_samples, n_markers, 3)
        Coordinates (any unit); NaN for gaps. Modified and returned.

    Returns
    -------
    int
        How many marker samples were (0, 0, 0) and are now NaN (readers keep it in
        ``Trial.meta["zero_gaps"]``).
    """
    zero = (values == 0.0).all(axis=-1)
    n = int(np.count_nonzero(zero))
    if n:
        values[zero] = np.nan
        logger.info("%s: %d marker samples at exactly (0, 0, 0) read as gaps", os.fspath(source), n)
    return n


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically.

    The bytes go to a new temporary file in the destination directory, which is flushed to disk
    and then renamed over ``path`` with :func:`os.replace`. On any failure the temporary file is
    removed and ``path`` is left as it was. A new file gets the usual permissions (0666 less the
    umask); an existing file keeps its permission bits. An existing file without any write
    permission bit is read-only: it is refused, not replaced.

    Raises
    ------
    InputError
        If the file cannot be written (missing directory, no permission, ``path`` a directory)
        or is read-only.
    """
    path = Path(path)
    try:
        read_only = path.is_file() and not path.stat().st_mode & 0o222
    except OSError:
        read_only = False
    if read_only:
        raise InputError(path, "is read-only: refusing to replace it")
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


def rate_from_times(
    path: Path, time_s: np.ndarray, *, hint: str = "no '# rate_hz:' line"
) -> float:
    """Sampling rate, Hz, from sample times, s: 1 / the mean of the steps near the median.

    The median is the lower one for an even number of steps, so that it is one of the steps.

    Raises
    ------
    InputError
        If there is one sample only, or the times do not increase (``hint`` says why the rate
        had to come from the times), or the steps give no finite rate.
    """
    if len(time_s) < 2:
        raise InputError(path, f"one sample and {hint}: cannot tell the rate")
    steps = np.sort(np.diff(time_s))
    step = float(steps[(len(steps) - 1) // 2])
    if not step > 0:
        raise InputError(
            path, f"the time column does not increase (median step {step:g} s): rate unknown"
        )
    # The mean of the steps near the median is less affected by the rounding of printed times
    # than the median itself, and still ignores dropped rows.
    with np.errstate(over="ignore", invalid="ignore"):
        step = float(np.mean(steps[np.abs(steps - step) <= 0.01 * step]))
    rate = 1.0 / step if step > 0 else math.inf
    if not math.isfinite(rate) or rate <= 0:
        raise InputError(path, f"the time column gives no usable rate (step {step:g} s)")
    return rate


# ------------------------------------------------------------------------------- data rows

#: Most damaged data rows a text reader drops (each with a warning) before it refuses the file.
MAX_DAMAGED_ROWS = 3

_NUMBER_SHAPE = re.compile(r"[+-]?(?:\d+|inf|infinity|nan)?(?:[.,](\d*))?(?:[eE]([+-]?\d+))?",
                           re.IGNORECASE)


def _shape(cell: str) -> tuple[int, int] | None:
    """How a number is printed: (digits after the point, digits of the exponent), -1 for none;
    None if the cell is not a plain number."""
    m = _NUMBER_SHAPE.fullmatch(cell)
    if m is None or not cell:
        return None
    frac, exp = m.group(1), m.group(2)
    return (-1 if frac is None else len(frac), -1 if exp is None else len(exp.lstrip("+-")))


@dataclass(frozen=True)
class TextRows:
    """The data rows of a text file that :func:`read_rows` kept.

    Attributes
    ----------
    values : ndarray, shape (n_rows, n_columns)
        The numbers of the requested columns, in file order; NaN for a blank cell.
    linenos : tuple of int
        The line number (from 1) of each kept row.
    text : tuple of str
        Each kept row's cell ``text_column``, as written (empty without one).
    dropped : tuple of (int, str)
        ``(line number, why)`` of each damaged row dropped.
    """

    values: np.ndarray
    linenos: tuple[int, ...]
    text: tuple[str, ...]
    dropped: tuple[tuple[int, str], ...]


def _last_row_whole(cells: list[str], width: int, before: list[list[str]]) -> bool:
    """Whether a last row without a line break is whole: it has every field and a separator
    after the last (more fields than the header, the extra ones blank), or its last field is a
    number printed with the digits after the point (and exponent) of every earlier value of
    that column, so that a number cut short would show."""
    if len(cells) > width:
        return True
    last = cells[width - 1]
    shape = _shape(last)
    if shape is None or shape[0] < 1:
        return False
    shapes = {_shape(row[width - 1]) for row in before if len(row) >= width and row[width - 1]}
    return len(shapes) == 1 and shape in shapes and len(before) >= 2


def read_rows(
    source: str | os.PathLike,
    lines: Sequence[str],
    start: int,
    *,
    width: int,
    columns: Sequence[int],
    split: Callable[[str], list[str]],
    terminated: bool,
    required: Sequence[int] = (),
    text_column: int | None = None,
    decimal_comma: bool = False,
    skip: Callable[[str], bool] | None = None,
) -> TextRows:
    """The data rows of a text marker file, each checked whole; damaged ones dropped.

    One routine for every text format (CSV, Motive CSV, Qualisys TSV, TRC). A row is damaged,
    and dropped with a warning naming the file, its line and why, if

    - it has fewer fields than the header (``width``): cut short, or two rows run together;
    - it has more fields than the header, and one of the extra ones is not blank;
    - a cell of ``columns`` is not a number, or a cell of ``required`` (the time) is blank;
    - it is the last line, the file does not end with a line break (``terminated`` False) and
      the row cannot be told whole: every writer ends its last row with a line break, so such
      a row was cut off, unless it has all its fields and its last number is printed with as
      many digits after the point (and in its exponent) as every earlier value of its column
      (a fixed-format writer's, such as cmcfit's, QTM's or Motive's: a cut number is shorter).

    Parameters
    ----------
    source : path-like
        The file, for the messages.
    lines : sequence of str
        The file's lines, without their line breaks.
    start : int
        Index in ``lines`` of the first data line.
    width : int
        Fields of a row, as the header gives them.
    columns : sequence of int
        The cells read as numbers (a blank cell is NaN).
    split : callable
        A line to its cells, stripped; a ``ValueError`` for a line that cannot be split (a
        quote that is never closed).
    terminated : bool
        The file ends with a line break.
    required : sequence of int
        Cells that may not be blank (the time column).
    text_column : int, optional
        A cell kept as text (:attr:`TextRows.text`; TRC's frame numbers).
    decimal_comma : bool
        Numbers are written with a decimal comma.
    skip : callable, optional
        True for a line that is not a data row (blank lines are always skipped).

    Returns
    -------
    TextRows

    Raises
    ------
    InputError
        If more than :data:`MAX_DAMAGED_ROWS` rows are damaged (naming the first ones).
    """
    rows: list[list[float]] = []
    linenos: list[int] = []
    texts: list[str] = []
    dropped: list[tuple[int, str]] = []
    recent: list[list[str]] = []
    cols = list(columns)
    need = set(required)
    last_index = len(lines) - 1
    while last_index >= start and not lines[last_index].strip():
        last_index -= 1
    for i in range(start, last_index + 1):
        line = lines[i]
        if not line.strip() or (skip is not None and skip(line)):
            continue
        lineno = i + 1
        why = None
        try:
            cells = split(line)
        except ValueError as exc:
            cells, why = [], f"not a row of fields ({exc})"
        if why is None:
            if len(cells) < width:
                why = f"{len(cells)} fields, fewer than the header's {width} (cut short?)"
            elif len(cells) > width and any(cells[width:]):
                why = f"{len(cells)} fields, more than the header's {width}"
            elif i == last_index and not terminated and not _last_row_whole(cells, width, recent):
                why = "the last row has no line break and may be cut off"
        row: list[float] = []
        if why is None:
            for j in cols:
                cell = cells[j]
                if not cell:
                    if j in need:
                        why = f"no value in field {j + 1}"
                        break
                    row.append(math.nan)
                    continue
                try:
                    row.append(float(cell.replace(",", ".") if decimal_comma else cell))
                except ValueError:
                    why = f"field {j + 1} {cell!r} is not a number"
                    break
        if why is not None:
            dropped.append((lineno, why))
            logger.warning("%s: line %d dropped: %s", os.fspath(source), lineno, why)
            if len(dropped) > MAX_DAMAGED_ROWS:
                shown = "; ".join(f"line {n}: {w}" for n, w in dropped[:2])
                raise InputError(
                    source,
                    f"more than {MAX_DAMAGED_ROWS} damaged rows ({shown}; ...): the file is "
                    "damaged; refusing to read it",
                )
            continue
        rows.append(row)
        linenos.append(lineno)
        if text_column is not None:
            texts.append(cells[text_column])
        recent.append(cells)
        if len(recent) > 50:
            del recent[:25]
    values = np.asarray(rows, dtype=float).reshape(len(rows), len(cols))
    return TextRows(values=values, linenos=tuple(linenos), text=tuple(texts),
                    dropped=tuple(dropped))
