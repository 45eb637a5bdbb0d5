"""read_trial / write_trial: dispatch on the suffix and the errors every format shares."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cmcfit.errors import InputError
from cmcfit.io import Trial, read_trial, write_trial

DATA = Path(__file__).resolve().parents[1] / "data" / "c3d"
TRC_HEADER = (
    "PathFileType\t4\t(X/Y/Z)\tx.trc\nDataRate\tUnits\n{rate}\tmm\n"
    "Frame#\tTime\tA\t\t\n\t\tX1\tY1\tZ1\n\n"
)


def _trial() -> Trial:
    markers = np.arange(24, dtype=float).reshape(4, 2, 3) * 1.5
    markers[1, 0] = np.nan
    return Trial(markers, ("H1", "T1"), rate_hz=25.0)


@pytest.mark.parametrize("suffix", [".trc", ".csv", ".c3d", ".tsv", ".TRC", ".Csv", ".C3D",
                                    ".TSV"])
def test_dispatch_round_trip(tmp_path, suffix):
    trial = _trial()
    path = tmp_path / f"trial{suffix}"
    write_trial(path, trial)
    back = read_trial(path)
    assert back.format == suffix.lower()[1:]
    assert back.labels == trial.labels and back.rate_hz == trial.rate_hz
    np.testing.assert_array_equal(np.isnan(back.markers), np.isnan(trial.markers))
    np.testing.assert_allclose(back.markers, trial.markers, atol=1e-6)


def test_str_path_and_real_sample(tmp_path):
    trial = read_trial(str(DATA / "Sample01" / "Eb015pi.c3d"))
    assert trial.markers.shape == (450, 26, 3) and trial.rate_hz == 50.0
    copy = tmp_path / "EB015PI.C3D"
    shutil.copyfile(DATA / "Sample01" / "Eb015pi.c3d", copy)
    assert read_trial(copy).meta["processor"] == "intel"


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match=r"^.*nothing.trc: file does not exist$"):
        read_trial(tmp_path / "nothing.trc")


def test_directory(tmp_path):
    (tmp_path / "folder.csv").mkdir()
    with pytest.raises(InputError, match="folder.csv: is a directory, not a marker file"):
        read_trial(tmp_path / "folder.csv")


@pytest.mark.parametrize("suffix", [".trc", ".csv", ".c3d", ".tsv"])
def test_empty_file(tmp_path, suffix):
    path = tmp_path / f"empty{suffix}"
    path.write_bytes(b"")
    with pytest.raises(InputError, match=f"empty\\{suffix}: file is empty"):
        read_trial(path)


@pytest.mark.parametrize(
    ("name", "match"),
    [
        (
            "trial.mat",
            (r"trial.mat: unknown marker file type \('.mat'\); expected one of .trc, .csv, .c3d, "
             r".tsv$"),
        ),
        ("trial", r"trial: unknown marker file type \(no suffix\)"),
    ],
)
def test_unknown_suffix(tmp_path, name, match):
    path = tmp_path / name
    path.write_text("data")
    with pytest.raises(InputError, match=match):
        read_trial(path)
    with pytest.raises(InputError, match=match):
        write_trial(path, _trial())
    assert path.read_text() == "data"


@pytest.mark.parametrize(
    ("name", "content", "match"),
    [
        ("bin.trc", bytes(range(128, 256)), "bin.trc: not UTF-8 text .* nor Windows-1252"),
        ("bin.csv", b"\xff\xfe\x00\xd8", "bin.csv: not UTF-16 text, although it starts with"),
        ("bin.tsv", b"\x81\x81", "bin.tsv: not UTF-8 text .* nor Windows-1252"),
        ("text.c3d", b"PathFileType\t4\n" * 64, r"text.c3d: not a C3D file"),
        ("words.trc", b"hello world\n", r"words.trc: not a TRC file"),
        ("words.csv", b"hello world\n", r"words.csv: header row must start with a 'time'"),
        ("nul.csv", b"time,A_x,A_y,A_z\n0,1,\x00,3\n", "nul.csv: not a text file"),
    ],
)
def test_garbled_content(tmp_path, name, content, match):
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(InputError, match=match):
        read_trial(path)


@pytest.mark.parametrize(
    ("name", "content"),
    [
        ("rows.trc", TRC_HEADER.format(rate="100")),
        ("rows.csv", "# rate_hz: 100\ntime,A_x,A_y,A_z\n"),
    ],
)
def test_no_data_rows(tmp_path, name, content):
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(InputError, match=f"{name}: no data rows"):
        read_trial(path)


@pytest.mark.parametrize("rate", ["0", "-100"])
@pytest.mark.parametrize("fmt", ["trc", "csv"])
def test_rate_not_positive(tmp_path, rate, fmt):
    if fmt == "trc":
        text = TRC_HEADER.format(rate=rate) + "1\t0\t1\t2\t3\n"
        match = "DataRate must be positive"
    else:
        text = f"# rate_hz: {rate}\ntime,A_x,A_y,A_z\n0,1,2,3\n"
        match = "rate_hz must be positive"
    path = tmp_path / f"rate.{fmt}"
    path.write_text(text)
    with pytest.raises(InputError, match=match):
        read_trial(path)


@pytest.mark.parametrize("suffix", [".trc", ".csv", ".c3d", ".tsv"])
def test_nan_only(tmp_path, suffix):
    path = tmp_path / f"gaps{suffix}"
    write_trial(path, Trial(np.full((5, 2, 3), np.nan), ("A", "B"), rate_hz=10.0))
    with pytest.raises(InputError, match="no marker data: every sample of every marker is a gap"):
        read_trial(path)


def test_errors_are_one_line_and_name_the_file(tmp_path):
    path = tmp_path / "bad.trc"
    path.write_text(TRC_HEADER.format(rate="100") + "1\t0\t1\t2\tq\n")
    with pytest.raises(InputError) as info:
        read_trial(path)
    assert str(info.value).startswith(f"{path}: ")
    assert "\n" not in str(info.value)
    assert info.value.source == str(path)


@pytest.mark.parametrize("suffix", [".trc", ".csv", ".c3d", ".tsv"])
def test_readers_do_not_modify_input(tmp_path, suffix):
    path = tmp_path / f"t{suffix}"
    write_trial(path, _trial())
    os.utime(path, ns=(1_000_000_000, 1_000_000_000))
    before = (path.read_bytes(), path.stat().st_mtime_ns, sorted(os.listdir(tmp_path)))
    read_trial(path)
    assert (path.read_bytes(), path.stat().st_mtime_ns, sorted(os.listdir(tmp_path))) == before


def test_write_into_missing_directory(tmp_path):
    with pytest.raises(InputError, match="cannot write file"):
        write_trial(tmp_path / "no" / "t.csv", _trial())


def test_write_onto_a_directory(tmp_path):
    (tmp_path / "d.trc").mkdir()
    with pytest.raises(InputError, match="d.trc: cannot write file"):
        write_trial(tmp_path / "d.trc", _trial())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.trc"]


def test_import_is_light():
    code = (
        "import sys, cmcfit.io; "
        "heavy = [m for m in ('c3d', 'cmcfit.io.c3dio', 'cmcfit.io.trc', 'cmcfit.io.csvio', "
        "'cmcfit.io.qtsv', 'tomllib') if m in sys.modules]; "
        "print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
