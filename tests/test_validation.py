"""cmcfit validate: the errors against the truth, the table's columns, the files, the CLI."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from cmcfit.validation import COLUMNS, HAND_COLUMNS, LEVELS, run_validation, write_validation


@pytest.fixture(scope="module")
def small():
    return run_validation(hands=2, n_samples=600, levels=LEVELS[:2],
                          methods=("anatomy", "constant", "recon3"), workers=1)


@pytest.mark.slow
def test_rows_and_summary(small):
    assert len(small.rows) == 2 * 2 * 3
    assert all(set(HAND_COLUMNS) <= set(r) for r in small.rows)
    # what each fit showed beside its errors: the cone and the verdict the validation reads
    assert all(r["verdict"] in ("ok", "warning", "unreliable") for r in small.rows)
    assert all(np.isfinite(r["cone_fe_deg"]) and np.isfinite(r["cone_aa_deg"]) for r in small.rows)
    assert len(small.summary) == 2 * 3 and all(tuple(r) == COLUMNS for r in small.summary)
    exact = [r for r in small.rows if r["level"] == "exact" and r["approach"] == "recon3"]
    # without noise or artifact the reconstruction optimum is the true model
    assert max(r["fe_axis_err_deg"] for r in exact) < 0.5
    assert max(r["aa_axis_err_deg"] for r in exact) < 0.5
    assert max(abs(r["d_err_mm"]) for r in exact) < 0.05
    const = [r for r in small.rows if r["approach"] == "constant"]
    by_hand = {}
    for r in const:  # the constant axes do not depend on the artifact level
        by_hand.setdefault(r["hand"], set()).add(round(r["fe_axis_err_deg"], 6))
    assert all(len(v) == 1 for v in by_hand.values())
    s = next(r for r in small.summary if r["level"] == "exact" and r["approach"] == "anatomy")
    mine = [r["aa_axis_err_deg"] for r in small.rows
            if r["level"] == "exact" and r["approach"] == "anatomy"]
    assert s["AA axis err mean deg"] == pytest.approx(np.mean(mine))
    assert s["AA axis err max deg"] == pytest.approx(np.max(mine))


@pytest.mark.slow
def test_same_hands_for_any_worker_count(small):
    two = run_validation(hands=2, n_samples=600, levels=LEVELS[:2],
                         methods=("anatomy", "constant", "recon3"), workers=2)
    # the same numbers (a NaN, e.g. a check the method has not, equal to itself)
    assert [json.dumps(r, sort_keys=True) for r in two.rows] == [
        json.dumps(r, sort_keys=True) for r in small.rows]


@pytest.mark.slow
def test_files(small, tmp_path):
    files = write_validation(small, tmp_path / "v", figures=True)
    names = {f.name for f in files}
    assert names == {"validation.csv", "validation_summary.csv", "validation.md",
                     "validation_axes.png", "validation_axes.svg"}
    with (tmp_path / "v" / "validation_summary.csv").open() as fh:
        header = next(csv.reader(fh))
    assert tuple(header) == COLUMNS
    md = (tmp_path / "v" / "validation.md").read_text()
    assert "| level | STA mm |" in md and md.count("\n| exact |") == 3
    assert (tmp_path / "v" / "validation_axes.png").read_bytes()[:4] == b"\x89PNG"
    assert not list((tmp_path / "v").glob(".*tmp"))


@pytest.mark.slow
def test_validate_quick_cli(tmp_path):
    out = tmp_path / "val"
    r = subprocess.run([sys.executable, "-m", "cmcfit", "validate", "--quick", "-o", str(out),
                        "--no-figures"], capture_output=True, text=True, check=False,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    assert "72 fits in" in r.stdout  # 3 hands, 4 levels, 6 approaches
    assert "calibrated 95 % cones: truth inside" in r.stdout
    assert "verdicts against the errors" in r.stdout
    with (out / "validation_summary.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 * 6 and set(rows[0]) == set(COLUMNS)
    assert {row["level"] for row in rows} == {lv.name for lv in LEVELS}


def test_validate_output_is_a_file(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("x")
    r = subprocess.run([sys.executable, "-m", "cmcfit", "validate", "--quick", "-o", str(f)],
                       capture_output=True, text=True, check=False, timeout=600)
    assert r.returncode == 2 and "not a folder" in r.stderr and "Traceback" not in r.stderr


def test_more_repetitions_of_a_hand_keep_the_validations_two():
    """Repetitions beyond two (benchmarks/redraw.py) are new draws after the validation's own."""
    from cmcfit.validation import phantom_hand

    level = {x.name: x for x in LEVELS}["default"]
    two = phantom_hand(level, 3, seed=1, n_samples=600)
    four = phantom_hand(level, 3, seed=1, n_samples=600, repetitions=4)
    assert len(four.trials) == 4
    for a, b in zip(two.trials, four.trials[:2]):
        np.testing.assert_array_equal(a.markers, b.markers)
    assert not np.allclose(four.trials[2].markers, four.trials[0].markers)
    for key in ("fe_axis", "aa_axis", "d_mm"):
        np.testing.assert_array_equal(two.truth[key], four.truth[key])
