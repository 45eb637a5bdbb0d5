"""Files cut short: every text format cut at every offset of its last three rows, and at random
offsets of its body and header, and C3D files cut at random offsets of their data block.

Each cut file is read, and the outcome must be one of:

- refused (a one-line :class:`~cmcfit.errors.InputError`);
- read, the rows that were cut dropped and said (a warning naming the file and the line), every
  value read equal to the intact file's value of the same row (markers and times; NaN where the
  intact file has a gap);
- read whole (a cut at a line end, or a last row complete but for its line break, kept).

A value that is not in the intact file, a cut row read without a word, or any other exception
fails the test. The files are the real Heidelberg Qualisys exports (``tests/data/heidelberg``;
the first rows of each, as a whole trial is slow to read thousands of times, and the whole of
one at random offsets), the same real data written by cmcfit as TRC, TSV and CSV (fixed-format
writers), the hand-made layouts of ``tests/data/trc``, ``tsv`` and ``csv`` (OpenSim, Motive,
Nexus, Cortex, Qualisys TSV, Motive CSV), and the real C3D samples of ``tests/data/c3d``. The
case counts per format are printed in the test summary (``cut files: ...``).
"""

from __future__ import annotations

import logging
import random
import re
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from cmcfit.errors import InputError
from cmcfit.io import Trial, read_trial, write_trial

DATA = Path(__file__).resolve().parents[1] / "data"
HEIDELBERG = sorted((DATA / "heidelberg").glob("*.csv"))
#: Data rows kept of each real trial for the every-offset cuts.
HEAD_ROWS = 5
#: Random cuts per file in its body, and in its header.
BODY_CUTS, HEADER_CUTS = 40, 10
_BREAK = re.compile(r"\r\n|\r|\n")

COUNTS: Counter = Counter()


