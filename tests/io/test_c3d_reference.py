"""Every real C3D file in tests/data held against an independent reader.

ezc3d (PyPI, pinned in the test extra) is the reference: labels, rate, sample count and every
point to 1e-6 mm (after the file's POINT:UNITS). Where ezc3d refuses a file (MIPS processor
files; Dance.c3d, "OFFSET parameter is not an INT" in ezc3d 1.7.2), the reference is the
``c3d`` package's own frame loop (``Reader.read_frames``), which shares none of cmcfit's
vectorised decoding.
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

import numpy as np
import pytest

from cmcfit.io import UNIT_TO_MM, read_trial
from cmcfit.io.c3dio import read_c3d

DATA = Path(__file__).resolve().parents[1] / "data" / "c3d"
FILES = sorted(p for p in DATA.rglob("*") if p.suffix.lower() == ".c3d")
#: Files ezc3d 1.7.2 refuses, and why.
EZC3D_REFUSES = {
    "sgi_int.c3d": "MIPS processor type not supported",
    "sgi_real.c3d": "MIPS processor type not supported",
    "Dance.c3d": "OFFSET parameter is not an INT",
}


def _mm(units: str) -> float:
    key = units.strip().lower()
    return {"mete": 1000.0}.get(key, UNIT_TO_MM.get(key, 1.0))


def _ezc3d(path: Path):
    ezc3d = pytest.importorskip("ezc3d")
    c = ezc3d.c3d(str(path))
    point = c["parameters"]["POINT"]
    labels = list(point["LABELS"]["value"])
    for k in range(2, 10):
        more = point.get(f"LABELS{k}")
        if more is None:
            break
        labels.extend(more["value"])
    xyz = np.moveaxis(c["data"]["points"][:3], [0, 1, 2], [2, 1, 0])  # (n, m, 3)
    units = point["UNITS"]["value"][0] if "UNITS" in point else "mm"
    return labels, float(point["RATE"]["value"][0]), xyz * _mm(units)


def _frame_loop(path: Path, n_samples: int):
    """Points from the c3d package's own frame loop (its count can run one past the file)."""
    import c3d

    with open(path, "rb") as handle, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = c3d.Reader(handle)
        frames = []
        for _, points, _ in reader.read_frames():
            frames.append(np.where((points[:, 3] < 0)[:, None], np.nan, points[:, :3]))
            if len(frames) == n_samples:
                break
        labels = [s.strip() for s in reader.point_labels]
        units = reader.get("POINT:UNITS").string_value.strip()
        return labels, float(reader.point_rate), np.asarray(frames) * _mm(units)


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_points_match_an_independent_reader(path):
    trial = read_trial(path, zero_is_gap=False)
    if path.name in EZC3D_REFUSES:
        ezc3d = pytest.importorskip("ezc3d")
        with pytest.raises(Exception, match=EZC3D_REFUSES[path.name]):
            ezc3d.c3d(str(path))
        labels, rate, xyz = _frame_loop(path, trial.n_samples)
    else:
        labels, rate, xyz = _ezc3d(path)
    n = trial.markers.shape[1]
    assert list(trial.labels) == [s.strip() for s in labels[:n]]
    assert trial.rate_hz == pytest.approx(rate, rel=1e-12)
    assert xyz.shape == trial.markers.shape
    gaps = np.isnan(trial.markers).any(axis=2)
    np.testing.assert_array_equal(gaps, np.isnan(xyz).any(axis=2))
    if trial.meta["storage"] == "integer":
        # integer × POINT:SCALE is kept at float32 precision, as the c3d package gives it
        # (<= 1.2e-4 mm at 2 m); ezc3d keeps float64: compare after the same rounding
        xyz = xyz.astype(np.float32).astype(np.float64)
    np.testing.assert_allclose(trial.markers[~gaps], xyz[~gaps], rtol=0, atol=1e-6)


def test_dance_counts_samples_from_the_header(caplog):
    """c3d.org Dance.c3d: header frames 1-499, POINT:FRAMES 500, exactly 499 frames stored."""
    trial = read_c3d(DATA / "more" / "Dance.c3d")
    assert trial.n_samples == 499
    assert trial.meta["samples_from"] == "header"
    assert trial.time_s[0] == 0.0


def test_repeated_parameters_keep_the_last_and_warn(caplog):
    """Vicon Plug-in-Gait: PROCESSING repeats BODYMASS and 34 more; read, last one kept."""
    caplog.set_level(logging.WARNING, logger="cmcfit.io.c3dio")
    trial = read_c3d(DATA / "more" / "PiG_Calibration-FlatFoot-One.c3d")
    assert trial.markers.shape == (1, 138, 3)
    assert "BODYMASS" in trial.meta["repeated_parameters"]
    assert "kept the last of each, as ezc3d does" in caplog.text


def test_inconsistent_analog_counts_still_read_the_points(caplog):
    """c3d.org FP1.C3D has no ANALOG:USED (the c3d package then takes the header's 120 values
    for 120 channels and finds 1200 per frame); the points are read with the header's 120."""
    caplog.set_level(logging.WARNING, logger="cmcfit.io.c3dio")
    trial = read_c3d(DATA / "more" / "FP1.C3D")
    assert trial.markers.shape == (480, 8, 3)
    assert "analog section: no ANALOG:USED parameter; the header's 120" in caplog.text
    assert trial.units == "mete"  # stored cut short; read as metres
    assert np.nanmax(np.abs(trial.markers)) > 100.0


def test_more_frames_than_the_header_word_holds(tmp_path):
    """65540 frames: the header's last-frame word saturates at 65535 and the count comes from
    TRIAL:ACTUAL_END_FIELD (two 16-bit words). ezc3d 1.7.2 instead reads frames to the end of
    the file, so it takes the zero padding of the last 512-byte block for 28 more frames; the
    frames both read agree."""
    import struct

    from c3dspec import build_c3d

    n = 65540
    pts = np.ones((n, 1, 3))
    pts[:, 0, 0] = np.arange(n) % 1000
    data = build_c3d(pts, ["A"])
    assert struct.unpack_from("<H", data, 8)[0] == 65535
    path = tmp_path / "long.c3d"
    path.write_bytes(data)
    trial = read_c3d(path)
    assert trial.n_samples == n
    assert trial.meta["samples_from"] == "TRIAL:ACTUAL_END_FIELD"
    np.testing.assert_array_equal(trial.markers[:, 0, 0], pts[:, 0, 0])
    _, _, xyz = _ezc3d(path)
    assert xyz.shape == (n + 28, 1, 3)
    np.testing.assert_array_equal(xyz[:n], trial.markers)
