"""A small C3D writer built from the C3D specification, independent of the ``c3d`` package.

Tests use it to make files the package's writer cannot (DEC and MIPS encodings, integer storage,
analog channels, more than 255 points with ``POINT:LABELS2``, odd units), so that the reader is
checked against the format itself rather than against the library it is built on.

Layout written (all blocks 512 bytes): block 1 the header; block 2 on the parameter section
(groups POINT, ANALOG, TRIAL); then the data section, frame after frame: for each point X, Y, Z
and a residual word (-1 for an invalid point), then the analog words of the frame. Integers and
IEEE floats are little-endian for Intel and DEC and big-endian for MIPS; DEC floats are VAX
F_floating (exponent bias 128 rather than 126 relative to IEEE, 16-bit words swapped).
"""

from __future__ import annotations

import struct

import numpy as np

PROCESSOR = {"intel": 84, "dec": 85, "mips": 86}


def _endian(processor: str) -> str:
    return ">" if processor == "mips" else "<"


def float_bytes(values, processor: str) -> bytes:
    """32-bit floats in the encoding of ``processor``."""
    v = np.asarray(values, dtype=np.float32).ravel()
    if processor != "dec":
        return v.astype(_endian(processor) + "f4").tobytes()
    bits = v.view("<u4").astype(np.uint64)
    nonzero = (bits & 0x7FFFFFFF) != 0
    bits = np.where(nonzero, bits + (2 << 23), 0).astype(np.uint32)  # exponent + 2
    hi = (bits >> 16).astype("<u2")
    lo = (bits & 0xFFFF).astype("<u2")
    return np.column_stack([hi, lo]).astype("<u2").tobytes()


def int_bytes(values, processor: str, fmt: str = "h") -> bytes:
    e = _endian(processor)
    return b"".join(struct.pack(e + fmt, int(x)) for x in np.ravel(values))


