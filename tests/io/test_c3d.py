"""C3D reader and writer, on the c3d.org sample files and on files written here."""

from __future__ import annotations

import io
import os
import struct
import warnings
from pathlib import Path

import numpy as np
import pytest

from cmcfit.errors import InputError
from cmcfit.io import Trial
from cmcfit.io.c3dio import read_c3d, write_c3d

DATA = Path(__file__).resolve().parents[1] / "data" / "c3d"
SAMPLE01 = {
    "Eb015pi.c3d": ("intel", "integer"),
    "Eb015pr.c3d": ("intel", "float"),
    "Eb015vi.c3d": ("dec", "integer"),
    "Eb015vr.c3d": ("dec", "float"),
}
SAMPLE02 = {
    "pc_int.c3d": ("intel", "integer"),
    "pc_real.c3d": ("intel", "float"),
    "dec_int.c3d": ("dec", "integer"),
    "dec_real.c3d": ("dec", "float"),
    "sgi_int.c3d": ("mips", "integer"),
    "sgi_real.c3d": ("mips", "float"),
}
SAMPLE01_LABELS = [
    "RFT1",
    "RFT2",
    "RFT3",
    "LFT1",
    "LFT2",
    "LFT3",
    "RSK1",
    "RSK2",
    "RSK3",
    "RSK4",
    "LSK1",
    "LSK2",
    "LSK3",
    "LSK4",
    "RTH1",
    "RTH2",
    "RTH3",
    "RTH4",
    "LTH1",
    "LTH2",
    "LTH3",
    "LTH4",
    "PV1",
    "PV2",
    "PV3",
    "pv4",
]


def _random_trial(rng: np.random.Generator, n: int = 25, m: int = 5, **kw) -> Trial:
    markers = rng.uniform(-3000.0, 3000.0, size=(n, m, 3))
    markers[rng.random((n, m)) < 0.2] = np.nan
    labels = kw.pop("labels", tuple(f"MK{i}" for i in range(m)))
    return Trial(markers, labels, rate_hz=kw.pop("rate_hz", 200.0), **kw)


def _c3d_bytes(points: np.ndarray, labels: list[str], *, units: str = "mm", rate=100.0) -> bytes:
    """A float-storage C3D file written with the c3d package directly (points (n, m, 3))."""
    import c3d

    writer = c3d.Writer(point_rate=rate, analog_rate=0.0, point_units=units)
    width = max(len(s) for s in labels)
    writer.point_group.add_str(
        "LABELS", "", "".join(s.ljust(width) for s in labels), width, len(labels)
    )
    frames = []
    for sample in points:
        p = np.zeros((len(sample), 5), np.float32)
        p[:, :3] = np.nan_to_num(sample)
        p[:, 3] = np.where(np.isfinite(sample).all(axis=1), 0.0, -1.0)
        frames.append((p, np.zeros((0, 0))))
    writer.add_frames(frames)
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        writer.write(buf)
    return buf.getvalue()


# -- the real sample files -------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(SAMPLE01))
def test_sample01(name):
    trial = read_c3d(DATA / "Sample01" / name)
    assert trial.markers.shape == (450, 26, 3)
    assert trial.labels == tuple(SAMPLE01_LABELS)
    assert trial.rate_hz == 50.0
    assert trial.units == "mm"
    assert trial.format == "c3d"
    assert (trial.meta["processor"], trial.meta["storage"]) == SAMPLE01[name]
    assert trial.meta["first_frame"] == 1
    np.testing.assert_allclose(trial.time_s, np.arange(450) / 50.0)
    # 226 occluded point-samples (negative residual), each all-NaN
    gaps = np.isnan(trial.markers)
    assert (gaps.all(axis=2) == gaps.any(axis=2)).all()
    assert gaps.all(axis=2).sum() == 226
    np.testing.assert_allclose(
        trial.markers[0, 0], [248.58334, 226.83334, 37.416668], rtol=0, atol=1e-4
    )


