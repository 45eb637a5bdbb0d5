"""TRC, Qualisys TSV and CSV files as different programs write them (hand-made fixtures)."""

from __future__ import annotations

import logging
import re
from pathlib import Path

import numpy as np
import pytest

from cmcfit.errors import InputError
from cmcfit.io import MarkerMap, Trial, read_trial, write_trial
from cmcfit.io.qtsv import read_tsv

DATA = Path(__file__).resolve().parents[1] / "data"
NAMES = ("H1", "H2", "H3", "T1", "T2", "T3")
BASE = np.array(
    [[100, 200, 300], [160, 200, 300], [157, 220, 300], [120, 230, 280], [150, 235, 285],
     [160, 230, 290]],
    dtype=float,
)


def _expected() -> np.ndarray:
    """The fixtures' trial in mm: (5, 6, 3), T2 missing in sample 3 (index 2)."""
    out = BASE[None] + 0.1 * np.arange(5)[:, None, None]
    out[2, 4] = np.nan
    return out


FIXTURES = {
    # file: (labels, stored unit, first time in s)
    "trc/opensim.trc": (NAMES, "mm", 0.0),
    "trc/motive_m.trc": (tuple(f"Hand:{n}" for n in NAMES), "m", 0.0),
    "trc/nexus.trc": (tuple(f"Sub01:R{n}" for n in NAMES), "mm", 1.0),
    "trc/cortex_cm.trc": (NAMES, "cm", 0.0),
    "trc/spaces.trc": (NAMES, "mm", 0.0),
    "tsv/qualisys.tsv": (NAMES, "mm", 0.0),
    "tsv/qualisys_nocols.tsv": (NAMES, "mm", 0.0),
    "csv/header.csv": (NAMES, "mm", 0.0),
    "csv/semicolon.csv": (NAMES, "mm", 0.0),
}


@pytest.mark.parametrize("name", sorted(FIXTURES))
def test_fixture_reads_the_same_trial(name):
    labels, units, t0 = FIXTURES[name]
    trial = read_trial(DATA / name)
    assert trial.labels == labels
    assert trial.units == units
    assert trial.rate_hz == pytest.approx(100.0)
    assert trial.n_samples == 5
    np.testing.assert_allclose(trial.time_s, t0 + np.arange(5) / 100.0, atol=1e-9)
    np.testing.assert_array_equal(np.isnan(trial.markers), np.isnan(_expected()))
    np.testing.assert_allclose(trial.markers, _expected(), rtol=0, atol=1e-6)


def test_motive_and_nexus_prefixes_are_found_by_the_plain_label(caplog):
    caplog.set_level(logging.INFO, logger="cmcfit.io.markermap")
    trial = read_trial(DATA / "trc" / "motive_m.trc")
    np.testing.assert_allclose(MarkerMap.default().apply(trial), trial.markers, equal_nan=True)
    assert "using 'Hand:T3' for label 'T3'" in caplog.text
    nexus = read_trial(DATA / "trc" / "nexus.trc")
    mapped = MarkerMap({k: f"R{k}" for k in NAMES}).apply(nexus)
    np.testing.assert_allclose(mapped, _expected(), equal_nan=True)


def test_ambiguous_subject_prefix(tmp_path):
    trial = Trial(np.ones((3, 2, 3)), ("A:H1", "B:H1"), rate_hz=10.0, source="two.trc")
    with pytest.raises(
        InputError, match=r"two.trc: protocol marker H1 is mapped to label 'H1', which is not "
        r"in the file; 2 labels end with ':H1' \(A:H1, B:H1\): name one in the map"
    ):
        MarkerMap.default().apply(trial)


def test_qualisys_zeros_are_gaps_and_header_is_kept():
    trial = read_tsv(DATA / "tsv" / "qualisys.tsv")
    assert np.isnan(trial.markers[2, 4]).all()
    assert trial.meta["header"]["NO_OF_CAMERAS"] == "8"
    assert trial.meta["header"]["EVENT"] == "start 1 0.000"
    assert trial.format == "tsv"


def test_tsv_round_trip(tmp_path):
    trial = read_trial(DATA / "trc" / "opensim.trc")
    write_trial(tmp_path / "rt.tsv", trial)
    back = read_trial(tmp_path / "rt.tsv")
    assert back.labels == trial.labels and back.rate_hz == trial.rate_hz
    np.testing.assert_allclose(back.markers, trial.markers, atol=5e-4)
    np.testing.assert_allclose(back.time_s, trial.time_s)


