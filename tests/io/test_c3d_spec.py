"""C3D reading checked against the format itself (files built by tests/c3dspec.py), the choice
of the ``c3d`` package and its failure modes, repeated labels and LABELS2."""

from __future__ import annotations

import logging
import struct
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from c3dspec import build_c3d

from cmcfit.errors import InputError
from cmcfit.io import MarkerMap, Trial, describe, read_trial
from cmcfit.io.c3dio import read_c3d, write_c3d

DATA = Path(__file__).resolve().parents[1] / "data" / "c3d"
ALL_SAMPLES = sorted(DATA.glob("Sample0*/*.c3d")) + [DATA / "others" / "duplicate_labels.c3d"]


def _points(rng: np.random.Generator, n: int = 12, m: int = 4) -> np.ndarray:
    pts = rng.uniform(-2000.0, 2000.0, size=(n, m, 3)).round(1)
    pts[rng.random((n, m)) < 0.15] = np.nan
    return pts


def _write(tmp_path: Path, data: bytes, name: str = "t.c3d") -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


# -- every encoding, built from the specification ------------------------------------------------


@pytest.mark.parametrize("processor", ["intel", "dec", "mips"])
@pytest.mark.parametrize("storage", ["float", "integer"])
@pytest.mark.parametrize("analog", [(0, 0), (3, 4)])
def test_spec_encodings(tmp_path, processor, storage, analog):
    pts = _points(np.random.default_rng(1))
    data = build_c3d(pts, ["A", "B", "C", "D"], processor=processor, storage=storage,
                     analog_channels=analog[0], analog_per_frame=analog[1], rate=120.0,
                     first_frame=11)
    trial = read_c3d(_write(tmp_path, data))
    assert trial.meta["processor"] == processor
    assert trial.meta["storage"] == storage
    assert trial.meta["analog_channels"] == analog[0]
    assert trial.meta["first_frame"] == 11
    assert trial.rate_hz == 120.0 and trial.labels == ("A", "B", "C", "D")
    np.testing.assert_allclose(trial.time_s, (10 + np.arange(12)) / 120.0)
    np.testing.assert_array_equal(np.isnan(trial.markers), np.isnan(pts))
    step = 0.1 if storage == "integer" else 2e-4  # scale step, or float32 rounding at 2000 mm
    np.testing.assert_allclose(trial.markers, pts, rtol=0, atol=step / 2 + 1e-9)


@pytest.mark.parametrize(("units", "factor"), [("mm", 1.0), ("cm", 10.0), ("m", 1000.0),
                                               ("MM ", 1.0), ("meters", 1000.0)])
@pytest.mark.parametrize("processor", ["dec", "mips"])
def test_spec_units(tmp_path, units, factor, processor):
    pts = np.array([[[0.25, 0.5, 1.0]], [[1.5, 2.0, 2.5]]])
    trial = read_c3d(_write(tmp_path, build_c3d(pts, ["A"], units=units, processor=processor)))
    assert trial.units == units.strip()
    np.testing.assert_allclose(trial.markers, pts * factor, rtol=1e-6)


def test_decoder_matches_the_c3d_package_bit_for_bit():
    """The vectorised decoder gives exactly what c3d.Reader.read_frames gives."""
    import c3d

    for path in ALL_SAMPLES:
        trial = read_c3d(path)
        with open(path, "rb") as handle, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            frames = np.array([p for _, p, _ in c3d.Reader(handle).read_frames()])
        ref = np.where((frames[..., 3] >= 0)[..., None], frames[..., :3].astype(float), np.nan)
        np.testing.assert_array_equal(trial.markers, ref, err_msg=path.name)


# -- more than 255 points: POINT:LABELS2 ---------------------------------------------------------


def test_labels2_from_the_specification(tmp_path):
    m = 300
    labels = [f"MK{i:03d}" for i in range(m)]
    pts = _points(np.random.default_rng(2), n=6, m=m)
    trial = read_c3d(_write(tmp_path, build_c3d(pts, labels, processor="mips",
                                                storage="integer")))
    assert trial.markers.shape == (6, 300, 3)
    assert trial.labels == tuple(labels)
    np.testing.assert_array_equal(np.isnan(trial.markers), np.isnan(pts))
    # the 256th point really is the first label of LABELS2, and its data follow
    np.testing.assert_allclose(trial.marker("MK255"), pts[:, 255], atol=0.051)