@pytest.mark.parametrize("name", sorted(SAMPLE02))
def test_sample02(name):
    trial = read_c3d(DATA / "Sample02" / name)
    assert trial.markers.shape == (89, 36, 3)
    assert trial.rate_hz == 50.0 and trial.units == "mm"
    assert trial.labels[:3] == ("RFT1", "RFT2", "RFT3")
    assert all(label == label.strip() and label for label in trial.labels)
    assert (trial.meta["processor"], trial.meta["storage"]) == SAMPLE02[name]
    assert np.isnan(trial.markers).all(axis=2).sum() == 228


@pytest.mark.parametrize(("folder", "names"), [("Sample01", SAMPLE01), ("Sample02", SAMPLE02)])
def test_encodings_agree(folder, names):
    trials = {name: read_c3d(DATA / folder / name) for name in names}
    ref = trials[sorted(names)[1]]  # a float file
    for name, trial in trials.items():
        assert trial.labels == ref.labels, name
        np.testing.assert_array_equal(np.isnan(trial.markers), np.isnan(ref.markers), name)
        step = abs(trial.meta["point_scale"]) if trial.meta["storage"] == "integer" else 1e-4
        np.testing.assert_allclose(
            trial.markers, ref.markers, rtol=0, atol=step * 1.001, err_msg=name
        )


def test_sample01_intel_and_dec_identical():
    a = read_c3d(DATA / "Sample01" / "Eb015pi.c3d").markers
    for name in ("Eb015pr.c3d", "Eb015vi.c3d", "Eb015vr.c3d"):
        np.testing.assert_array_equal(read_c3d(DATA / "Sample01" / name).markers, a)


def test_reading_emits_no_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_c3d(DATA / "Sample01" / "Eb015pi.c3d")


def test_reader_leaves_file_unchanged():
    path = DATA / "Sample01" / "Eb015vr.c3d"
    before = (path.read_bytes(), os.stat(path).st_mtime_ns)
    read_c3d(path)
    assert (path.read_bytes(), os.stat(path).st_mtime_ns) == before


# -- writer ----------------------------------------------------------------------------------


def test_round_trip_with_gaps(tmp_path):
    trial = _random_trial(np.random.default_rng(11))
    path = tmp_path / "rt.c3d"
    write_c3d(path, trial)
    back = read_c3d(path)
    assert back.labels == trial.labels
    assert back.rate_hz == trial.rate_hz
    assert back.units == "mm"
    assert back.meta["processor"] == "intel" and back.meta["storage"] == "float"
    np.testing.assert_array_equal(np.isnan(back.markers), np.isnan(trial.markers))
    np.testing.assert_allclose(back.markers, trial.markers, rtol=1e-7, atol=1e-6)
    np.testing.assert_allclose(back.time_s, trial.time_s)


def test_round_trip_partial_nan_is_a_gap(tmp_path):
    markers = np.ones((3, 2, 3))
    markers[1, 0, 2] = np.nan
    write_c3d(tmp_path / "p.c3d", Trial(markers, ("A", "B"), rate_hz=10.0))
    back = read_c3d(tmp_path / "p.c3d")
    assert np.isnan(back.markers[1, 0]).all()
    assert np.isfinite(back.markers[1, 1]).all()


def test_round_trip_time_offset_and_long_labels(tmp_path):
    labels = ("short", "a_much_longer_label_name", "x")
    trial = _random_trial(
        np.random.default_rng(12),
        m=3,
        labels=labels,
        rate_hz=60.0,
        time_s=(9 + np.arange(25)) / 60.0,
    )
    write_c3d(tmp_path / "t.c3d", trial)
    back = read_c3d(tmp_path / "t.c3d")
    assert back.labels == labels
    assert back.meta["first_frame"] == 10
    np.testing.assert_allclose(back.time_s, trial.time_s)


def test_round_trip_real_sample(tmp_path):
    trial = read_c3d(DATA / "Sample01" / "Eb015pi.c3d")
    write_c3d(tmp_path / "copy.c3d", trial)
    back = read_c3d(tmp_path / "copy.c3d")
    assert back.labels == trial.labels and back.n_samples == 450
    np.testing.assert_array_equal(back.markers, trial.markers)  # float32 values round-trip