QTM = (
    "NO_OF_FRAMES\t2\nFREQUENCY\t{rate}\nDATA_INCLUDED\t{kind}\nMARKER_NAMES\tA\tB\n"
    "{rows}"
)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("hello\tworld\n", r"not a Qualisys TSV file \(line 1 is not a header line"),
        ("NO_OF_FRAMES\t2\nFREQUENCY\t100\n1\t2\t3\n", "no MARKER_NAMES line"),
        (QTM.format(rate="100", kind="6D", rows=""), "DATA_INCLUDED is '6D'; only 3-D"),
        ("NO_OF_FRAMES\t2\nMARKER_NAMES\tA\n1\t2\t3\n", r"no FREQUENCY line \(the sampling"),
        (QTM.format(rate="0", kind="3D", rows="1\t2\t3\t4\t5\t6\n"), "FREQUENCY must be positive"),
        (QTM.format(rate="-5", kind="3D", rows="1\t2\t3\t4\t5\t6\n"), "FREQUENCY must be"),
        (QTM.format(rate="fast", kind="3D", rows=""), "line 2: FREQUENCY 'fast' is not a number"),
        (QTM.format(rate="100", kind="3D", rows="1\t2\t3\t4\n"), r"line 5: 4 cells for 2 markers"),
        (QTM.format(rate="100", kind="3D", rows="1\t2\t3\t4\t5\tx\n"), "no data rows"),
        (QTM.format(rate="100", kind="3D", rows=""), "no data rows"),
        (QTM.format(rate="100", kind="3D", rows="0\t0\t0\t0\t0\t0\n"), "every sample of every"),
        (
            QTM.format(rate="100", kind="3D", rows="Frame\tTime\tA X\tA Y\tA Z\n"),
            "line 5: no column 'B X' in the column-header row",
        ),
    ],
)
def test_tsv_errors(tmp_path, text, match):
    path = tmp_path / "bad.tsv"
    path.write_text(text)
    with pytest.raises(InputError, match=match):
        read_tsv(path)


# -- CSV header styles and separators ---------------------------------------------------------


@pytest.mark.parametrize(
    "header",
    [
        "time,A_x,A_y,A_z",
        "Time,A.X,A.Y,A.Z",
        "time_s,A X,A Y,A Z",
        "Frame,Time (s),A:x,A:y,A:z",
        "frame#,t,A_X,A_Y,A_Z",
    ],
)
def test_csv_header_styles(tmp_path, header):
    frame = header.lower().startswith("frame")
    rows = "\n".join(("1," if frame else "") + f"{k / 10},1,2,{k}" for k in range(3))
    path = tmp_path / "h.csv"
    path.write_text(header + "\n" + rows + "\n")
    trial = read_trial(path)
    assert trial.labels == ("A",)
    assert trial.rate_hz == pytest.approx(10.0)
    np.testing.assert_allclose(trial.markers[:, 0, 2], [0, 1, 2])


def test_csv_label_with_separators_splits_at_the_last(tmp_path):
    path = tmp_path / "sep.csv"
    path.write_text("time,Hand.R_MC3_x,Hand.R_MC3_y,Hand.R_MC3_z\n0,1,2,3\n0.1,1,2,3\n")
    assert read_trial(path).labels == ("Hand.R_MC3",)


def test_csv_tab_separated(tmp_path):
    path = tmp_path / "tab.csv"
    path.write_text("# rate_hz: 50\ntime\tA_x\tA_y\tA_z\n0\t1.5\t2\t3\n0.02\t\t\t\n")
    trial = read_trial(path)
    np.testing.assert_allclose(trial.markers[0, 0], [1.5, 2, 3])
    assert np.isnan(trial.markers[1, 0]).all()


def test_units_spelled_out(tmp_path):
    path = tmp_path / "u.csv"
    path.write_text("# units: Meters\n# rate_hz: 10\ntime,A_x,A_y,A_z\n0,1,2,3\n")
    trial = read_trial(path)
    assert trial.units == "Meters"
    np.testing.assert_allclose(trial.markers[0, 0], [1000, 2000, 3000])


def test_infinite_coordinates_are_gaps_with_a_warning(tmp_path, caplog):
    path = tmp_path / "inf.csv"
    path.write_text("# rate_hz: 10\ntime,A_x,A_y,A_z\n0,1,2,3\n0.1,inf,2,3\n0.2,-Infinity,1,1\n")
    trial = read_trial(path)
    assert np.isnan(trial.markers[1:, 0, 0]).all()
    assert "2 coordinates are infinite or beyond 1e+09 mm; read as gaps" in caplog.text


def test_implausible_coordinates_are_gaps(tmp_path, caplog):
    path = tmp_path / "far.trc"
    path.write_text("PathFileType\t4\nDataRate\tUnits\n100\tm\nFrame#\tTime\tA\t\t\n\t\tX1\tY1\t"
                    "Z1\n1\t0\t1\t2\t3\n2\t0.01\t1e308\t2\t3\n3\t0.02\t1e7\t1\t1\n")
    trial = read_trial(path)
    assert np.isnan(trial.markers[1:, 0]).all()
    np.testing.assert_allclose(trial.markers[0, 0], [1000, 2000, 3000])
    assert "2 coordinates are infinite or beyond 1e+09 mm; read as gaps" in caplog.text