def test_labels2_written_and_read_back(tmp_path):
    m = 600  # LABELS, LABELS2 and LABELS3
    labels = tuple(f"P{i}" for i in range(m))
    pts = _points(np.random.default_rng(3), n=5, m=m)
    write_c3d(tmp_path / "many.c3d", Trial(pts, labels, rate_hz=50.0))
    back = read_c3d(tmp_path / "many.c3d")
    assert back.labels == labels
    np.testing.assert_allclose(back.markers, pts, atol=2e-4)
    import c3d

    with open(tmp_path / "many.c3d", "rb") as handle, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = c3d.Reader(handle)
        dims = [reader.get(k).dimensions for k in ("POINT:LABELS", "POINT:LABELS2",
                                                   "POINT:LABELS3")]
    assert dims == [[4, 255], [4, 255], [4, 90]]


def test_labels2_missing_gives_placeholders(tmp_path, caplog):
    """A file that says 300 points but has no LABELS2: the last 45 are named POINT<n>."""
    pts = np.ones((2, 300, 3))
    data = build_c3d(pts, [f"M{i}" for i in range(300)]).replace(b"LABELS2", b"LABELSX")
    trial = read_c3d(_write(tmp_path, data))
    assert trial.labels[254] == "M254" and trial.labels[255] == "POINT256"
    assert trial.meta["unnamed_points"] == list(range(256, 301))
    assert "45 of 300 points have no label; named POINT<n>" in caplog.text


# -- labels: padding, non-UTF-8, repeats -------------------------------------------------------


def test_latin1_labels_are_read(tmp_path):
    pts = np.ones((2, 2, 3))
    trial = read_c3d(_write(tmp_path, build_c3d(pts, [b"Pouce\xe9", b"Main  \x00"])))
    assert trial.labels == ("Pouce\u00e9", "Main")


def test_control_characters_in_labels_become_question_marks(tmp_path):
    pts = np.ones((2, 2, 3))
    trial = read_c3d(_write(tmp_path, build_c3d(pts, [b"RM\nC3B", b"T\x07\x85X"])))
    assert trial.labels == ("RM?C3B", "T??X")
    with pytest.raises(InputError) as info:
        MarkerMap.default().apply(trial)
    assert "\n" not in str(info.value) and "RM?C3B" in str(info.value)


def test_duplicate_labels_sample():
    trial = read_c3d(DATA / "others" / "duplicate_labels.c3d")
    assert trial.markers.shape == (1050, 48, 3)
    assert trial.rate_hz == 100.0 and trial.units == "mm"
    assert (trial.meta["processor"], trial.meta["storage"]) == ("intel", "float")
    assert np.isnan(trial.markers).all(axis=2).sum() == 37199
    assert trial.indices("T8") == [0, 46, 47]
    info = describe(trial)
    assert info["repeated"]["T8"] == 3 and info["repeated"]["PSRG"] == 5
    assert list(info["missing_fraction"])[:3] == ["T8#1", "FRM", "ACG#1"]
    assert len(info["missing_fraction"]) == 48


def test_duplicate_label_refused_unless_picked():
    trial = read_c3d(DATA / "others" / "duplicate_labels.c3d")
    labels = {"H1": "T8", "H2": "FRM", "H3": "C7", "T1": "ACD", "T2": "ELG", "T3": "EMG"}
    with pytest.raises(
        InputError,
        match=r"duplicate_labels.c3d: protocol marker H1 is mapped to label 'T8', which appears "
        r"3 times in the file \(markers 1, 47, 48\); pick one in the map, e.g. H1=T8#3",
    ):
        MarkerMap(labels).apply(trial)
    for k, column in ((1, 0), (2, 46), (3, 47)):
        got = MarkerMap({**labels, "H1": f"T8#{k}"}).apply(trial)
        np.testing.assert_array_equal(got[:, 0], trial.markers[:, column])
        np.testing.assert_array_equal(got[:, 1], trial.marker("FRM"))
    got = MarkerMap.from_string("H1=T8#2,H2=FRM,H3=C7,T1=ACD,T2=ELG,T3=EMG").apply(trial)
    np.testing.assert_array_equal(got[:, 0], trial.markers[:, 46])


# -- the reader's choice: the pure-Python c3d package ------------------------------------------


