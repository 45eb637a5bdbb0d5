"""Fuzzing the readers: mutated C3D, TRC, CSV and TSV files give a trial or an InputError.

Hypothesis mutates valid files (real c3d.org samples, files built from the C3D specification in
all three processor encodings, and the hand-made TRC/CSV/TSV fixtures) by byte flips, byte
overwrites, truncations, insertions and deletions, overwrites of C3D header words and parameter
values with boundary values, and replacements of text header cells, data cells and whole lines.
Each case must end, within a time bound, in a :class:`~cmcfit.io.Trial` that holds what a trial
promises or in an :class:`~cmcfit.errors.InputError` whose message is one line starting with the
file; any other exception, or a hang, fails. A trial that reads is also summarised (what
``cmcfit markers`` prints) and, if it has six markers, pushed through the relative motion and
the conditioning (where a :class:`~cmcfit.errors.FitError` is fine too).

The runs are derandomised (the same cases every time, so CI cannot flake); set
``CMCFIT_FUZZ_SCALE=10`` for ten times the cases, and ``CMCFIT_FUZZ_SEED`` for new ones. The
case count and time are recorded by ``test_fuzz_case_count`` and printed in the terminal
summary (see ``tests/conftest.py``).
"""

from __future__ import annotations

import functools
import json
import os
import signal
import struct
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from c3dspec import build_c3d
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

from cmcfit.errors import InputError
from cmcfit.io import MarkerMap, Trial, describe, read_trial, write_trial

DATA = Path(__file__).resolve().parent / "data"
SCALE = float(os.environ.get("CMCFIT_FUZZ_SCALE", "1"))
SEED = int(os.environ.get("CMCFIT_FUZZ_SEED", "0"))
#: Wall-time bound per case, s (the slowest real case takes a few ms).
CASE_LIMIT_S = 2.0
#: Cases the whole module must run.
pytestmark = pytest.mark.slow

MIN_CASES = 10_000
#: Cases per family (at ``CMCFIT_FUZZ_SCALE`` 1); each family's test checks its own count, so
#: the check does not depend on which tests ran before it.
FAMILIES = {"c3d bytes": 2600, "c3d fields": 2600, "c3d counts": 800, "trc bytes": 1500,
            "trc cells": 1700, "csv/tsv": 1300}
assert sum(FAMILIES.values()) >= MIN_CASES

COUNTS: Counter = Counter()
OUTCOMES: Counter = Counter()
ELAPSED: dict[str, float] = {}


def _examples(n: int) -> int:
    return max(1, int(n * SCALE))


def _settings(n: int):
    return settings(
        max_examples=_examples(n),
        deadline=None,
        database=None,
        derandomize=SEED == 0,
        suppress_health_check=list(HealthCheck),
        print_blob=True,
    )


def _seeded(f):
    return seed(SEED)(f) if SEED else f


# -- seed files --------------------------------------------------------------------------------


def _c3d_seeds() -> list[bytes]:
    rng = np.random.default_rng(0)
    pts = rng.uniform(-500, 500, (20, 6, 3))
    pts[rng.random((20, 6)) < 0.1] = np.nan
    labels = ["RMC3B", "RMC3H", "RMC2H", "RTMCB", "RTMCH", "RTMCU"]
    seeds = [
        build_c3d(pts, labels, processor="intel", storage="float"),
        build_c3d(pts, labels, processor="dec", storage="integer", analog_channels=2,
                  analog_per_frame=2, units="cm"),
        build_c3d(pts, labels, processor="mips", storage="float", units="m"),
        (DATA / "c3d" / "Sample02" / "sgi_int.c3d").read_bytes(),
        (DATA / "c3d" / "Sample02" / "dec_real.c3d").read_bytes(),
    ]
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "w.c3d"
        write_trial(path, Trial(pts, tuple(labels), rate_hz=100.0))
        seeds.append(path.read_bytes())
    return seeds


def _text_seeds() -> list[tuple[str, bytes]]:
    names = ["trc/opensim.trc", "trc/motive_m.trc", "trc/nexus.trc", "trc/spaces.trc",
             "csv/header.csv", "csv/semicolon.csv", "tsv/qualisys.tsv", "tsv/qualisys_nocols.tsv"]
    return [(Path(n).suffix, (DATA / n).read_bytes()) for n in names]


