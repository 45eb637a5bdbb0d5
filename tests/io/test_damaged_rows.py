"""Damaged rows in text files: each is dropped with a warning naming the file, the line and why,
the same way in every text format (one routine, :func:`cmcfit.io._common.read_rows`); more than
a few refuse the file; a fit counts them among its dropped samples.

Before, three real CSV trials cut inside a number of their last row (``-177.077`` → ``-1``) were
read whole, the cut value a coordinate (−1.0 mm), with no word; only the TRC reader dropped a
short last row.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path

import numpy as np
import pytest

from cmcfit.errors import InputError
from cmcfit.io import Trial, read_trial, write_trial
from cmcfit.io._common import MAX_DAMAGED_ROWS, read_rows

DATA = Path(__file__).resolve().parents[1] / "data"
LABELS = ("H1", "H2", "H3", "T1", "T2", "T3")


def _trial(n: int = 6) -> Trial:
    rng = np.random.default_rng(4)
    return Trial(markers=rng.normal(size=(n, 6, 3)) * 50, labels=LABELS, rate_hz=100.0)


def _file(tmp_path: Path, suffix: str) -> tuple[Path, list[str], str]:
    """A file of the format, its lines (line breaks kept) and the field separator."""
    if suffix == "motive":
        path = tmp_path / "motive.csv"
        path.write_bytes((DATA / "csv" / "motive.csv").read_bytes())
        sep = ","
    else:
        path = tmp_path / f"t{suffix}"
        write_trial(path, _trial())
        sep = "," if suffix == ".csv" else "\t"
    return path, path.read_text().splitlines(keepends=True), sep


FORMATS = [".csv", ".tsv", ".trc", "motive"]


def _damage(kind: str, line: str, sep: str) -> str:
    body, end = line.rstrip("\r\n"), line[len(line.rstrip("\r\n")):]
    cells = body.split(sep)
    if kind == "short":
        cells = cells[:-4]
    elif kind == "long":
        cells = [*cells, "12.5"]
    elif kind == "not a number":
        cells[-2] = "12.5.3"
    elif kind == "no time":
        cells[1 if len(cells[0]) < 3 or "." not in cells[0] else 0] = ""
    return sep.join(cells) + end


WHY = {"short": r"\d+ fields, fewer than the header's \d+ \(cut short\?\)",
       "long": r"\d+ fields, more than the header's \d+",
       "not a number": r"field \d+ '12.5.3' is not a number",
       "no time": r"no value in field \d+"}


@pytest.mark.parametrize("kind", list(WHY))
@pytest.mark.parametrize("fmt", FORMATS)
def test_a_damaged_row_in_the_middle_is_dropped_and_said(tmp_path, caplog, fmt, kind):
    path, lines, sep = _file(tmp_path, fmt)
    intact = read_trial(path)
    k = len(lines) - 3  # a row in the middle of the data
    lines[k] = _damage(kind, lines[k], sep)
    path.write_text("".join(lines), newline="")
    with caplog.at_level(logging.WARNING):
        trial = read_trial(path)
    assert trial.n_samples == intact.n_samples - 1
    gone = intact.n_samples - 3
    kept = np.r_[0:gone, gone + 1:intact.n_samples]
    np.testing.assert_array_equal(trial.markers, intact.markers[kept])
    assert f"{path}: line {k + 1} dropped: " in caplog.text
    assert [row[0] for row in trial.meta["damaged_rows"]] == [k + 1]
    assert re.fullmatch(WHY[kind], trial.meta["damaged_rows"][0][1])


@pytest.mark.parametrize("fmt", FORMATS)
def test_more_than_a_few_damaged_rows_refuse_the_file(tmp_path, fmt):
    path, lines, sep = _file(tmp_path, fmt)
    for k in range(len(lines) - MAX_DAMAGED_ROWS - 1, len(lines)):
        lines[k] = _damage("short", lines[k], sep)
    path.write_text("".join(lines), newline="")
    with pytest.raises(InputError, match=rf"{path.name}: more than {MAX_DAMAGED_ROWS} damaged "
                                         r"rows \(line \d+: .*\): the file is damaged; refusing"):
        read_trial(path)


@pytest.mark.parametrize("fmt", FORMATS)
def test_a_last_row_cut_mid_number_is_dropped_and_said(tmp_path, caplog, fmt):
    """The cut of the issue: the last number loses its end, the fields are all there."""
    path, lines, _ = _file(tmp_path, fmt)
    intact = read_trial(path)
    text = "".join(lines).rstrip("\r\n")
    path.write_text(text[:-3], newline="")  # 290.400000 -> 290.4000
    with caplog.at_level(logging.WARNING):
        trial = read_trial(path)
    assert trial.n_samples == intact.n_samples - 1
    np.testing.assert_array_equal(trial.markers, intact.markers[:-1])
    assert f"line {len(lines)} dropped: the last row has no line break and may be cut off" \
        in caplog.text


@pytest.mark.parametrize("fmt", FORMATS)
def test_a_whole_last_row_without_a_line_break_is_kept(tmp_path, fmt):
    """A fixed-format writer's last number shows that it is whole (same decimals as above)."""
    path, lines, _ = _file(tmp_path, fmt)
    intact = read_trial(path)
    path.write_text("".join(lines).rstrip("\r\n"), newline="")
    trial = read_trial(path)
    np.testing.assert_array_equal(trial.markers, intact.markers)
    assert trial.meta["damaged_rows"] == []