def test_reader_is_the_c3d_package_not_ezc3d():
    code = (
        "import sys; from cmcfit.io import read_trial; "
        f"t = read_trial({str(DATA / 'Sample02' / 'sgi_real.c3d')!r}); "
        "print(t.meta['processor'], 'c3d' in sys.modules, 'ezc3d' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["mips", "True", "False"]


def test_pinned_c3d_version():
    from importlib.metadata import version

    assert version("c3d") == "0.6.0"


def test_missing_c3d_package_is_an_input_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "c3d", None)  # import c3d now raises ImportError
    with pytest.raises(
        InputError, match=r"Eb015pi.c3d: reading C3D files needs the 'c3d' package"
    ):
        read_c3d(DATA / "Sample01" / "Eb015pi.c3d")
    with pytest.raises(InputError, match=r"out.c3d: reading C3D files needs the 'c3d' package"):
        write_c3d(tmp_path / "out.c3d", Trial(np.ones((2, 1, 3)), ("A",), rate_hz=10.0))


def test_dec_file_without_analog_channels(tmp_path):
    """c3d 0.6.0 alone refuses it (it decodes the DEC zero ANALOG:RATE as -1.7e38); the reader
    corrects that and leaves the package as it was."""
    import c3d

    path = _write(tmp_path, build_c3d(np.ones((3, 2, 3)), ["A", "B"], processor="dec"))
    original = c3d.c3d.DEC_to_IEEE
    with (
        open(path, "rb") as handle,
        warnings.catch_warnings(),
        pytest.raises(AssertionError, match="inconsistent analog"),
    ):
        warnings.simplefilter("ignore")
        c3d.Reader(handle)
    trial = read_c3d(path)
    assert trial.meta["processor"] == "dec" and trial.meta["analog_channels"] == 0
    np.testing.assert_allclose(trial.markers, 1.0)
    assert c3d.c3d.DEC_to_IEEE is original


def test_package_exceptions_become_one_line_input_errors(tmp_path, monkeypatch):
    import c3d

    def explode(self, handle):
        raise RuntimeError("something\ninside the package")

    monkeypatch.setattr(c3d.Reader, "__init__", explode)
    with pytest.raises(
        InputError,
        match=r"^.*Eb015pi.c3d: garbled parameter section \(RuntimeError: something inside "
        r"the package\)$",
    ):
        read_c3d(DATA / "Sample01" / "Eb015pi.c3d")


def test_garbled_parameter_messages(tmp_path):
    data = bytearray(_sample())
    at = data.index(b"LABELS", 512)
    data[at + 6 : at + 8] = b"\xff\x7f"  # offset to the next parameter: far past the section
    data[at + 8] = 1  # bytes per element
    data[at + 9] = 7  # seven dimensions
    with pytest.raises(InputError, match=r"t.c3d: (garbled parameter section|malformed C3D "
                                         r"parameter) \((struct.error|ValueError|IndexError|"
                                         r"KeyError|AttributeError|TypeError): "):
        read_c3d(_write(tmp_path, bytes(data)))


def test_package_warnings_are_logged_not_raised(tmp_path, caplog):
    """The package warns (e.g. no analog data); the reader logs that at debug level."""
    caplog.set_level(logging.DEBUG, logger="cmcfit.io.c3dio")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        read_c3d(_write(tmp_path, build_c3d(np.ones((2, 1, 3)), ["A"])))
    assert "c3d: No analog data found in file." in caplog.text


def test_malformed_parameter_section_does_not_crash_the_interpreter(tmp_path):
    """ezc3d has segfaulted on these; the reader must end in an InputError, in a subprocess
    so that a crash would show as a signal rather than take the test run down."""
    base = bytearray((DATA / "Sample02" / "pc_real.c3d").read_bytes())
    cases = []
    for at, value in [(512 + 4, 0x7F), (512 + 5, 0x00), (512 + 6, 0xFF), (512 + 30, 0xFF)]:
        bad = bytearray(base)
        bad[at] = value
        cases.append(bytes(bad))
    paths = []
    for i, data in enumerate(cases):
        paths.append(_write(tmp_path, data, f"bad{i}.c3d"))
    code = (
        "import sys\nfrom cmcfit.errors import InputError\nfrom cmcfit.io import read_trial\n"
        "for p in sys.argv[1:]:\n"
        "    try:\n        read_trial(p)\n        print('read')\n"
        "    except InputError as e:\n        print('refused')\n"
    )
    out = subprocess.run([sys.executable, "-c", code, *map(str, paths)], capture_output=True,
                         text=True, timeout=60, check=False)
    assert out.returncode == 0, out.stderr
    assert len(out.stdout.split()) == len(paths)