C3D_SEEDS = _c3d_seeds()
TEXT_SEEDS = _text_seeds()
TRC_SEEDS = [(s, b) for s, b in TEXT_SEEDS if s == ".trc"]
OTHER_TEXT_SEEDS = [(s, b) for s, b in TEXT_SEEDS if s != ".trc"]

_C3D_HEADER_WORDS = [0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22]
_C3D_PARAMS = [b"USED", b"SCALE", b"RATE", b"FRAMES", b"DATA_START", b"LABELS", b"UNITS",
               b"ACTUAL_START_FIELD", b"ACTUAL_END_FIELD", b"LONG_FRAMES", b"DESCRIPTIONS"]
_BOUNDARY = [b"\x00", b"\x01", b"\x7f", b"\x80", b"\xff", b"\x00\x00", b"\xff\xff", b"\xff\x7f",
             b"\x00\x80", b"\x01\x00", b"\x00\x00\x80\x7f", b"\x00\x00\xc0\x7f",
             b"\x00\x00\x80\xff", b"\xff\xff\xff\xff", b"\x00\x00\x00\x00", b"\x00\x00\x80\xbf"]
_TOKENS = ["0", "-1", "1", "nan", "NaN", "inf", "-inf", "1e308", "-1e308", "1e-320", "", " ",
           "2147483648", "99999999999999999999", "m", "cm", "mm", "furlong", "\u00e9", "\ufffd",
           "\t", "\t\t\t", "\n", "\r", "#", ",", ";", "X1", "Frame#", "Time", "PathFileType",
           "MARKER_NAMES", "FREQUENCY", "0x10", "1,5", "--", "H1", "H1#2", "\x00", "12.5.3"]


# -- mutations ---------------------------------------------------------------------------------

positions = st.floats(min_value=0.0, max_value=1.0, exclude_max=True)
byte_ops = st.one_of(
    st.tuples(st.just("flip"), positions, st.integers(1, 255)),
    st.tuples(st.just("set"), positions, st.integers(0, 255)),
    st.tuples(st.just("truncate"), positions),
    st.tuples(st.just("insert"), positions, st.binary(min_size=1, max_size=16)),
    st.tuples(st.just("delete"), positions, st.integers(1, 64)),
)


def _at(data: bytearray, where: float, head: int | None = None) -> int:
    span = len(data) if head is None else min(len(data), head)
    return int(where * max(span, 1))


def _apply_byte_op(data: bytearray, op: tuple, head: int | None) -> bytearray:
    kind, where = op[0], op[1]
    if not data:
        return data
    at = _at(data, where, head)
    at = min(at, len(data) - 1)
    if kind == "flip":
        data[at] ^= op[2]
    elif kind == "set":
        data[at] = op[2]
    elif kind == "truncate":
        del data[at:]
    elif kind == "insert":
        data[at:at] = op[2]
    elif kind == "delete":
        del data[at : at + op[2]]
    return data


def _field_targets(data: bytes) -> list[int]:
    """Offsets of C3D header words and of the value bytes of well-known parameters."""
    targets = list(_C3D_HEADER_WORDS)
    targets += [512, 513, 514, 515]
    for name in _C3D_PARAMS:
        at = data.find(name, 512, 512 * 20)
        while at >= 0:
            targets.append(at + len(name) + 2)  # bytes per element, dimensions, value...
            targets.append(at + len(name) + 4)
            targets.append(at - 1)  # the group id
            at = data.find(name, at + 1, 512 * 20)
    return targets


# -- the check ---------------------------------------------------------------------------------


class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang(f"a case took longer than {CASE_LIMIT_S} s")


def _pipeline(trial: Trial) -> None:
    """What a reader's output meets next: the marker summary, a map, the relative motion."""
    info = describe(trial)
    json.dumps(info, allow_nan=False)
    if len(trial.labels) < 6:
        return
    from cmcfit.fitting.conditioning import condition
    from cmcfit.fitting.motion import relative_motion

    mm = MarkerMap(dict(zip(("H1", "H2", "H3", "T1", "T2", "T3"), trial.selectors[:6])))
    markers = mm.apply(trial)
    motion = relative_motion(markers, source=trial.source, min_samples=1)
    if motion.n >= 100:
        condition(motion, trial.rate_hz)


