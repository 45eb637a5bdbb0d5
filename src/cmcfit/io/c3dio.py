"""Read and write C3D marker files with the pure-Python ``c3d`` package.

Why this package: ezc3d 1.7.2 refuses MIPS (SGI) files and has crashed the interpreter on a
malformed parameter section; the pure-Python ``c3d`` package (pinned, 0.6.0) reads all three
processor encodings and can only raise Python exceptions. Its failure modes, and what is done
about them: it trusts the header's counts blindly (they are checked against the file size
first); it raises anything at all on a malformed file (every exception becomes a one-line
:class:`~cmcfit.errors.InputError`); it only warns when the data run short (the size check makes
that an error); it decodes a DEC float parameter of 0.0 as -1.7e38 and then refuses DEC files
without analog channels (corrected while reading, :func:`_dec_zero_fix`); and its frame loop is
slow. So its parser is trusted with the header and the parameter section only, and the 3-D
points are decoded here, vectorised, from one read of exactly the bytes the header promises
(bit for bit what ``c3d.Reader.read_frames`` gives).

Reading takes the 3-D points only (analog channels are skipped, present or not), in any of the
three processor encodings (Intel, DEC, MIPS/SGI) and either storage (scaled 16-bit integers or
32-bit floats). ``POINT:UNITS`` (mm, cm or m) is converted to mm and kept in ``Trial.units``; a
point whose residual word is negative (occluded or otherwise invalid), or whose coordinates are
not finite, becomes NaN; labels lose their padding and come from ``POINT:LABELS`` then
``POINT:LABELS2``, ``POINT:LABELS3``, ... (more than 255 points); labels that are not UTF-8 are
read as Latin-1. Every failure on a malformed file is an :class:`~cmcfit.errors.InputError`
with a one-line cause, and memory stays a small multiple of the file's real size.

Writing produces an Intel, float-storage file in mm with no analog channels (labels past the
255th go to ``POINT:LABELS2``, ...), atomically.

The ``c3d`` package is imported only when a C3D file is read or written.
"""

from __future__ import annotations

import contextlib
import io
import logging
import math
import os
import struct
import warnings
from pathlib import Path

import numpy as np

from cmcfit.errors import InputError
from cmcfit.io.trial import Trial, printable

__all__ = ["MAX_WRITE_MARKERS", "read_c3d", "write_c3d"]

logger = logging.getLogger(__name__)

_BLOCK = 512
_PROCESSORS = {84: "intel", 85: "dec", 86: "mips"}
#: Labels per POINT:LABELS parameter (its dimensions are bytes).
_LABELS_PER_PARAM = 255
#: Most markers :func:`write_c3d` writes (POINT:USED is a 16-bit word).
MAX_WRITE_MARKERS = 65535
_INSTALL_HINT = "reading C3D files needs the 'c3d' package (pip install 'c3d==0.6.0')"


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 160 else text[:157] + "..."


def _cause(exc: BaseException) -> str:
    name = "struct.error" if isinstance(exc, struct.error) else type(exc).__name__
    return f"{name}: {_one_line(exc)}"


def _parse_parameters(path: Path, c3d, handle):
    """``c3d.Reader(handle)``, its failures told apart: the package asserts that the header
    and the parameters agree, and trips over a garbled parameter section in many ways."""
    try:
        return c3d.Reader(handle)
    except AssertionError as exc:
        raise InputError(path, f"header and parameters disagree ({_one_line(exc)})") from exc
    except (OSError, MemoryError):
        raise
    except Exception as exc:
        raise InputError(path, f"garbled parameter section ({_cause(exc)})") from exc


def _import_c3d(path: Path):
    try:
        import c3d
    except ImportError:
        raise InputError(path, _INSTALL_HINT) from None
    return c3d


