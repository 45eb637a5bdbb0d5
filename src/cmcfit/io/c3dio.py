"""Read and write C3D marker files with the pure-Python ``c3d`` package.

Reading takes the 3-D points only (analog channels are skipped), in any of the three processor
encodings (Intel, DEC, MIPS/SGI) and either storage (scaled 16-bit integers or 32-bit floats).
``POINT:UNITS`` (mm, cm or m) is converted to mm; a point whose residual word is negative
(occluded or otherwise invalid) becomes NaN; labels lose their padding. Before anything is
allocated the header counts are checked against the file size, and every failure of the ``c3d``
package on a malformed file becomes an :class:`~cmcfit.errors.InputError` with a one-line cause.

Writing produces an Intel, float-storage file in mm with no analog channels, atomically.

The ``c3d`` package is imported only when a C3D file is read or written.
"""

from __future__ import annotations

import io
import logging
import math
import os
import struct
import warnings
from pathlib import Path

import numpy as np

from cmcfit.errors import InputError
from cmcfit.io.trial import Trial

__all__ = ["read_c3d", "write_c3d"]

logger = logging.getLogger(__name__)

_BLOCK = 512
_PROCESSORS = {84: "intel", 85: "dec", 86: "mips"}
#: Most markers :func:`write_c3d` writes (one POINT:LABELS parameter; no LABELS2).
MAX_WRITE_MARKERS = 255


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 160 else text[:157] + "..."


def _precheck(path: Path, handle, size: int) -> None:
    """Check the C3D header bytes that the ``c3d`` package would trust blindly."""
    if size < _BLOCK:
        raise InputError(path, f"too short for a C3D file ({size} bytes; the header is 512)")
    head = handle.read(_BLOCK)
    parameter_block, magic = head[0], head[1]
    if magic != 0x50:
        raise InputError(path, f"not a C3D file (byte 2 is 0x{magic:02x}, expected 0x50)")
    start = (parameter_block - 1) * _BLOCK
    if parameter_block < 1 or start + 4 > size:
        raise InputError(path, f"parameter section (block {parameter_block}) is not in the file")
    handle.seek(start)
    _, _, n_blocks, processor = handle.read(4)
    if processor not in _PROCESSORS:
        raise InputError(
            path, f"unknown C3D processor type {processor} (expected 84 Intel, 85 DEC, 86 MIPS)"
        )
    if start + n_blocks * _BLOCK > size:
        raise InputError(
            path, f"parameter section ({n_blocks} blocks) runs past the end of the file"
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
        out.append(text.strip(" \x00"))
    return out


def _labels(path: Path, reader, n_points: int) -> tuple[list[str], list[int]]:
    labels: list[str] = []
    for key in ["POINT:LABELS"] + [f"POINT:LABELS{i}" for i in range(2, 100)]:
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


def _read(path: Path, reader, size: int) -> Trial:
    from cmcfit.io import check_has_data, unit_scale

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
    first, last = int(reader.first_frame), int(reader.last_frame)
    n_samples = last - first + 1
    if n_samples <= 0:
        raise InputError(path, f"no data rows (first frame {first}, last frame {last})")
    data_block = int(reader.header.data_block)
    if data_block < 1:
        raise InputError(path, f"data section starts at block {data_block}")
    word = 4 if scale < 0 else 2
    n_analog = int(reader.analog_used)
    analog_words = n_analog * int(reader.analog_per_frame) if n_analog else 0
    if analog_words < 0:
        raise InputError(path, f"negative analog sample count per frame ({analog_words})")
    frame_bytes = (4 * n_points + analog_words) * word
    needed = (data_block - 1) * _BLOCK + n_samples * frame_bytes
    if needed > size:
        raise InputError(
            path,
            f"header promises {n_samples} samples of {n_points} points ({needed} bytes) "
            f"but the file has {size} bytes",
        )
    labels, unnamed = _labels(path, reader, n_points)
    units = _units(path, reader)
    mm_per_unit = unit_scale(path, units)

    markers = np.full((n_samples, n_points, 3), np.nan)
    count = 0
    for _, points, _ in reader.read_frames(copy=False):
        if count == n_samples:
            break
        valid = points[:, 3] >= 0
        markers[count, valid] = points[valid, :3]
        count += 1
    if count < n_samples:
        raise InputError(path, f"file ends after {count} of {n_samples} samples")
    markers *= mm_per_unit
    meta: dict[str, object] = {
        "processor": processor,
        "storage": "float" if scale < 0 else "integer",
        "point_scale": scale,
        "first_frame": first,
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


def read_c3d(path: str | os.PathLike) -> Trial:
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
        padding; ``meta["processor"]`` one of ``"intel"``, ``"dec"``, ``"mips"``, and
        ``meta["storage"]`` ``"integer"`` or ``"float"``.

    Raises
    ------
    InputError
        If the file is missing, empty, not a C3D file, malformed in any way the ``c3d`` package
        trips over, promises more data than it holds, has no points or only gaps, or a rate that
        is not positive.
    """
    from cmcfit.io import check_input_file

    path = check_input_file(path)
    import c3d

    caught: list = []
    try:
        with open(path, "rb") as handle, warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            size = os.fstat(handle.fileno()).st_size
            _precheck(path, handle, size)
            reader = c3d.Reader(handle)
            return _read(path, reader, size)
    except InputError:
        raise
    except OSError as exc:
        raise InputError(path, f"cannot read file ({exc.strerror or _one_line(exc)})") from exc
    except Exception as exc:  # the c3d package raises anything at all on bad input
        cause = f"{type(exc).__name__}: {_one_line(exc)}"
        raise InputError(path, f"malformed C3D file ({cause})") from exc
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
        The first sample's time sets the first frame number.

    Raises
    ------
    InputError
        If the trial has no samples, more than 255 markers, a label that is not printable ASCII
        or longer than 255 characters, a rate beyond 32-bit float, or the file cannot be written.
    """
    from cmcfit.io import atomic_write_bytes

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
    import c3d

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
            writer.point_group.add_str(
                "LABELS",
                "Point labels.",
                "".join(label.ljust(width) for label in trial.labels),
                width,
                m,
            )
            writer.set_start_frame(_first_frame(trial))
            writer.add_frames([(points[k], no_analog) for k in range(n)])
            writer.write(buffer)
        except (struct.error, ValueError, OverflowError) as exc:
            raise InputError(path, f"cannot encode the trial as C3D ({_one_line(exc)})") from exc
    _log_warnings(path, caught)
    atomic_write_bytes(path, buffer.getvalue())
    logger.debug("%s: wrote %d samples of %d markers", path, n, m)