def _check(path: Path, data: bytes, kind: str) -> None:
    path.write_bytes(data)
    COUNTS[kind] += 1
    use_alarm = hasattr(signal, "setitimer")
    if use_alarm:
        previous = signal.signal(signal.SIGALRM, _alarm)
        signal.setitimer(signal.ITIMER_REAL, CASE_LIMIT_S)
    try:
        try:
            trial = read_trial(path)
        except InputError as exc:
            message = str(exc)
            assert "\n" not in message and message.startswith(f"{path}: "), message
            OUTCOMES[kind, "refused"] += 1
            return
        n, m, three = trial.markers.shape
        assert three == 3 and n >= 1 and m >= 1 and len(trial.labels) == m
        assert np.isfinite(trial.rate_hz) and trial.rate_hz > 0
        assert trial.time_s.shape == (n,)
        assert not np.isinf(trial.markers).any()
        assert np.isfinite(trial.markers).any()
        OUTCOMES[kind, "read"] += 1
        try:
            _pipeline(trial)
        except InputError as exc:  # FitError included
            assert "\n" not in str(exc)
    finally:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def _timed(kind: str):
    """Time a family's test, then check that its cases ran and that both outcomes occurred."""

    def deco(f):
        @functools.wraps(f)
        def wrapper(*a, **kw):
            before = COUNTS[kind], OUTCOMES[kind, "read"], OUTCOMES[kind, "refused"]
            t0 = time.perf_counter()
            try:
                f(*a, **kw)
            finally:
                ELAPSED[kind] = ELAPSED.get(kind, 0.0) + time.perf_counter() - t0
            ran = COUNTS[kind] - before[0]
            read = OUTCOMES[kind, "read"] - before[1]
            refused = OUTCOMES[kind, "refused"] - before[2]
            summary = f"{kind}: {ran} cases ({read} read, {refused} refused)"
            if "record_property" in kw:  # shown by conftest's fuzzing section
                kw["record_property"]("fuzz_summary",
                                      f"fuzz {summary} in {time.perf_counter() - t0:.1f} s, "
                                      "no crash or hang")
            assert ran >= _examples(FAMILIES[kind]), summary
            assert read and refused, summary

        return wrapper

    return deco


# -- C3D -------------------------------------------------------------------------------------------


@_timed("c3d bytes")
def test_fuzz_c3d_bytes(work, record_property):
    """Byte flips, overwrites, truncations, insertions, deletions; half of them aimed at the
    header and the parameter section."""

    @_settings(FAMILIES["c3d bytes"])
    @_seeded
    @given(st.integers(0, len(C3D_SEEDS) - 1), st.lists(byte_ops, min_size=1, max_size=6),
           st.booleans())
    def case(which, ops, aim_at_head):
        data = bytearray(C3D_SEEDS[which])
        head = 512 * 12 if aim_at_head else None
        for op in ops:
            data = _apply_byte_op(data, op, head)
        _check(work / "case.c3d", bytes(data), "c3d bytes")

    case()


@_timed("c3d fields")
def test_fuzz_c3d_fields(work, record_property):
    """Header words and parameter values overwritten with boundary values (0, -1, 0x7fff,
    0x8000, NaN, inf, ...) or random bytes."""

    @_settings(FAMILIES["c3d fields"])
    @_seeded
    @given(st.integers(0, len(C3D_SEEDS) - 1),
           st.lists(st.tuples(st.integers(0, 10_000),
                              st.one_of(st.sampled_from(_BOUNDARY),
                                        st.binary(min_size=1, max_size=4))),
                    min_size=1, max_size=4))
    def case(which, writes):
        data = bytearray(C3D_SEEDS[which])
        targets = _field_targets(bytes(data))
        for pick, value in writes:
            at = targets[pick % len(targets)]
            data[at : at + len(value)] = value
        _check(work / "case.c3d", bytes(data[: len(C3D_SEEDS[which]) + 8]), "c3d fields")

    case()