def test_writer_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "keep.c3d"
    path.write_bytes(b"old")
    monkeypatch.setattr(os, "replace", lambda a, b: (_ for _ in ()).throw(OSError(13, "nope")))
    with pytest.raises(InputError, match="keep.c3d: cannot write file"):
        write_c3d(path, _random_trial(np.random.default_rng(13)))
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.c3d"]


@pytest.mark.parametrize(
    ("trial", "match"),
    [
        (Trial(np.zeros((0, 1, 3)), ("A",), rate_hz=10.0), "nothing to write"),
        (Trial(np.zeros((2, 1, 3)), ("Hé",), rate_hz=10.0), "not printable ASCII"),
        (Trial(np.zeros((2, 1, 3)), ("",), rate_hz=10.0), "cannot write marker label ''"),
        (Trial(np.zeros((2, 1, 3)), ("L" * 256,), rate_hz=10.0), "256-character marker label"),
        (Trial(np.zeros((2, 1, 3)), ("A",), rate_hz=1e39), "does not fit a C3D file"),
    ],
)
def test_writer_errors(tmp_path, trial, match):
    with pytest.raises(InputError, match=match):
        write_c3d(tmp_path / "bad.c3d", trial)
    assert not (tmp_path / "bad.c3d").exists()


# -- units, labels and other facts of hand-made files ----------------------------------------


@pytest.mark.parametrize(("units", "factor"), [("m", 1000.0), ("cm", 10.0), ("mm", 1.0)])
def test_units_converted(tmp_path, units, factor):
    points = np.array([[[0.1, 0.2, 0.3], [np.nan, np.nan, np.nan]], [[0.4, 0.5, 0.6], [1, 2, 3]]])
    path = tmp_path / "u.c3d"
    path.write_bytes(_c3d_bytes(points, ["A", "B"], units=units))
    trial = read_c3d(path)
    assert trial.units == units
    np.testing.assert_allclose(trial.markers, points * factor, rtol=1e-6)


def test_unknown_unit(tmp_path):
    path = tmp_path / "u.c3d"
    path.write_bytes(_c3d_bytes(np.ones((2, 1, 3)), ["A"], units="in"))
    with pytest.raises(InputError, match="u.c3d: unknown length unit 'in'"):
        read_c3d(path)


def test_missing_labels_get_placeholders(tmp_path, caplog):
    path = tmp_path / "l.c3d"
    data = _c3d_bytes(np.ones((2, 3, 3)), ["A", "B", "C"])
    path.write_bytes(data.replace(b"ABC", b"A  ", 1))  # LABELS is 1 char wide: "A", " ", " "
    trial = read_c3d(path)
    assert trial.labels == ("A", "POINT2", "POINT3")
    assert trial.meta["unnamed_points"] == [2, 3]
    assert "2 of 3 points have no label" in caplog.text


def test_nan_only_file(tmp_path):
    path = tmp_path / "gaps.c3d"
    write_c3d(path, Trial(np.full((4, 2, 3), np.nan), ("A", "B"), rate_hz=10.0))
    with pytest.raises(InputError, match="gaps.c3d: no marker data: every sample"):
        read_c3d(path)


def _patch_rate(data: bytes, old: float, new: float) -> bytes:
    """Set the header frame rate and POINT:RATE of a file written by write_c3d."""
    buf = bytearray(data)
    assert struct.unpack_from("<f", buf, 20)[0] == old
    struct.pack_into("<f", buf, 20, new)
    at = buf.index(b"RATE", 512)
    while at >= 0:
        value_at = at + 4 + 2 + 1 + 1  # name, offset to next, bytes per element, no dimensions
        if struct.unpack_from("<f", buf, value_at)[0] == old:
            struct.pack_into("<f", buf, value_at, new)
        at = buf.find(b"RATE", at + 4, 512 * 3)
    return bytes(buf)


@pytest.mark.parametrize("rate", [0.0, -50.0])
def test_rate_not_positive(tmp_path, rate):
    good = tmp_path / "good.c3d"
    write_c3d(good, _random_trial(np.random.default_rng(14), rate_hz=100.0))
    bad = tmp_path / "bad.c3d"
    bad.write_bytes(_patch_rate(good.read_bytes(), 100.0, rate))
    with pytest.raises(InputError, match=r"bad.c3d: POINT:RATE must be positive"):
        read_c3d(bad)


