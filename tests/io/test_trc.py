"""TRC reader and writer."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from cmcfit.errors import InputError
from cmcfit.io import Trial
from cmcfit.io.trc import read_trc, write_trc

DATA = Path(__file__).resolve().parents[1] / "data" / "c3d"

HEADER = (
    "PathFileType\t4\t(X/Y/Z)\tdemo.trc\n"
    "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
    "\tOrigNumFrames\n"
    "{rate}\t{rate}\t3\t2\t{units}\t{rate}\t1\t3\n"
    "Frame#\tTime\tH1\t\t\tT1\t\t\n"
    "\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n"
    "\n"
)
ROWS = (
    "1\t0.00\t1.0\t2.0\t3.0\t4.0\t5.0\t6.0\n"
    "2\t0.01\t1.5\t2.5\t3.5\t\t\t\n"
    "3\t0.02\tNaN\tNaN\tNaN\t4.5\t5.5\t6.5\n"
)


def _write(path: Path, text: str, *, newline: str = "\n") -> Path:
    path.write_bytes(text.replace("\n", newline).encode("utf-8"))
    return path


def _trc(tmp_path: Path, *, rate: str = "100", units: str = "mm", rows: str = ROWS) -> Path:
    return _write(tmp_path / "demo.trc", HEADER.format(rate=rate, units=units) + rows)


def _random_trial(rng: np.random.Generator, n: int = 40, m: int = 4) -> Trial:
    markers = rng.uniform(-500.0, 500.0, size=(n, m, 3))
    gaps = rng.random((n, m)) < 0.2
    markers[gaps] = np.nan
    markers[:, 0, :] = rng.uniform(-1.0, 1.0, size=(n, 3))  # small values, many decimals
    return Trial(markers, tuple(f"M{i}" for i in range(m)), rate_hz=120.0)


EXPECTED = np.array(
    [
        [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]],
        [[1.5, 2.5, 3.5], [np.nan, np.nan, np.nan]],
        [[np.nan, np.nan, np.nan], [4.5, 5.5, 6.5]],
    ]
)


def test_read_basic(tmp_path):
    trial = read_trc(_trc(tmp_path))
    assert trial.labels == ("H1", "T1")
    assert trial.rate_hz == 100.0
    assert trial.units == "mm"
    assert trial.format == "trc"
    assert trial.source == str(tmp_path / "demo.trc")
    np.testing.assert_allclose(trial.time_s, [0.0, 0.01, 0.02])
    np.testing.assert_array_equal(trial.markers, EXPECTED)
    assert trial.meta["header"]["Units"] == "mm"
    assert trial.meta["name"] == "demo.trc"
    assert trial.meta["first_frame"] == 1


@pytest.mark.parametrize(("units", "factor"), [("m", 1000.0), ("cm", 10.0), ("MM", 1.0)])
def test_units_converted_to_mm(tmp_path, units, factor):
    trial = read_trc(_trc(tmp_path, units=units))
    assert trial.units == units
    np.testing.assert_allclose(trial.markers, EXPECTED * factor)


def test_crlf_trailing_tabs_and_no_blank_line(tmp_path):
    text = HEADER.format(rate="100", units="mm").rstrip("\n") + "\n"  # no blank line
    rows = "".join(line + "\t\t\n" for line in ROWS.splitlines())
    path = _write(tmp_path / "crlf.trc", text + rows, newline="\r\n")
    trial = read_trc(path)
    np.testing.assert_array_equal(trial.markers, EXPECTED)


def test_spaces_instead_of_tabs(tmp_path):
    text = (
        "PathFileType 4 (X/Y/Z) demo.trc\n"
        "DataRate CameraRate NumFrames NumMarkers Units\n"
        "100 100 2 2 m\n"
        "Frame# Time H1 T1\n"
        "X1 Y1 Z1 X2 Y2 Z2\n"
        "1 0.00 0.001 0.002 0.003 NaN NaN NaN\n"
        "2 0.01 0.004 0.005 0.006 NaN NaN NaN\n"
    )
    trial = read_trc(_write(tmp_path / "spaces.trc", text))
    assert trial.labels == ("H1", "T1")
    np.testing.assert_allclose(trial.markers[:, 0], [[1, 2, 3], [4, 5, 6]])
    assert np.isnan(trial.markers[:, 1]).all()


def test_a_row_that_stops_early_is_dropped(tmp_path, caplog):
    """A row with fewer cells than the header used to be read with gaps in its missing cells;
    it may be a row cut short, so it is dropped and said."""
    rows = "1\t0.00\t1\t2\t3\t4\n2\t0.01\t1\t2\t3\t4\t5\t6\n"
    trial = read_trc(_trc(tmp_path, rows=rows))
    assert trial.n_samples == 1
    np.testing.assert_array_equal(trial.markers[0, 1], [4.0, 5.0, 6.0])
    assert "line 7 dropped: 6 fields, fewer than the header's 8" in caplog.text
    assert trial.meta["damaged_rows"] == [[7, "6 fields, fewer than the header's 8 (cut short?)"]]


def test_without_axis_line(tmp_path):
    lines = (HEADER.format(rate="100", units="mm") + ROWS).splitlines()
    del lines[4]
    trial = read_trc(_write(tmp_path / "noaxes.trc", "\n".join(lines) + "\n"))
    np.testing.assert_array_equal(trial.markers, EXPECTED)


def test_round_trip_with_gaps(tmp_path):
    trial = _random_trial(np.random.default_rng(1))
    path = tmp_path / "rt.trc"
    write_trc(path, trial)
    back = read_trc(path)
    assert back.labels == trial.labels
    assert back.rate_hz == trial.rate_hz
    assert back.units == "mm"
    np.testing.assert_array_equal(np.isnan(back.markers), np.isnan(trial.markers))
    np.testing.assert_allclose(back.markers, trial.markers, atol=5e-7, rtol=0)
    np.testing.assert_allclose(back.time_s, trial.time_s, atol=5e-7, rtol=0)


def test_round_trip_from_metres(tmp_path):
    trial = read_trc(_trc(tmp_path, units="m"))
    out = tmp_path / "out.trc"
    write_trc(out, trial)
    back = read_trc(out)
    assert back.units == "mm"
    np.testing.assert_allclose(back.markers, trial.markers)


def test_writer_layout(tmp_path):
    trial = read_trc(_trc(tmp_path))
    out = tmp_path / "layout.trc"
    write_trc(out, trial)
    lines = out.read_text().split("\n")
    assert lines[0] == "PathFileType\t4\t(X/Y/Z)\tlayout.trc"
    assert lines[1].split("\t")[:5] == [
        "DataRate",
        "CameraRate",
        "NumFrames",
        "NumMarkers",
        "Units",
    ]
    assert lines[2].split("\t")[:5] == ["100.0", "100.0", "3", "2", "mm"]
    assert lines[3] == "Frame#\tTime\tH1\t\t\tT1\t\t"
    assert lines[4] == "\t\tX1\tY1\tZ1\tX2\tY2\tZ2"
    assert lines[5] == ""
    assert lines[6] == "1\t0.000000\t1.000000\t2.000000\t3.000000\t4.000000\t5.000000\t6.000000"
    assert lines[7] == "2\t0.010000\t1.500000\t2.500000\t3.500000\t\t\t"
    assert "\r" not in out.read_text()


def test_real_sample_round_trip(tmp_path):
    from cmcfit.io.c3dio import read_c3d

    trial = read_c3d(DATA / "Sample01" / "Eb015pr.c3d")
    out = tmp_path / "Eb015pr.trc"
    write_trc(out, trial)
    back = read_trc(out)
    assert back.labels == trial.labels and back.n_samples == 450 and back.rate_hz == 50.0
    np.testing.assert_array_equal(np.isnan(back.markers), np.isnan(trial.markers))
    np.testing.assert_allclose(back.markers, trial.markers, atol=5e-7, rtol=0)


def test_reader_leaves_file_unchanged(tmp_path):
    path = _trc(tmp_path)
    before = (path.read_bytes(), os.stat(path).st_mtime_ns)
    read_trc(path)
    assert (path.read_bytes(), os.stat(path).st_mtime_ns) == before


def test_writer_is_atomic(tmp_path, monkeypatch):
    trial = _random_trial(np.random.default_rng(2))
    path = tmp_path / "keep.trc"
    path.write_text("old content")

    def fail(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(InputError, match="keep.trc: cannot write file .No space left"):
        write_trc(path, trial)
    assert path.read_text() == "old content"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.trc"]


def test_writer_leaves_no_temporary_file(tmp_path):
    write_trc(tmp_path / "a.trc", _random_trial(np.random.default_rng(3)))
    assert [p.name for p in tmp_path.iterdir()] == ["a.trc"]


def test_writer_keeps_permissions_of_replaced_file(tmp_path):
    path = tmp_path / "p.trc"
    path.write_text("x")
    path.chmod(0o640)
    write_trc(path, _random_trial(np.random.default_rng(4)))
    assert path.stat().st_mode & 0o777 == 0o640


def test_writer_missing_directory(tmp_path):
    with pytest.raises(InputError, match="cannot write file"):
        write_trc(tmp_path / "nope" / "a.trc", _random_trial(np.random.default_rng(5)))


@pytest.mark.parametrize("label", ["", "a\tb", "a\nb"])
def test_writer_rejects_bad_labels(tmp_path, label):
    trial = Trial(np.zeros((1, 1, 3)), (label,), rate_hz=10.0)
    with pytest.raises(InputError, match="cannot write marker label"):
        write_trc(tmp_path / "bad.trc", trial)
    assert not (tmp_path / "bad.trc").exists()


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("hello\tworld\n", r"not a TRC file \(line 1"),
        ("PathFileType\t4\n1\n2\n", r"TRC header is incomplete \(3 lines"),
        (
            "PathFileType\t4\nCameraRate\tUnits\n0\tmm\nFrame#\tTime\tA\n\t\tX1\n",
            "CameraRate must be positive, got '0'",
        ),
        (
            "PathFileType\t4\nDataRate\tUnits\n100\tmm\nFrame\tSomething\tA\n\t\tX1\n",
            "line 4 does not start with 'Frame#' and 'Time'",
        ),
        (
            "PathFileType\t4\nDataRate\tUnits\n100\tmm\nFrame#\tTime\n\t\tX1\n",
            "line 4 names no markers",
        ),
    ],
)
def test_header_errors(tmp_path, text, match):
    with pytest.raises(InputError, match=match):
        read_trc(_write(tmp_path / "bad.trc", text))


@pytest.mark.parametrize(
    ("rate", "match"),
    [
        ("0", "DataRate must be positive, got '0'"),
        ("-50", "DataRate must be positive, got '-50'"),
        ("nan", "DataRate must be positive"),
        ("fast", "line 3: DataRate 'fast' is not a number"),
    ],
)
def test_bad_rate(tmp_path, rate, match):
    with pytest.raises(InputError, match=match):
        read_trc(_trc(tmp_path, rate=rate))


def test_unknown_unit(tmp_path):
    with pytest.raises(InputError, match=r"demo.trc: unknown length unit 'in'"):
        read_trc(_trc(tmp_path, units="in"))


def test_missing_units_assumes_mm(tmp_path, caplog):
    text = "PathFileType\t4\nDataRate\n100\nFrame#\tTime\tA\n\t\tX1\tY1\tZ1\n1\t0\t1\t2\t3\n"
    trial = read_trc(_write(tmp_path / "nounits.trc", text))
    assert trial.units == "mm"
    assert "assuming mm" in caplog.text


@pytest.mark.parametrize(
    ("rows", "match"),
    [
        ("1\t0.00\t1\t2\tx3\t\t\t\n", "no data rows"),  # its one row dropped
        ("1\tinf\t1\t2\t3\t\t\t\n", "Time column holds a value that is not finite"),
        ("", "no data rows"),
        ("\n\t\t\n", "no data rows"),
        ("1\t0\tNaN\tNaN\tNaN\t\t\t\n2\t0.01\t\t\t\t\t\t\n",
         "every sample of every marker is a gap"),
    ],
)
def test_row_errors(tmp_path, rows, match):
    with pytest.raises(InputError, match=match):
        read_trc(_trc(tmp_path, rows=rows))


def test_not_utf8(tmp_path, caplog):
    path = tmp_path / "latin.trc"
    path.write_bytes(
        HEADER.format(rate="100", units="mm").replace("H1", "H\xe91").encode("latin-1")
        + b"1\t0\t1\t2\t3\t\t\t\n"
    )
    assert read_trc(path).labels[0] == "H\xe91"
    assert "latin.trc: not UTF-8 (byte 0xe9 at offset" in caplog.text


def test_missing_and_empty_file(tmp_path):
    with pytest.raises(InputError, match="file does not exist"):
        read_trc(tmp_path / "missing.trc")
    (tmp_path / "empty.trc").write_bytes(b"")
    with pytest.raises(InputError, match="file is empty"):
        read_trc(tmp_path / "empty.trc")
    (tmp_path / "blank.trc").write_bytes(b"\n \r\n")
    with pytest.raises(InputError, match="only white space"):
        read_trc(tmp_path / "blank.trc")


def test_binary_garbage(tmp_path):
    path = tmp_path / "garbage.trc"
    path.write_bytes(bytes(range(1, 256)) * 4)
    with pytest.raises(InputError, match=r"garbage.trc: not UTF-8 text \(byte 0x80 at offset 127\), "
                       "nor Windows-1252"):
        read_trc(path)
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(InputError, match="garbage.trc: not a text file .contains NUL bytes"):
        read_trc(path)
    path.write_bytes(b"PathFileType\x00\x00\x00")
    with pytest.raises(InputError, match="NUL bytes"):
        read_trc(path)