@contextlib.contextmanager
def _lenient(c3d, repeated: list[str], analog: list[str]):
    """Let ``c3d`` 0.6.0 parse what labs write, while a file is read.

    - A parameter section that repeats a parameter (Vicon Nexus writes the PROCESSING group's
      subject measurements more than once): the package raises ``KeyError``. Here the later
      occurrence replaces the earlier one, as ezc3d does, so both readers see the same
      parameters; the names go to ``repeated``.
    - Analog counts that do not add up (header word 3 against ANALOG:USED × ANALOG:RATE /
      POINT:RATE): the package asserts. This reader needs only the points, so the analog
      checks become messages in ``analog``; the point checks (count, scale, rate) still
      assert, as they decide how the points are decoded.
    """
    module = c3d.c3d
    original_add = module.Group.add_param
    original_check = module.Manager._check_metadata

    def add_param(self, name, **kwargs):
        key = str(name).upper()
        if key in self._params:
            repeated.append(key)
            del self._params[key]
        return original_add(self, name, **kwargs)

    def check_metadata(self):
        header = self._header
        assert header.point_count == self.point_used, (
            f"inconsistent point count! {header.point_count} header != {self.point_used} "
            "POINT:USED"
        )
        assert header.scale_factor == self.point_scale, (
            f"inconsistent scale factor! {header.scale_factor} header != {self.point_scale} "
            "POINT:SCALE"
        )
        assert header.frame_rate == self.point_rate, (
            f"inconsistent frame rate! {header.frame_rate} header != {self.point_rate} "
            "POINT:RATE"
        )
        ratio = self.analog_rate / self.point_rate if self.point_rate else 0
        if header.analog_per_frame != ratio:
            analog.append(
                f"header says {header.analog_per_frame} analog samples per frame, ANALOG:RATE "
                f"/ POINT:RATE = {self.analog_rate:g} / {self.point_rate:g}"
            )
        count = self.analog_used * header.analog_per_frame
        if self.get("ANALOG:USED") is None and header.analog_count:
            analog.append(
                f"no ANALOG:USED parameter; the header's {header.analog_count} analog values "
                "per frame are taken"
            )
        elif header.analog_count != count:
            analog.append(
                f"header says {header.analog_count} analog values per frame, ANALOG:USED × "
                f"per frame = {self.analog_used} × {header.analog_per_frame}"
            )
        # the package's remaining checks only warn; keep them (logged at debug level)
        start = self.get("POINT:DATA_START")
        if start is None:
            warnings.warn("no POINT:DATA_START; using the header's data block", stacklevel=2)
        elif header.data_block != start.uint16_value:
            warnings.warn(
                f"inconsistent data block! {header.data_block} header != "
                f"{start.uint16_value} POINT:DATA_START",
                stacklevel=2,
            )
        if self.point_used > 0:
            missing = [k for k in ("POINT:LABELS", "POINT:DESCRIPTIONS") if self.get(k) is None]
        else:
            missing = []
            warnings.warn("No point data found in file.", stacklevel=2)
        if self.analog_used > 0:
            missing += [k for k in ("ANALOG:LABELS", "ANALOG:DESCRIPTIONS") if self.get(k) is None]
        else:
            warnings.warn("No analog data found in file.", stacklevel=2)
        for name in missing:
            warnings.warn(f"missing parameter {name}", stacklevel=2)

    module.Group.add_param = add_param
    module.Manager._check_metadata = check_metadata
    try:
        yield
    finally:
        module.Group.add_param = original_add
        module.Manager._check_metadata = original_check


@contextlib.contextmanager
def _dec_zero_fix(c3d):
    """Correct ``c3d`` 0.6.0's scalar DEC float decoding while a file is read.

    The package turns a DEC F_floating zero (exponent 0) into -1.7e38, so a DEC file without
    analog channels (``ANALOG:RATE`` = 0) fails its own consistency check ("inconsistent analog
    rate"). Exponent 0 means 0.0 (or, with the sign bit, DEC's reserved operand, read as NaN).
    The package's array decoder, used for the data, has no such problem.
    """
    module = c3d.c3d
    original = module.DEC_to_IEEE

    def fixed(uint_32):
        bits = int(uint_32)
        if (bits >> 7) & 0xFF == 0:
            return math.nan if bits & 0x8000 else 0.0
        return original(uint_32)

    module.DEC_to_IEEE = fixed
    try:
        yield
    finally:
        module.DEC_to_IEEE = original