# -- text encodings ----------------------------------------------------------------------------


def test_windows_1252_labels_read_with_a_warning(tmp_path, caplog):
    text = (DATA / "trc" / "opensim.trc").read_text().replace("T3", "Tpouce\u00e9")
    path = tmp_path / "latin.trc"
    path.write_bytes(text.encode("cp1252"))
    trial = read_trial(path)
    assert trial.labels[-1] == "Tpouce\u00e9"
    assert "not UTF-8 (byte 0xe9 at offset" in caplog.text and "Windows-1252" in caplog.text


def test_utf16_with_bom(tmp_path):
    text = (DATA / "csv" / "header.csv").read_text()
    path = tmp_path / "excel.csv"
    path.write_bytes(text.encode("utf-16"))
    trial = read_trial(path)
    np.testing.assert_allclose(trial.markers, _expected(), equal_nan=True)


def test_neither_utf8_nor_cp1252(tmp_path):
    path = tmp_path / "bin.trc"
    path.write_bytes(b"PathFileType\t4\n\x81\x8d\x8f\n")
    with pytest.raises(
        InputError, match=r"bin.trc: not UTF-8 text \(byte 0x81 at offset 15\), nor Windows-1252"
    ):
        read_trial(path)


# -- TRC header variants -----------------------------------------------------------------------

TRC = (
    "PathFileType\t4\t(X/Y/Z)\tx.trc\n{keys}\n{values}\nFrame#\tTime\tA\t\t\n\t\tX1\tY1\tZ1\n\n"
    "{rows}"
)


def test_trc_camera_rate_when_no_data_rate(tmp_path, caplog):
    path = tmp_path / "cam.trc"
    path.write_text(TRC.format(keys="CameraRate\tUnits", values="60\tmm", rows="1\t0\t1\t2\t3\n"))
    assert read_trial(path).rate_hz == 60.0
    assert "no DataRate in the TRC header; using CameraRate" in caplog.text


def test_trc_rate_from_time_column(tmp_path, caplog):
    rows = "".join(f"{k + 1}\t{k / 250}\t1\t2\t3\n" for k in range(4))
    path = tmp_path / "time.trc"
    path.write_text(TRC.format(keys="Units", values="mm", rows=rows))
    assert read_trial(path).rate_hz == pytest.approx(250.0)
    assert "Hz from the Time column" in caplog.text
    path.write_text(TRC.format(keys="Units", values="mm", rows="1\t0\t1\t2\t3\n"))
    with pytest.raises(InputError, match="one sample and no DataRate in the TRC header"):
        read_trial(path)


def test_trc_truncated_file_keeps_full_rows(tmp_path, caplog):
    text = (DATA / "trc" / "opensim.trc").read_text()
    cut = text[: text.rindex("\n", 0, len(text) - 1) + 12]  # into the last row
    path = tmp_path / "cut.trc"
    path.write_text(cut)
    trial = read_trial(path)
    assert trial.n_samples == 4
    assert re.search(r"cut.trc: line \d+ dropped: \d+ fields, fewer than the header's 20",
                     caplog.text)
    assert "NumFrames is 5 but the file holds 4 rows (truncated?)" in caplog.text
    path.write_text(text.rstrip("\n"))  # a complete last row without a line break is kept
    assert read_trial(path).n_samples == 5


@pytest.mark.parametrize("suffix", [".trc", ".csv", ".tsv"])
def test_huge_expansion_is_refused(tmp_path, suffix):
    """A header naming 20000 markers over 300 one-value rows would be 18 M values (144 MB)."""
    labels = [f"M{i}" for i in range(20000)]
    if suffix == ".trc":
        head = TRC.format(keys="DataRate\tUnits", values="100\tmm", rows="").replace(
            "A\t\t", "\t\t\t".join(labels)
        )
        rows = "".join(f"{k}\t{k / 100}\n" for k in range(300))
    elif suffix == ".csv":
        head = "# rate_hz: 100\ntime," + ",".join(f"{s}_x,{s}_y,{s}_z" for s in labels) + "\n"
        rows = "".join(f"{k / 100}\n" for k in range(300))
    else:
        head = "FREQUENCY\t100\nMARKER_NAMES\t" + "\t".join(labels) + "\n"
        head += "Frame\tTime\t" + "\t".join(f"{s} {a}" for s in labels for a in "XYZ") + "\n"
        rows = "".join(f"{k}\t{k / 100}\n" for k in range(300))
    path = tmp_path / f"wide{suffix}"
    path.write_text(head + rows)
    with pytest.raises(
        InputError, match=r"the rows hold far fewer cells than the header's markers need"
    ):
        read_trial(path)