@_timed("c3d counts")
def test_fuzz_c3d_counts(work, record_property):
    """Counts and pointers set to values that point past the end: frames, points, blocks."""

    @_settings(FAMILIES["c3d counts"])
    @_seeded
    @given(st.integers(0, len(C3D_SEEDS) - 1), st.sampled_from([0, 2, 4, 6, 8, 16, 18]),
           st.integers(0, 0xFFFF), st.integers(0, 3))
    def case(which, word, value, cut):
        data = bytearray(C3D_SEEDS[which])
        endian = ">" if data[512 + 3] == 86 else "<"
        if word == 0:
            data[0] = value & 0xFF
        else:
            struct.pack_into(endian + "H", data, word, value)
        if cut:
            data = data[: len(data) * (4 - cut) // 4]
        _check(work / "case.c3d", bytes(data), "c3d counts")

    case()


# -- TRC, CSV, TSV -------------------------------------------------------------------------------

cell_ops = st.one_of(
    st.tuples(st.just("cell"), st.integers(0, 60), st.integers(0, 40), st.sampled_from(_TOKENS)),
    st.tuples(st.just("cell"), st.integers(0, 60), st.integers(0, 40),
              st.text(max_size=8)),
    st.tuples(st.just("drop_line"), st.integers(0, 60)),
    st.tuples(st.just("dup_line"), st.integers(0, 60)),
    st.tuples(st.just("swap_lines"), st.integers(0, 60), st.integers(0, 60)),
    st.tuples(st.just("cut_line"), st.integers(0, 60), positions),
)


def _apply_cell_op(text: str, op: tuple, sep: str) -> str:
    lines = text.split("\n")
    if not lines:
        return text
    i = op[1] % len(lines)
    kind = op[0]
    if kind == "cell":
        cells = lines[i].split(sep)
        cells[op[2] % len(cells)] = op[3]
        lines[i] = sep.join(cells)
    elif kind == "drop_line":
        del lines[i]
    elif kind == "dup_line":
        lines.insert(i, lines[i])
    elif kind == "swap_lines":
        j = op[2] % len(lines)
        lines[i], lines[j] = lines[j], lines[i]
    elif kind == "cut_line":
        lines[i] = lines[i][: int(op[2] * len(lines[i]))]
    return "\n".join(lines)


def _separator(suffix: str, text: str) -> str:
    if suffix == ".csv":
        return ";" if ";" in text else ","
    return "\t" if "\t" in text else " "


@_timed("trc bytes")
def test_fuzz_trc_bytes(work, record_property):
    """Byte-level mutations of TRC files (which must stay or stop being text, UTF-8 or not)."""

    @_settings(FAMILIES["trc bytes"])
    @_seeded
    @given(st.integers(0, len(TRC_SEEDS) - 1), st.lists(byte_ops, min_size=1, max_size=6))
    def case(which, ops):
        _, raw = TRC_SEEDS[which]
        data = bytearray(raw)
        for op in ops:
            data = _apply_byte_op(data, op, None)
        _check(work / "case.trc", bytes(data), "trc bytes")

    case()


@_timed("trc cells")
def test_fuzz_trc_cells(work, record_property):
    """TRC header fields (DataRate, NumFrames, Units, ...), labels and data cells replaced with
    boundary tokens; lines dropped, duplicated, swapped and cut."""

    @_settings(FAMILIES["trc cells"])
    @_seeded
    @given(st.integers(0, len(TRC_SEEDS) - 1), st.lists(cell_ops, min_size=1, max_size=5),
           st.booleans())
    def case(which, ops, header_only):
        suffix, raw = TRC_SEEDS[which]
        text = raw.decode("utf-8")
        sep = _separator(suffix, text)
        for op in ops:
            if header_only and op[0] == "cell":
                op = (op[0], op[1] % 5, *op[2:])
            text = _apply_cell_op(text, op, sep)
        _check(work / "case.trc", text.encode("utf-8", "surrogatepass"), "trc cells")

    case()


@_timed("csv/tsv")
def test_fuzz_csv_and_tsv(work, record_property):
    """The CSV and Qualisys TSV fixtures under byte and cell mutations."""

    @_settings(FAMILIES["csv/tsv"])
    @_seeded
    @given(st.integers(0, len(OTHER_TEXT_SEEDS) - 1),
           st.lists(st.one_of(byte_ops, cell_ops), min_size=1, max_size=5))
    def case(which, ops):
        suffix, raw = OTHER_TEXT_SEEDS[which]
        data = bytearray(raw)
        for op in ops:
            if op[0] in ("flip", "set", "truncate", "insert", "delete"):
                data = _apply_byte_op(data, op, None)
            else:
                text = data.decode("utf-8", "replace")
                data = bytearray(_apply_cell_op(text, op, _separator(suffix, text)).encode())
        _check(work / f"case{suffix}", bytes(data), "csv/tsv")

    case()
