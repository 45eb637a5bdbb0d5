"""CSV reader and writer."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from cmcfit.errors import InputError
from cmcfit.io import Trial
from cmcfit.io.csvio import read_csv, write_csv

DATA = Path(__file__).resolve().parents[1] / "data" / "c3d"

BODY = (
    "time,H1_x,H1_y,H1_z,T_1_x,T_1_y,T_1_z\n"
    "0.00,1,2,3,4,5,6\n"
    "0.01,1.5,2.5,3.5,,,\n"
    "0.02,NaN,NaN,NaN,4.5,5.5,6.5\n"
)
EXPECTED = np.array(
    [
        [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]],
        [[1.5, 2.5, 3.5], [np.nan, np.nan, np.nan]],
        [[np.nan, np.nan, np.nan], [4.5, 5.5, 6.5]],
    ]
)


def _write(path: Path, text: str, *, newline: str = "\n") -> Path:
    path.write_bytes(text.replace("\n", newline).encode("utf-8"))
    return path


def _random_trial(rng: np.random.Generator, n: int = 30, m: int = 3) -> Trial:
    markers = rng.uniform(-2000.0, 2000.0, size=(n, m, 3))
    markers[rng.random((n, m)) < 0.25] = np.nan
    return Trial(markers, ("H1", "RMC_3B", "T1"), rate_hz=150.0, time_s=2.0 + np.arange(n) / 150)


def test_read_basic(tmp_path):
    trial = read_csv(_write(tmp_path / "a.csv", BODY))
    assert trial.labels == ("H1", "T_1")  # a label may hold underscores
    assert trial.format == "csv" and trial.units == "mm"
    assert trial.rate_hz == pytest.approx(100.0)
    np.testing.assert_allclose(trial.time_s, [0.0, 0.01, 0.02])
    np.testing.assert_array_equal(trial.markers, EXPECTED)


@pytest.mark.parametrize(("units", "factor"), [("m", 1000.0), ("cm", 10.0), ("mm", 1.0)])
def test_units_and_rate_comments(tmp_path, units, factor):
    text = f"# exported by hand\n# units: {units}\n#rate_hz = 250\n" + BODY
    trial = read_csv(_write(tmp_path / "a.csv", text))
    assert trial.units == units
    assert trial.rate_hz == 250.0  # the comment wins over the time steps
    np.testing.assert_allclose(trial.markers, EXPECTED * factor)
    assert trial.meta["comments"] == {"units": units, "rate_hz": "250"}


def test_rate_from_median_step(tmp_path):
    times = np.arange(50) / 120.0
    times = np.delete(times, 20)  # one dropped row must not change the rate
    rows = "".join(f"{t:.6f},1,2,3\n" for t in times)
    trial = read_csv(_write(tmp_path / "a.csv", "time,A_x,A_y,A_z\n" + rows))
    assert trial.rate_hz == pytest.approx(120.0, rel=1e-5)
    rows = "".join(f"{t:.6f},1,2,3\n" for t in np.arange(50) / 120.0)
    trial = read_csv(_write(tmp_path / "b.csv", "time,A_x,A_y,A_z\n" + rows))
    assert trial.rate_hz == pytest.approx(120.0, rel=2e-6)  # 6 printed decimals


def test_tolerant_layout(tmp_path):
    text = (
        "\ufeff# units: mm\n\n"
        "Time, H1_X, H1_Y, H1_Z, T_1_x, T_1_y, T_1_z,\n"
        "0.00, 1, 2, 3, 4, 5, 6,\n"
        "# a comment in the middle\n\n"
        "0.01,1.5,2.5,3.5,,,\n"
        '0.02,"NaN",nan,NaN,4.5,5.5,6.5\n'
    )
    trial = read_csv(_write(tmp_path / "a.csv", text, newline="\r\n"))
    np.testing.assert_array_equal(trial.markers, EXPECTED)


def test_time_s_column_name(tmp_path):
    trial = read_csv(_write(tmp_path / "a.csv", BODY.replace("time,", "time_s,", 1)))
    assert trial.n_samples == 3


def test_round_trip_with_gaps(tmp_path):
    trial = _random_trial(np.random.default_rng(7))
    path = tmp_path / "rt.csv"
    write_csv(path, trial)
    back = read_csv(path)
    assert back.labels == trial.labels
    assert back.rate_hz == trial.rate_hz
    np.testing.assert_array_equal(np.isnan(back.markers), np.isnan(trial.markers))
    np.testing.assert_allclose(back.markers, trial.markers, atol=5e-7, rtol=0)
    np.testing.assert_allclose(back.time_s, trial.time_s, atol=5e-7, rtol=0)


def test_round_trip_from_metres(tmp_path):
    trial = read_csv(_write(tmp_path / "m.csv", "# units: m\n" + BODY))
    write_csv(tmp_path / "mm.csv", trial)
    back = read_csv(tmp_path / "mm.csv")
    assert back.units == "mm"
    np.testing.assert_allclose(back.markers, EXPECTED * 1000.0)


def test_writer_layout(tmp_path):
    trial = read_csv(_write(tmp_path / "a.csv", BODY))
    out = tmp_path / "out.csv"
    write_csv(out, trial)
    lines = out.read_text().splitlines()
    assert lines[0] == "# units: mm"
    assert lines[1].startswith("# rate_hz: 100.0")
    assert lines[2] == "time,H1_x,H1_y,H1_z,T_1_x,T_1_y,T_1_z"
    assert lines[4] == "0.010000,1.500000,2.500000,3.500000,,,"


def test_real_sample_round_trip(tmp_path):
    from cmcfit.io.c3dio import read_c3d

    trial = read_c3d(DATA / "Sample01" / "Eb015pi.c3d")
    write_csv(tmp_path / "s.csv", trial)
    back = read_csv(tmp_path / "s.csv")
    assert back.labels == trial.labels and back.n_samples == 450 and back.rate_hz == 50.0
    np.testing.assert_array_equal(np.isnan(back.markers), np.isnan(trial.markers))
    np.testing.assert_allclose(back.markers, trial.markers, atol=5e-7, rtol=0)


def test_reader_leaves_file_unchanged(tmp_path):
    path = _write(tmp_path / "a.csv", BODY)
    before = (path.read_bytes(), os.stat(path).st_mtime_ns)
    read_csv(path)
    assert (path.read_bytes(), os.stat(path).st_mtime_ns) == before


def test_writer_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "keep.csv"
    path.write_text("old")

    def fail(fd):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(os, "fsync", fail)
    with pytest.raises(InputError, match="keep.csv: cannot write file"):
        write_csv(path, _random_trial(np.random.default_rng(8)))
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.csv"]


@pytest.mark.parametrize("label", ["", "a,b", 'a"b', " padded", "a\nb"])
def test_writer_rejects_bad_labels(tmp_path, label):
    trial = Trial(np.zeros((1, 1, 3)), (label,), rate_hz=10.0)
    with pytest.raises(InputError, match="cannot write marker label"):
        write_csv(tmp_path / "bad.csv", trial)
    assert not (tmp_path / "bad.csv").exists()


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("# units: mm\n# nothing else\n", "no header row"),
        ("x,A_x,A_y,A_z\n0,1,2,3\n", "header row must start with a 'time' column, got 'x'"),
        ("time\n0\n", "header row names no marker columns"),
        ("time,A_x,A_y\n0,1,2\n", "2 coordinate columns, not a multiple of 3"),
        ("time,A_x,A_z,A_y\n0,1,2,3\n", r"header column 3 is 'A_z'; expected '<label>_y'"),
        ("time,A_x,A_y,Az\n0,1,2,3\n", r"header column 4 is 'Az'"),
        ("time,A_x,A_y,B_z\n0,1,2,3\n", "columns A_x, A_y, B_z do not name one marker"),
        ('time,"A_x,A_y,A_z\n0,1,2,3\n', "line 1: not a CSV row"),
        ("time,A_x,A_y,A_z\n", "no data rows"),
        ("time,A_x,A_y,A_z\n0,1,2,three\n", "no data rows"),  # its one row dropped
        ("time,A_x,A_y,A_z\n0,1,2,3\nnan,1,2,3\n", "time column holds a value that is not"),
        ("time,A_x,A_y,A_z\n0,,,\n0.1,NaN,NaN,NaN\n", "every sample of every marker is a gap"),
        ("# units: furlong\ntime,A_x,A_y,A_z\n0,1,2,3\n", "unknown length unit 'furlong'"),
        ("time,A_x,A_y,A_z\n0,1,2,3\n", "one sample and no '# rate_hz:' line"),
        ("time,A_x,A_y,A_z\n0,1,2,3\n0,1,2,3\n", "time column does not increase"),
        ("time,A_x,A_y,A_z\n1,1,2,3\n0,1,2,3\n", "time column does not increase"),
        ("# rate_hz: 0\ntime,A_x,A_y,A_z\n0,1,2,3\n", "rate_hz must be positive, got '0'"),
        ("# rate_hz: -10\ntime,A_x,A_y,A_z\n0,1,2,3\n", "rate_hz must be positive"),
        ("# rate_hz: quick\ntime,A_x,A_y,A_z\n0,1,2,3\n", "line 1: rate_hz 'quick' is not a"),
    ],
)
def test_errors(tmp_path, text, match):
    with pytest.raises(InputError, match=match):
        read_csv(_write(tmp_path / "bad.csv", text))


def test_not_utf8_is_read_as_windows_1252(tmp_path, caplog):
    path = tmp_path / "latin.csv"
    path.write_bytes("# rate_hz: 10\ntime,Hé_x,Hé_y,Hé_z\n0,1,2,3\n".encode("latin-1"))
    assert read_csv(path).labels == ("Hé",)
    assert "latin.csv: not UTF-8 (byte 0xe9 at offset 20); read as Windows-1252" in caplog.text


def test_missing_and_empty_file(tmp_path):
    with pytest.raises(InputError, match="missing.csv: file does not exist"):
        read_csv(tmp_path / "missing.csv")
    (tmp_path / "empty.csv").write_bytes(b"")
    with pytest.raises(InputError, match="empty.csv: file is empty"):
        read_csv(tmp_path / "empty.csv")