# -- malformed files -------------------------------------------------------------------------


def _sample_bytes(name: str = "Eb015pi.c3d") -> bytes:
    return (DATA / "Sample01" / name).read_bytes()


def test_not_a_c3d_file(tmp_path):
    path = tmp_path / "text.c3d"
    path.write_text("time,A_x,A_y,A_z\n" * 100)
    with pytest.raises(InputError, match=r"text.c3d: not a C3D file \(byte 2 is 0x69"):
        read_c3d(path)


def test_too_short(tmp_path):
    path = tmp_path / "short.c3d"
    path.write_bytes(_sample_bytes()[:300])
    with pytest.raises(InputError, match=r"short.c3d: too short for a C3D file \(300 bytes"):
        read_c3d(path)


def test_parameter_section_missing(tmp_path):
    path = tmp_path / "cut.c3d"
    path.write_bytes(_sample_bytes()[:700])
    with pytest.raises(InputError, match="parameter section .* runs past the end of the file"):
        read_c3d(path)
    data = bytearray(_sample_bytes()[:20_000])
    data[0] = 100
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"parameter section \(block 100\) is not in the file"):
        read_c3d(path)


def test_unknown_processor(tmp_path):
    data = bytearray(_sample_bytes())
    data[512 + 3] = 99
    path = tmp_path / "proc.c3d"
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match="unknown C3D processor type 99"):
        read_c3d(path)


def test_truncated_data(tmp_path):
    path = tmp_path / "trunc.c3d"
    path.write_bytes(_sample_bytes()[:100_000])
    with pytest.raises(
        InputError,
        match=r"header promises 450 samples of 26 points \(\d+ bytes\) "
        r"but the file has 100000 bytes",
    ):
        read_c3d(path)


def test_huge_frame_count_is_refused_before_reading(tmp_path):
    data = bytearray(_sample_bytes())
    struct.pack_into("<H", data, 8, 65000)  # header last_frame
    path = tmp_path / "huge.c3d"
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match="header promises 65000 samples"):
        read_c3d(path)


def test_inconsistent_metadata(tmp_path):
    data = bytearray(_sample_bytes())
    struct.pack_into("<H", data, 2, 27)  # header point count != POINT:USED
    path = tmp_path / "meta.c3d"
    path.write_bytes(bytes(data))
    with pytest.raises(
        InputError,
        match=r"meta.c3d: header and parameters disagree \(inconsistent point count! 27 header "
        r"!= 26 POINT:USED\)",
    ):
        read_c3d(path)


def test_random_corruption_never_escapes_as_a_raw_exception(tmp_path):
    rng = np.random.default_rng(2024)
    original = _sample_bytes("Eb015pr.c3d")
    path = tmp_path / "fuzz.c3d"
    outcomes = {"read": 0, "refused": 0}
    for _ in range(150):
        data = bytearray(original)
        for _ in range(int(rng.integers(1, 8))):
            at = int(rng.integers(0, 512 * 10))  # header and parameter section
            data[at] = int(rng.integers(0, 256))
        if rng.random() < 0.3:
            data = data[: int(rng.integers(1, len(data)))]
        path.write_bytes(bytes(data))
        try:
            trial = read_c3d(path)
        except InputError as exc:
            assert "\n" not in str(exc)
            assert str(exc).startswith(str(path))
            outcomes["refused"] += 1
        else:
            assert trial.markers.ndim == 3
            outcomes["read"] += 1
    assert outcomes["read"] and outcomes["refused"]


def test_missing_directory_and_empty(tmp_path):
    with pytest.raises(InputError, match="file does not exist"):
        read_c3d(tmp_path / "none.c3d")
    (tmp_path / "empty.c3d").write_bytes(b"")
    with pytest.raises(InputError, match="file is empty"):
        read_c3d(tmp_path / "empty.c3d")
    (tmp_path / "dir.c3d").mkdir()
    with pytest.raises(InputError, match="is a directory"):
        read_c3d(tmp_path / "dir.c3d")