class _Said(logging.Handler):
    """Collects the readers' warnings."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


@pytest.fixture
def said():
    handler = _Said()
    logger = logging.getLogger("cmcfit.io")
    old = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING)
    try:
        yield handler
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old)


def _head(path: Path, n_rows: int) -> str:
    """The header and the first ``n_rows`` data rows of a real trial, as the file holds them."""
    text = path.read_text(encoding="utf-8")
    lines = text.splitlines(keepends=True)
    return "".join(lines[: 1 + n_rows])


def _bases(tmp: Path) -> list[tuple[str, str, str]]:
    """(format, name, intact text) of every file cut; the suffix follows the format."""
    bases = []
    for p in HEIDELBERG[::2]:  # an abduction and a flexion trial
        bases.append(("qualisys csv", p.name, _head(p, HEAD_ROWS)))
    # the real data written by cmcfit's own (fixed-format) writers
    src = tmp / "head.csv"
    src.write_text(_head(HEIDELBERG[0], HEAD_ROWS))
    real = read_trial(src)
    for suffix, fmt in ((".trc", "trc"), (".tsv", "tsv"), (".csv", "csv")):
        out = tmp / f"real{suffix}"
        write_trial(out, real)
        bases.append((fmt, f"Heidelberg head as {suffix}", out.read_text()))
    for p in sorted((DATA / "trc").glob("*.trc")):
        bases.append(("trc", p.name, p.read_text(encoding="cp1252")))
    for p in sorted((DATA / "tsv").glob("*.tsv")):
        bases.append(("tsv", p.name, p.read_text(encoding="utf-8")))
    for name in ("header.csv", "semicolon.csv"):
        bases.append(("csv", name, (DATA / "csv" / name).read_text(encoding="utf-8")))
    bases.append(("motive csv", "motive.csv", (DATA / "csv" / "motive.csv").read_text()))
    return bases


_SUFFIX = {"qualisys csv": ".csv", "csv": ".csv", "motive csv": ".csv", "trc": ".trc",
           "tsv": ".tsv"}


def _rows(text: str, n: int) -> list[tuple[int, int, int]]:
    """(start, content end, line number) of the last ``n`` non-blank lines, the data rows of
    these files (no comment or blank line among them); a last line without a line break too."""
    out = []
    start, lineno = 0, 1
    for m in _BREAK.finditer(text):
        if text[start:m.start()].strip():
            out.append((start, m.start(), lineno))
        start, lineno = m.end(), lineno + 1
    if text[start:].strip():
        out.append((start, len(text), lineno))
    return out[-n:]


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


def _check_cut(path: Path, text: str, cut: int, intact: Trial, rows, said: _Said) -> str:
    """Read ``text[:cut]`` from ``path``; the outcome (refused, dropped, whole), or an
    AssertionError naming what went wrong."""
    path.write_text(text[:cut], encoding="utf-8", newline="")
    said.messages.clear()
    try:
        trial = read_trial(path)
    except InputError as exc:
        assert "\n" not in str(exc) and str(exc).startswith(str(path)), str(exc)
        return "refused"
    terminated = sum(1 for _, end, _ in rows if end < cut)  # with (part of) their line break
    partial = next((r for r in rows if r[0] < cut <= r[1] and text[r[0]:cut].strip()), None)
    n = trial.n_samples
    # every value read is the intact file's, row for row
    assert trial.labels == intact.labels, (cut, trial.labels)
    assert n <= intact.n_samples, (cut, n)
    assert _same(trial.markers, intact.markers[:n]), f"cut at {cut}: a value not in the file"
    assert _same(np.asarray(trial.time_s), np.asarray(intact.time_s)[:n]), f"cut at {cut}: time"
    base = intact.n_samples - len(rows)  # data rows before the ones looked at
    if partial is None:
        assert n == base + terminated, (cut, n, base, terminated)
        return "whole"
    if n == base + terminated + 1:
        return "whole"  # the cut row kept: whole (its values are the intact file's, above)
    assert n == base + terminated, f"cut at {cut}: {n} rows read, expected {base + terminated}"
    lineno = partial[2]
    said_it = [m for m in said.messages if m.startswith(f"{path}: line {lineno} dropped: ")]
    assert said_it, f"cut at {cut}: row at line {lineno} dropped without a word: {said.messages}"
    assert [lineno] == [r[0] for r in trial.meta["damaged_rows"]], trial.meta["damaged_rows"]
    return "dropped"


def test_text_files_cut_anywhere(tmp_path, said, record_property):
    """Cut at every offset of the last three rows, and at random ones elsewhere."""
    rng = random.Random(20261221)
    t0 = time.perf_counter()
    outcomes: Counter = Counter()
    for fmt, name, text in _bases(tmp_path):
        path = tmp_path / f"cut{_SUFFIX[fmt]}"
        path.write_text(text, encoding="utf-8", newline="")
        intact = read_trial(path)
        every = _rows(text, len(text))  # every non-blank line
        n_data = intact.n_samples
        rows = every[-n_data:]
        body = rows[0][0]
        last3 = rows[-3][0]
        offsets = list(range(last3, len(text) + 1))
        offsets += rng.sample(range(body, last3), min(BODY_CUTS, last3 - body))
        for cut in offsets:
            outcome = _check_cut(path, text, cut, intact, rows, said)
            outcomes[(fmt, outcome)] += 1
            COUNTS[fmt] += 1
        for cut in rng.sample(range(1, body), min(HEADER_CUTS, body - 1)):
            outcome = _check_cut(path, text, cut, intact, rows, said)
            assert outcome == "refused", (name, cut, "a cut header was read")
            outcomes[(fmt, outcome)] += 1
            COUNTS[fmt] += 1
    elapsed = time.perf_counter() - t0
    total = sum(COUNTS[f] for f in _SUFFIX)
    shown = ", ".join(f"{f} {COUNTS[f]} ({outcomes[(f, 'dropped')]} dropped and said, "
                      f"{outcomes[(f, 'refused')]} refused, {outcomes[(f, 'whole')]} whole)"
                      for f in _SUFFIX)
    record_property("fuzz_summary", f"cut files: {total} text cases in {elapsed:.1f} s, none "
                                    f"read silently: {shown}")
    assert total >= 10_000
    for fmt in _SUFFIX:
        assert outcomes[(fmt, "dropped")] > 0, fmt  # every format was caught cutting a row


def test_a_whole_real_trial_cut_at_random_offsets(tmp_path, said):
    """The whole of a real trial (1350 rows) cut at random offsets of its body."""
    rng = random.Random(7)
    text = HEIDELBERG[0].read_text()
    path = tmp_path / "whole.csv"
    path.write_text(text, newline="")
    intact = read_trial(path)
    rows = _rows(text, intact.n_samples)
    outcomes = Counter(_check_cut(path, text, cut, intact, rows, said)
                       for cut in rng.sample(range(rows[0][0], len(text)), 12))
    assert outcomes["dropped"] >= 6, outcomes  # most random cuts land inside a row
    COUNTS["qualisys csv"] += 12


def _c3d_data_start(path: Path) -> int:
    """Offset of the data block: header word 9, in the processor's byte order."""
    import struct

    data = path.read_bytes()
    processor = data[(data[0] - 1) * 512 + 3]
    order = ">" if processor == 86 else "<"
    return (struct.unpack_from(f"{order}H", data, 16)[0] - 1) * 512


C3D_FILES = [DATA / "c3d" / "Sample01" / "Eb015pi.c3d", DATA / "c3d" / "Sample01" / "Eb015vr.c3d",
             DATA / "c3d" / "others" / "duplicate_labels.c3d",
             DATA / "c3d" / "more" / "PiG_Calibration-FlatFoot-One.c3d"]


def test_c3d_cut_in_its_data_block(tmp_path, record_property):
    """A C3D file cut anywhere in its data block is refused, or read with its complete frames
    only (never a frame built from a part)."""
    rng = random.Random(3)
    t0 = time.perf_counter()
    outcomes: Counter = Counter()
    for src in C3D_FILES:
        data = src.read_bytes()
        intact = read_trial(src)
        start = _c3d_data_start(src)
        path = tmp_path / "cut.c3d"
        for cut in rng.sample(range(start, len(data)), 150):
            path.write_bytes(data[:cut])
            try:
                trial = read_trial(path)
            except InputError as exc:
                assert "\n" not in str(exc)
                outcomes["refused"] += 1
                continue
            assert trial.n_samples <= intact.n_samples
            assert _same(trial.markers, intact.markers[:trial.n_samples])
            outcomes["complete frames"] += 1
        COUNTS["c3d"] += 150
    record_property("fuzz_summary",
                    f"cut files: {COUNTS['c3d']} C3D cases in {time.perf_counter() - t0:.1f} s "
                    f"({outcomes['refused']} refused, {outcomes['complete frames']} read with "
                    "complete frames only)")
    assert COUNTS["c3d"] == 600