def _precheck(path: Path, handle, size: int) -> None:
    """Check the C3D header bytes that the ``c3d`` package would trust blindly."""
    if size < _BLOCK:
        raise InputError(path, f"too short for a C3D file ({size} bytes; the header is 512)")
    head = handle.read(_BLOCK)
    parameter_block, magic = head[0], head[1]
    if magic != 0x50:
        raise InputError(path, f"not a C3D file (byte 2 is 0x{magic:02x}, expected 0x50)")
    n_file_blocks = -(-size // _BLOCK)
    if parameter_block < 1:
        raise InputError(
            path, "header points to parameter block 0 (blocks count from 1; usually 2)"
        )
    start = (parameter_block - 1) * _BLOCK
    if start + 4 > size:
        raise InputError(
            path,
            f"parameter section (block {parameter_block}) is not in the file "
            f"({n_file_blocks} blocks)",
        )
    handle.seek(start)
    _, _, n_blocks, processor = handle.read(4)
    if processor not in _PROCESSORS:
        raise InputError(
            path,
            f"unknown C3D processor type {processor} at parameter block {parameter_block} "
            "(expected 84 Intel, 85 DEC, 86 MIPS; is the header's parameter block right?)",
        )
    if n_blocks == 0:
        raise InputError(path, f"parameter section at block {parameter_block} is empty (0 blocks)")
    if start + n_blocks * _BLOCK > size:
        raise InputError(
            path,
            f"parameter section ({n_blocks} blocks from block {parameter_block}) runs past "
            f"the end of the file ({n_file_blocks} blocks)",
        )
    handle.seek(0)


def _strings(path: Path, param, name: str, limit: int) -> list[str]:
    """Decode at most ``limit`` strings of a C3D text parameter (dimensions: character width,
    then counts), without the package's per-element object arrays."""
    if param.bytes_per_element != -1:
        raise InputError(path, f"{name} is not a text parameter")
    dims = list(param.dimensions) or [len(param.bytes)]
    width = dims[0]
    count = 1
    for d in dims[1:]:
        count *= d
    raw = param.bytes
    if len(raw) < width * count:
        raise InputError(path, f"{name} is truncated ({len(raw)} of {width * count} bytes)")
    out = []
    for i in range(min(count, limit)):
        chunk = raw[i * width : (i + 1) * width]
        try:
            text = chunk.decode("utf-8")
        except UnicodeDecodeError:
            text = chunk.decode("latin-1")
        out.append(printable(text.strip(" \x00")))
    return out


def _labels(path: Path, reader, n_points: int) -> tuple[list[str], list[int]]:
    """Point labels from POINT:LABELS, LABELS2, LABELS3, ... (placeholders where missing)."""
    labels: list[str] = []
    for key in ["POINT:LABELS"] + [f"POINT:LABELS{i}" for i in range(2, 258)]:
        if len(labels) >= n_points:
            break
        param = reader.get(key)
        if param is None:
            break
        labels.extend(_strings(path, param, key, n_points - len(labels)))
    labels = labels[:n_points]
    unnamed = [i for i in range(n_points) if i >= len(labels) or not labels[i]]
    labels.extend([""] * (n_points - len(labels)))
    for i in unnamed:
        labels[i] = f"POINT{i + 1}"
    if unnamed:
        logger.warning(
            "%s: %d of %d points have no label; named POINT<n>", path, len(unnamed), n_points
        )
    return labels, unnamed


def _units(path: Path, reader) -> str:
    param = reader.get("POINT:UNITS")
    if param is None:
        logger.warning("%s: no POINT:UNITS; assuming mm", path)
        return "mm"
    units = " ".join(_strings(path, param, "POINT:UNITS", 4)).strip()
    if not units:
        logger.warning("%s: POINT:UNITS is blank; assuming mm", path)
        return "mm"
    return units


def _decode_points(
    c3d, raw: bytes, processor: str, scale: float, n_samples: int, n_points: int,
    frame_bytes: int,
) -> tuple[np.ndarray, int]:
    """Decode the 3-D points of the data section.

    Parameters
    ----------
    raw : bytes
        Exactly ``n_samples * frame_bytes`` bytes from the first data block.
    processor : {"intel", "dec", "mips"}
    scale : float
        POINT:SCALE (negative: float storage).

    Returns
    -------
    xyz : ndarray, shape (n_samples, n_points, 3)
        Coordinates in the stored unit, float32 precision (as the ``c3d`` package gives them);
        NaN where the residual word is negative or a value is not finite.
    n_bad : int
        Point samples whose residual says valid but whose coordinates are not finite.
    """
    frames = np.frombuffer(raw, dtype=np.uint8).reshape(n_samples, frame_bytes)
    is_float = scale < 0
    word = 4 if is_float else 2
    point_bytes = np.ascontiguousarray(frames[:, : 16 * n_points if is_float else 8 * n_points])
    endian = ">" if processor == "mips" else "<"
    if is_float:
        if processor == "dec":
            values = c3d.c3d.DEC_to_IEEE_BYTES(point_bytes.reshape(-1))
        else:
            values = point_bytes.reshape(-1).view(f"{endian}f4")
        words = values.reshape(n_samples, n_points, 4)
        last = words[..., 3]
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(last) & (np.trunc(last) >= 0)
        xyz = words[..., :3].astype(np.float64)
    else:
        words = point_bytes.reshape(-1).view(f"{endian}i{word}").reshape(n_samples, n_points, 4)
        valid = words[..., 3] >= 0
        # the c3d package's arithmetic: int16 × scale in float64, stored as float32
        xyz = words[..., :3].astype(np.float64)
        xyz *= abs(scale)
        xyz[...] = xyz.astype(np.float32)
    del words, point_bytes
    finite = np.isfinite(xyz).all(axis=-1)
    bad = int(np.count_nonzero(valid & ~finite))
    valid &= finite
    xyz[~valid] = np.nan
    return xyz, bad


def _uint16_or_float(param) -> int:
    """A frame count or number stored as a 16-bit word, or (files past 65535) a float."""
    if param.bytes_per_element == 4:
        value = float(param.float_value)
        return int(value) if math.isfinite(value) else -1
    return int(param.uint16_value)


def _sample_count(path: Path, reader) -> tuple[int, int, str]:
    """First frame number, number of samples and where the count came from.

    The C3D header holds the first and last frame as 16-bit words, and the samples in the
    file are ``last - first + 1`` (``c3d.Reader.last_frame`` takes POINT:FRAMES, a count, for a
    last frame number, one too many whenever the first frame is 1). A trial of more than
    65535 frames does not fit the header word, which then reads 65535: as ezc3d does, the
    count then comes from the parameters, TRIAL:ACTUAL_END_FIELD (a 32-bit last frame), else
    POINT:LONG_FRAMES, else POINT:FRAMES (a float in such files), whichever is given first.
    """
    first = int(reader.first_frame)
    header_last = int(reader.header.last_frame)
    n = header_last - int(reader.header.first_frame) + 1
    if header_last < 65535:
        return first, n, "header"
    param = reader.get("TRIAL:ACTUAL_END_FIELD")
    if param is not None and param.bytes_per_element == 2 and param.num_elements >= 2:
        words = param.uint16_array
        end = int(words[0]) + int(words[1]) * 65536
        if end >= header_last:
            return first, end - first + 1, "TRIAL:ACTUAL_END_FIELD"
    for key in ("POINT:LONG_FRAMES", "POINT:FRAMES"):
        param = reader.get(key)
        if param is not None:
            count = _uint16_or_float(param)
            if count > n:
                return first, count, key
    return first, n, "header"


def _analog_words(
    path: Path, reader, size: int, data_block: int, n_samples: int, n_points: int, word: int
) -> int:
    """Analog values stored per frame: header word 3 (the C3D specification's count), unless
    it does not fit the file and ANALOG:USED × ANALOG:RATE / POINT:RATE does."""
    header_words = int(reader.header.analog_count)
    if reader.get("ANALOG:USED") is None:  # the package would take the header's count twice
        return max(header_words, 0)
    n_analog = int(reader.analog_used)
    per_frame = reader.analog_rate / reader.point_rate if reader.point_rate else 0
    from_params = int(n_analog * per_frame) if n_analog and math.isfinite(per_frame) else 0
    if header_words == from_params or from_params < 0:
        return max(header_words, 0)
    start = (data_block - 1) * _BLOCK

    def fits(words: int) -> bool:
        return words >= 0 and start + n_samples * (4 * n_points + words) * word <= size

    chosen = header_words if fits(header_words) or not fits(from_params) else from_params
    (logger.warning if chosen != header_words else logger.debug)(
        "%s: inconsistent analog counts (header %d values per frame, parameters %d); the "
        "points are read with %d (the analog channels are not used)",
        path,
        header_words,
        from_params,
        chosen,
    )
    return max(chosen, 0)


def _read(path: Path, c3d, reader, handle, size: int, zero_is_gap: bool) -> Trial:
    from cmcfit.io._common import check_has_data, to_mm, unit_scale, zero_gaps

    processor = str(reader.proc_type).lower()
    n_points = int(reader.point_used)
    if n_points == 0:
        raise InputError(path, "no 3-D points in the file (POINT:USED is 0)")
    rate_hz = float(reader.point_rate)
    if not math.isfinite(rate_hz) or rate_hz <= 0:
        raise InputError(path, f"POINT:RATE must be positive, got {rate_hz:g}")
    scale = float(reader.point_scale)
    if not math.isfinite(scale) or scale == 0:
        raise InputError(path, f"POINT:SCALE must be finite and non-zero, got {scale:g}")
    first, n_samples, counted_from = _sample_count(path, reader)
    last = first + n_samples - 1
    if n_samples <= 0:
        raise InputError(path, f"no data rows (first frame {first}, last frame {last})")
    data_block = int(reader.header.data_block)
    if data_block < 1:
        raise InputError(path, f"data section starts at block {data_block}")
    word = 4 if scale < 0 else 2
    n_analog = int(reader.analog_used)
    analog_words = _analog_words(path, reader, size, data_block, n_samples, n_points, word)
    frame_bytes = (4 * n_points + analog_words) * word
    start = (data_block - 1) * _BLOCK
    needed = start + n_samples * frame_bytes
    if needed > size:
        raise InputError(
            path,
            f"header promises {n_samples} samples of {n_points} points ({needed} bytes) "
            f"but the file has {size} bytes",
        )
    labels, unnamed = _labels(path, reader, n_points)
    units = _units(path, reader)
    mm_per_unit = unit_scale(path, units)

    handle.seek(start)
    raw = handle.read(n_samples * frame_bytes)
    if len(raw) < n_samples * frame_bytes:  # the file shrank while being read
        raise InputError(path, f"file ends inside the data section ({len(raw)} bytes read)")
    markers, n_bad = _decode_points(
        c3d, raw, processor, scale, n_samples, n_points, frame_bytes
    )
    del raw
    if n_bad:
        logger.warning(
            "%s: %d point samples flagged valid hold non-finite coordinates; read as gaps",
            path,
            n_bad,
        )
    n_zero = zero_gaps(path, markers) if zero_is_gap else 0
    markers = to_mm(path, markers, mm_per_unit)
    meta: dict[str, object] = {
        "zero_gaps": n_zero,
        "processor": processor,
        "storage": "float" if scale < 0 else "integer",
        "point_scale": scale,
        "first_frame": first,
        "samples_from": counted_from,
        "analog_channels": n_analog,
    }
    if unnamed:
        meta["unnamed_points"] = [i + 1 for i in unnamed]
    trial = Trial(
        markers=markers,
        labels=tuple(labels),
        rate_hz=rate_hz,
        source=str(path),
        time_s=(first - 1 + np.arange(n_samples)) / rate_hz,
        units=units,
        format="c3d",
        meta=meta,
    )
    logger.debug(
        "%s: %d samples of %d points at %g Hz (%s, %s, %s)",
        path,
        n_samples,
        n_points,
        rate_hz,
        units,
        processor,
        meta["storage"],
    )
    return check_has_data(trial)


def _log_warnings(path: Path, caught: list) -> None:
    for item in caught:
        logger.debug("%s: c3d: %s", path, _one_line(item.message))


def read_c3d(path: str | os.PathLike, *, zero_is_gap: bool = True) -> Trial:
    """Read the 3-D points of a C3D file.

    Parameters
    ----------
    path : str or path-like
        The ``.c3d`` file (Intel, DEC or MIPS; integer or float storage). It is only read.

    Returns
    -------
    Trial
        ``markers`` of shape (n_samples, n_markers, 3), lab frame, mm (converted from
        POINT:UNITS), NaN where the residual word is negative; ``rate_hz`` from POINT:RATE;
        ``time_s`` = (frame − 1) / rate, s, so that frame 1 is at 0 s; ``labels`` stripped of
        padding (repeated labels are kept as they are; a marker map must pick one, see
        :class:`~cmcfit.io.markermap.MarkerMap`); ``meta["processor"]`` one of ``"intel"``,
        ``"dec"``, ``"mips"``, and ``meta["storage"]`` ``"integer"`` or ``"float"``.

    Raises
    ------
    InputError
        If the file is missing, empty, not a C3D file, malformed in any way the ``c3d`` package
        trips over, promises more data than it holds, has no points or only gaps, or a rate that
        is not positive.
    """
    from cmcfit.io._common import check_input_file

    path = check_input_file(path)
    c3d = _import_c3d(path)

    caught: list = []
    repeated: list[str] = []
    analog: list[str] = []
    try:
        with (
            open(path, "rb") as handle,
            warnings.catch_warnings(record=True) as caught,
            _dec_zero_fix(c3d),
            _lenient(c3d, repeated, analog),
        ):
            warnings.simplefilter("always")
            size = os.fstat(handle.fileno()).st_size
            _precheck(path, handle, size)
            reader = _parse_parameters(path, c3d, handle)
            if repeated:
                names = sorted(set(repeated))
                logger.warning(
                    "%s: the parameter section repeats %d parameters (%s); kept the last of "
                    "each, as ezc3d does",
                    path,
                    len(repeated),
                    ", ".join(names[:6]) + (", ..." if len(names) > 6 else ""),
                )
            for message in analog:
                logger.warning("%s: analog section: %s; reading the points only", path, message)
            trial = _read(path, c3d, reader, handle, size, zero_is_gap)
            if repeated:
                trial.meta["repeated_parameters"] = sorted(set(repeated))
            return trial
    except InputError:
        raise
    except MemoryError:
        raise InputError(path, "malformed C3D file (it asks for more memory than there is)") from None
    except OSError as exc:
        raise InputError(path, f"cannot read file ({exc.strerror or _one_line(exc)})") from exc
    except Exception as exc:  # the c3d package raises anything at all on bad input
        raise InputError(path, f"malformed C3D parameter ({_cause(exc)})") from exc
    finally:
        _log_warnings(path, caught)


def _first_frame(trial: Trial) -> int:
    """C3D frame number of the first sample, from its time (frame 1 at 0 s)."""
    t0 = float(np.asarray(trial.time_s, dtype=float)[0]) if trial.n_samples else 0.0
    k = t0 * trial.rate_hz
    if math.isfinite(k) and abs(k - round(k)) < 1e-3 and 0 <= round(k) < 65534:
        return round(k) + 1
    logger.info(
        "%s: first sample time %g s is not a frame of a C3D file; starting at frame 1",
        trial.source,
        t0,
    )
    return 1


def write_c3d(path: str | os.PathLike, trial: Trial) -> None:
    """Write a trial as a C3D file (Intel, float storage, mm, no analog), atomically.

    Parameters
    ----------
    path : str or path-like
        Destination file; replaced atomically (temporary file in the same directory, then
        :func:`os.replace`).
    trial : Trial
        Markers (n_samples, n_markers, 3), lab frame, mm, stored as 32-bit floats. A marker with
        any NaN coordinate in a sample is written as invalid (residual −1) and reads back as NaN.
        The first sample's time sets the first frame number. Labels 256 and on go to
        ``POINT:LABELS2``, ``POINT:LABELS3``, ...

    Raises
    ------
    InputError
        If the trial has no samples, more than 65535 markers, a label that is not printable
        ASCII or longer than 255 characters, a rate beyond 32-bit float, or the file cannot be
        written.
    """
    from cmcfit.io._common import atomic_write_bytes

    path = Path(path)
    n, m = trial.n_samples, len(trial.labels)
    if n == 0 or m == 0:
        raise InputError(path, "nothing to write: the trial has no samples or no markers")
    if m > MAX_WRITE_MARKERS:
        raise InputError(path, f"cannot write {m} markers to C3D (at most {MAX_WRITE_MARKERS})")
    for label in trial.labels:
        if not label.strip() or not label.isascii() or not label.isprintable():
            raise InputError(
                path, f"cannot write marker label {label!r} to C3D (empty, or not printable ASCII)"
            )
    width = max(len(label) for label in trial.labels)
    if width > 255:
        raise InputError(path, f"cannot write a {width}-character marker label to C3D (max 255)")
    if trial.rate_hz > float(np.finfo(np.float32).max):
        raise InputError(path, f"rate {trial.rate_hz:g} Hz does not fit a C3D file")
    if n > 0xFFFFFFFE:
        raise InputError(path, f"cannot write {n} samples to C3D")
    c3d = _import_c3d(path)

    points = np.zeros((n, m, 5), dtype=np.float32)
    valid = np.isfinite(trial.markers).all(axis=2)
    points[..., :3] = np.where(valid[..., None], trial.markers, 0.0)
    points[..., 3] = np.where(valid, 0.0, -1.0)
    no_analog = np.zeros((0, 0), dtype=np.float32)

    buffer = io.BytesIO()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            writer = c3d.Writer(
                point_rate=float(trial.rate_hz), analog_rate=0.0, point_scale=-1.0, point_units="mm"
            )
            group = writer.point_group
            for i in range(0, m, _LABELS_PER_PARAM):
                chunk = trial.labels[i : i + _LABELS_PER_PARAM]
                name = "LABELS" if i == 0 else f"LABELS{i // _LABELS_PER_PARAM + 1}"
                group.add_str(
                    name, "Point labels.", "".join(s.ljust(width) for s in chunk), width, len(chunk)
                )
            # the package would write DESCRIPTIONS with one entry per point, which does not fit
            # a parameter's byte-sized dimensions past 255 points
            k = min(m, _LABELS_PER_PARAM)
            group.add_str("DESCRIPTIONS", "Point descriptions.", " " * k, 1, k)
            writer.set_start_frame(_first_frame(trial))
            writer.add_frames([(points[s], no_analog) for s in range(n)])
            writer.write(buffer)
        except (struct.error, ValueError, OverflowError) as exc:
            raise InputError(path, f"cannot encode the trial as C3D ({_one_line(exc)})") from exc
    _log_warnings(path, caught)
    atomic_write_bytes(path, buffer.getvalue())
    logger.debug("%s: wrote %d samples of %d markers", path, n, m)