# -- header and parameter checks ---------------------------------------------------------------


def _sample() -> bytearray:
    return bytearray((DATA / "Sample01" / "Eb015pi.c3d").read_bytes())


def test_parameter_block_zero(tmp_path):
    data = _sample()
    data[0] = 0
    with pytest.raises(InputError, match=r"header points to parameter block 0 \(blocks count "
                                         r"from 1; usually 2\)"):
        read_c3d(_write(tmp_path, bytes(data)))


def test_parameter_block_points_at_data(tmp_path):
    data = _sample()
    data[0] = 20  # a data block, not the parameter section
    with pytest.raises(
        InputError, match=r"unknown C3D processor type \d+ at parameter block 20 \(expected 84 "
        r"Intel, 85 DEC, 86 MIPS; is the header's parameter block right\?\)",
    ):
        read_c3d(_write(tmp_path, bytes(data)))


def test_empty_parameter_section(tmp_path):
    data = _sample()
    data[512 + 2] = 0
    with pytest.raises(InputError, match=r"parameter section at block 2 is empty \(0 blocks\)"):
        read_c3d(_write(tmp_path, bytes(data)))


def test_two_gigabyte_claim_in_a_small_file(tmp_path):
    """A 1.5 kB file whose TRIAL:ACTUAL_END_FIELD says 2**32 − 1 frames of 65535 points (the
    header's last frame word saturated at 65535, as in a file of more frames than it holds)."""
    data = bytearray(build_c3d(np.ones((1, 1, 3)), ["A"]))
    struct.pack_into("<H", data, 2, 65535)
    struct.pack_into("<H", data, 8, 0xFFFF)
    at = data.index(b"USED", 512) + 4 + 2 + 2  # name, offset, type and no dimensions
    struct.pack_into("<H", data, at, 65535)
    at = data.index(b"ACTUAL_END_FIELD") + 16 + 2 + 2 + 1
    struct.pack_into("<HH", data, at, 0xFFFF, 0xFFFF)
    path = _write(tmp_path, bytes(data[:1536]))
    with pytest.raises(InputError, match=r"header promises 4294967295 samples of 65535 points "
                                         r"\(\d+ bytes\) but the file has 1536 bytes"):
        read_c3d(path)


def test_infinite_float_coordinates_are_gaps(tmp_path, caplog):
    pts = np.array([[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], [[np.inf, 2.0, 3.0], [4.0, 5.0, 6.0]]])
    data = bytearray(build_c3d(np.nan_to_num(pts, posinf=7.0), ["A", "B"]))
    start = (struct.unpack_from("<H", data, 16)[0] - 1) * 512
    struct.pack_into("<f", data, start + 2 * 16, np.inf)  # sample 2, marker A, x
    struct.pack_into("<f", data, start + 2 * 16 + 20, np.nan)  # sample 2, marker B, y
    trial = read_c3d(_write(tmp_path, bytes(data)))
    assert np.isnan(trial.markers[1]).all()
    np.testing.assert_allclose(trial.markers[0], pts[0])
    assert "2 point samples flagged valid hold non-finite coordinates; read as gaps" in (
        caplog.text
    )


def test_scale_zero_and_no_points(tmp_path):
    data = bytearray(build_c3d(np.ones((2, 1, 3)), ["A"], storage="integer"))
    at = data.index(b"SCALE", 512) + 5 + 2 + 2
    struct.pack_into("<f", data, at, 0.0)
    struct.pack_into("<f", data, 12, 0.0)
    with pytest.raises(InputError, match="POINT:SCALE must be finite and non-zero, got 0"):
        read_c3d(_write(tmp_path, bytes(data), "scale.c3d"))
    data = bytearray(build_c3d(np.ones((2, 1, 3)), ["A"]))
    struct.pack_into("<H", data, 2, 0)
    at = data.index(b"USED", 512) + 4 + 2 + 2
    struct.pack_into("<H", data, at, 0)
    with pytest.raises(InputError, match=r"no 3-D points in the file \(POINT:USED is 0\)"):
        read_c3d(_write(tmp_path, bytes(data), "none.c3d"))


def test_read_trial_on_real_samples_all_read():
    for path in ALL_SAMPLES:
        trial = read_trial(path)
        assert trial.format == "c3d" and trial.n_samples > 0, path