class _Params:
    def __init__(self, processor: str):
        self.processor = processor
        self.records: list[bytes] = []

    def group(self, gid: int, name: str, desc: str = "") -> None:
        n = name.encode()
        d = desc.encode()
        body = struct.pack("B", len(d)) + d
        self.records.append(
            struct.pack("bb", len(n), -gid) + n + int_bytes([2 + len(body)], self.processor) + body
        )

    def param(self, gid: int, name: str, bpe: int, dims: list[int], data: bytes) -> None:
        n = name.encode()
        body = struct.pack("bB", bpe, len(dims)) + bytes(dims) + data + b"\x00"
        self.records.append(
            struct.pack("bb", len(n), gid) + n + int_bytes([2 + len(body)], self.processor) + body
        )

    def text(self, gid: int, name: str, strings: list[str], width: int | None = None) -> None:
        if len(strings) == 1 and width is None:
            raw = strings[0].encode("latin-1")
            self.param(gid, name, -1, [len(raw)], raw)
            return
        w = width or max(len(s.encode("latin-1")) for s in strings)
        raw = b"".join(s.encode("latin-1").ljust(w) for s in strings)
        self.param(gid, name, -1, [w, len(strings)], raw)

    def raw_text(self, gid: int, name: str, chunks: list[bytes], width: int) -> None:
        self.param(gid, name, -1, [width, len(chunks)], b"".join(c.ljust(width) for c in chunks))

    def int16(self, gid: int, name: str, value: int) -> None:
        self.param(gid, name, 2, [], int_bytes([value], self.processor))

    def float32(self, gid: int, name: str, value: float) -> None:
        self.param(gid, name, 4, [], float_bytes([value], self.processor))

    def section(self) -> bytes:
        body = b"".join(self.records)
        n_blocks = -(-(4 + len(body) + 2) // 512)
        head = bytes([1, 0x50, n_blocks, PROCESSOR[self.processor]])
        out = head + body
        return out + b"\x00" * (n_blocks * 512 - len(out))


def build_c3d(
    points: np.ndarray,
    labels: list[str] | list[bytes],
    *,
    rate: float = 100.0,
    units: str = "mm",
    processor: str = "intel",
    storage: str = "float",
    scale: float = 0.1,
    analog_channels: int = 0,
    analog_per_frame: int = 0,
    first_frame: int = 1,
    label_width: int | None = None,
) -> bytes:
    """Bytes of a C3D file holding ``points``.

    Parameters
    ----------
    points : ndarray, shape (n_samples, n_points, 3)
        Positions in ``units``; a point with any NaN is written invalid (residual −1).
    labels : list of str or bytes, length n_points
        Labels; bytes are written as they are (e.g. Latin-1). More than 255 go to LABELS2, ...
    processor : {"intel", "dec", "mips"}
    storage : {"float", "integer"}
        Integer storage writes ``round(value / scale)`` as 16-bit words.
    analog_channels, analog_per_frame : int
        Analog words (zeros) after the points of every frame.
    """
    points = np.asarray(points, dtype=float)
    n, m, _ = points.shape
    is_float = storage == "float"
    point_scale = -abs(scale) if is_float else abs(scale)
    p = _Params(processor)
    p.group(1, "POINT", "3-D point parameters")
    p.int16(1, "USED", m)
    p.float32(1, "SCALE", point_scale)
    p.float32(1, "RATE", rate)
    if n <= 32767:
        p.int16(1, "FRAMES", n)
    else:  # an unsigned word, saturated past 65535 (TRIAL:ACTUAL_END_FIELD holds the last frame)
        p.param(1, "FRAMES", 2, [], int_bytes([min(n, 65535)], processor, "H"))
    p.text(1, "UNITS", [units])
    raw_labels = [s if isinstance(s, bytes) else s.encode("latin-1") for s in labels]
    width = label_width or max(len(s) for s in raw_labels)
    for i in range(0, m, 255):
        name = "LABELS" if i == 0 else f"LABELS{i // 255 + 1}"
        p.raw_text(1, name, raw_labels[i : i + 255], width)
    p.group(2, "ANALOG", "analog parameters")
    p.int16(2, "USED", analog_channels)
    p.float32(2, "RATE", rate * analog_per_frame)
    if analog_channels:
        p.text(2, "LABELS", [f"A{i + 1}" for i in range(analog_channels)])
        p.text(2, "DESCRIPTIONS", [" "] * analog_channels, 1)
    p.group(3, "TRIAL", "")
    last = first_frame + n - 1
    p.param(3, "ACTUAL_START_FIELD", 2, [2],
            int_bytes([first_frame & 0xFFFF, first_frame >> 16], processor, "H"))
    p.param(3, "ACTUAL_END_FIELD", 2, [2], int_bytes([last & 0xFFFF, last >> 16], processor, "H"))
    # DATA_START last, once the parameter section's size is known (the value has a fixed size)
    p.int16(1, "DATA_START", 0)
    section = p.section()
    data_block = 2 + len(section) // 512
    p.records[-1] = p.records[-1][:-3] + int_bytes([data_block], processor) + b"\x00"
    section = p.section()

    e = _endian(processor)
    header = bytearray(512)
    header[0] = 2
    header[1] = 0x50
    words = [m, analog_channels * analog_per_frame, min(first_frame, 65535), min(last, 65535), 10]
    header[2:12] = b"".join(struct.pack(e + "H", w) for w in words)
    header[12:16] = float_bytes([point_scale], processor)
    header[16:18] = struct.pack(e + "H", data_block)
    header[18:20] = struct.pack(e + "H", analog_per_frame)
    header[20:24] = float_bytes([rate], processor)

    valid = np.isfinite(points).all(axis=2)
    body = np.zeros((n, m, 4))
    body[..., :3] = np.where(valid[..., None], points, 0.0)
    body[..., 3] = np.where(valid, 0.0, -1.0)
    analog = np.zeros((n, analog_channels * analog_per_frame))
    if is_float:
        frames = np.concatenate([body.reshape(n, -1), analog], axis=1)
        data = float_bytes(frames, processor)
    else:
        ints = body.copy()
        ints[..., :3] = np.round(ints[..., :3] / abs(scale))
        frames = np.concatenate([ints.reshape(n, -1), analog], axis=1)
        data = frames.astype(e + "i2").tobytes()
    data += b"\x00" * (-len(data) % 512)
    return bytes(header) + section + data