def test_a_real_trial_cut_mid_number_is_dropped(tmp_path, caplog):
    """A Heidelberg (Qualisys) trial prints its numbers with varying decimals (474.43,
    -190.413): a last row without a line break cannot be told whole, and is dropped."""
    text = (DATA / "heidelberg" / "Thumb_abduction_trial0.csv").read_text()
    intact = read_trial(DATA / "heidelberg" / "Thumb_abduction_trial0.csv")
    n_lines = len(text.splitlines())
    for cut, why in ((len(text.rstrip("\n")) - 2, "the last row has no line break"),
                     (len(text.rstrip("\n")), "the last row has no line break"),
                     (text.rindex("\t") - 3, "fewer than the header's 80")):
        path = tmp_path / "cut.csv"
        path.write_text(text[:cut])
        caplog.clear()
        with caplog.at_level(logging.WARNING):
            trial = read_trial(path)
        assert trial.n_samples == intact.n_samples - 1
        np.testing.assert_array_equal(trial.markers, intact.markers[:-1])
        assert f"cut.csv: line {n_lines} dropped: " in caplog.text and why in caplog.text


def test_read_rows_rules(tmp_path):
    lines = ["t,x", "0.0,1.25", "0.1,x", "0.2,1.50", "0.3,1.7"]
    rows = read_rows("f.csv", lines, 1, width=2, columns=(0, 1), split=lambda s: s.split(","),
                     terminated=False, required=(0,))
    assert rows.linenos == (2, 4)  # line 3 not a number, line 5 cut (1.7 vs 1.25, 1.50)
    assert rows.dropped == ((3, "field 2 'x' is not a number"),
                            (5, "the last row has no line break and may be cut off"))
    np.testing.assert_array_equal(rows.values, [[0.0, 1.25], [0.2, 1.5]])
    rows = read_rows("f.csv", lines[:2] + lines[3:4], 1, width=2, columns=(0, 1),
                     split=lambda s: s.split(","), terminated=False)
    assert rows.dropped[0][0] == 3  # one earlier row is too few to tell the format
    rows = read_rows("f.csv", ['0,"1'], 0, width=2, columns=(0, 1), terminated=True,
                     split=lambda s: (_ for _ in ()).throw(ValueError("unclosed quote")))
    assert rows.dropped == ((1, "not a row of fields (unclosed quote)"),)


@pytest.mark.slow
def test_a_fit_counts_the_damaged_rows_among_its_dropped_samples(phantom_dir, tmp_path):
    from cmcfit.api import fit_hand
    from cmcfit.summary import fit_summary_lines

    data, truth = phantom_dir
    h = next(h for h in truth["hands"] if h["side"] == "right")
    trial = data / h["trials"][0]
    lines = trial.read_text().splitlines(keepends=True)
    k = len(lines) // 2
    lines[k] = "\t".join(lines[k].split("\t")[:5]) + "\n"  # a row cut short in the middle
    cut = tmp_path / "cut.trc"
    cut.write_text("".join(lines))
    protocol = data / "protocol_right.toml"
    whole = fit_hand([trial], marker_map=protocol, method="constant")
    damaged = fit_hand([cut], marker_map=protocol, method="constant")
    assert damaged.n_dropped == whole.n_dropped + 1
    rep = damaged.to_dict()["repetitions"][0]["conditioning"]
    assert rep["damaged_rows"] == [k + 1]
    assert "damaged_rows" not in whole.to_dict()["repetitions"][0]["conditioning"]
    assert "1 damaged row of the file" in fit_summary_lines(damaged)[0]
