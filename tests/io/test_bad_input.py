"""Bad input never crashes: every case of the issue ends in a one-line error naming the file and
the cause, exit code 2, and memory bounded by the file's real size; and ``cmcfit markers``."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from c3dspec import build_c3d

from cmcfit.errors import InputError
from cmcfit.io import read_trial, write_trial

DATA = Path(__file__).resolve().parents[1] / "data"
SAMPLE = DATA / "c3d" / "Sample01" / "Eb015pi.c3d"
TRC = (
    "PathFileType\t4\t(X/Y/Z)\tx.trc\nDataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n"
    "{rate}\t{rate}\t{frames}\t1\tmm\nFrame#\tTime\tH1\t\t\n\t\tX1\tY1\tZ1\n\n{rows}"
)


def _run(*args):
    return subprocess.run([sys.executable, "-m", "cmcfit", *map(str, args)], capture_output=True,
                          text=True, timeout=120, check=False)


def _c3d_claiming(frames: int = 0xFFFFFFFF, points: int = 65535) -> bytes:
    """A 1 kB C3D file whose header and parameters claim ``frames`` samples of ``points``."""
    data = bytearray(build_c3d(np.ones((1, 1, 3)), ["H1"]))
    struct.pack_into("<H", data, 2, points)
    struct.pack_into("<H", data, 8, 0xFFFF)  # header last frame saturated: count from parameters
    struct.pack_into("<H", data, data.index(b"USED", 512) + 8, points)
    at = data.index(b"ACTUAL_END_FIELD") + 16 + 5
    struct.pack_into("<HH", data, at, frames & 0xFFFF, frames >> 16)
    return bytes(data[:1024])


def _cases(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """name → (file, the cause its error must state)."""
    sample = SAMPLE.read_bytes()
    out: dict[str, tuple[Path, str]] = {}

    def put(name, data, cause):
        path = tmp_path / name
        if isinstance(data, str):
            path.write_text(data)
        else:
            path.write_bytes(data)
        out[name] = (path, cause)

    put("truncated.c3d", sample[:100_000], "header promises 450 samples of 26 points")
    put("header_only.c3d", sample[:512], "parameter section (block 2) is not in the file")
    put("params_cut.c3d", sample[:700], "parameter section (9 blocks from block 2) runs past")
    put("truncated.trc", TRC.format(rate=100, frames=5, rows="")[:60], "TRC header is incomplete")
    bad_block = bytearray(sample)
    bad_block[0] = 7
    put("wrong_block.c3d", bytes(bad_block), "unknown C3D processor type")
    bad_block[0] = 0
    put("block_zero.c3d", bytes(bad_block), "header points to parameter block 0")
    past = bytearray(sample)
    struct.pack_into("<H", past, 8, 60000)
    put("past_end.c3d", bytes(past), "header promises 60000 samples of 26 points")
    put("claim_2gb.c3d", _c3d_claiming(), "header promises 4294967295 samples of 65535 points")
    rate0 = bytearray(build_c3d(np.ones((3, 1, 3)), ["H1"]))
    struct.pack_into("<f", rate0, 20, 0.0)
    struct.pack_into("<f", rate0, rate0.index(b"RATE", 512) + 8, 0.0)
    put("rate0.c3d", bytes(rate0), "POINT:RATE must be positive, got 0")
    put("rate_neg.trc", TRC.format(rate=-100, frames=1, rows="1\t0\t1\t2\t3\n"),
        "DataRate must be positive, got '-100'")
    put("rate0.csv", "# rate_hz: 0\ntime,H1_x,H1_y,H1_z\n0,1,2,3\n", "rate_hz must be positive")
    put("rate0.tsv", "FREQUENCY\t0\nMARKER_NAMES\tH1\n1\t2\t3\n", "FREQUENCY must be positive")
    put("nan.trc", TRC.format(rate=100, frames=2,
                              rows="1\t0\tNaN\tNaN\tNaN\n2\t0.01\tinf\tinf\t-inf\n"),
        "no marker data: every sample of every marker is a gap")
    nan_c3d = bytearray(build_c3d(np.ones((2, 1, 3)), ["H1"]))
    start = (struct.unpack_from("<H", nan_c3d, 16)[0] - 1) * 512
    for k in range(2):
        struct.pack_into("<f", nan_c3d, start + 16 * k, np.nan)
    put("nan.c3d", bytes(nan_c3d), "no marker data: every sample of every marker is a gap")
    put("labels.trc", b"PathFileType\t4\n\x81\x8d\x8f\x90\x9d\n", "not UTF-8 text (byte 0x81")
    put("empty.c3d", b"", "file is empty")
    put("empty.trc", b"", "file is empty")
    (tmp_path / "folder.c3d").mkdir()
    out["folder.c3d"] = (tmp_path / "folder.c3d", "is a directory, not a marker file")
    out["missing.trc"] = (tmp_path / "missing.trc", "file does not exist")
    put("garbage.c3d", bytes(range(256)) * 8, "not a C3D file (byte 2 is 0x01")
    return out


CASES = ["truncated.c3d", "header_only.c3d", "params_cut.c3d", "truncated.trc", "wrong_block.c3d",
         "block_zero.c3d", "past_end.c3d", "claim_2gb.c3d", "rate0.c3d", "rate_neg.trc",
         "rate0.csv", "rate0.tsv", "nan.trc", "nan.c3d", "labels.trc", "empty.c3d", "empty.trc",
         "folder.c3d", "missing.trc", "garbage.c3d"]


@pytest.mark.parametrize("name", CASES)
def test_reader_error_names_file_and_cause(tmp_path, name):
    path, cause = _cases(tmp_path)[name]
    with pytest.raises(InputError) as info:
        read_trial(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ") and "\n" not in message
    assert cause in message, message


_DRIVER = """
import contextlib, io, json, sys
from cmcfit.cli import main
for arg in sys.argv[1:]:
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            main(json.loads(arg))
            code = 0
        except SystemExit as exc:
            code = exc.code
    print(json.dumps([code, err.getvalue(), out.getvalue()]))
"""


@pytest.mark.slow
def test_cli_one_line_exit_2(tmp_path):
    """Every case through ``cmcfit fit`` and ``cmcfit markers --json`` (one interpreter runs
    all the commands, each through the console-script entry point ``cmcfit.cli.main``)."""
    cases = _cases(tmp_path)
    model = tmp_path / "m.json"
    commands = []
    for name in CASES:
        path = str(cases[name][0])
        commands += [["fit", path, "-o", str(model)], ["markers", path, "--json"]]
    r = subprocess.run([sys.executable, "-c", _DRIVER, *map(json.dumps, commands)],
                       capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 0, r.stderr
    results = [json.loads(line) for line in r.stdout.splitlines()]
    assert len(results) == len(commands)
    for command, (code, err, out) in zip(commands, results):
        path = command[1]
        cause = cases[Path(path).name][1]
        lines = err.strip().splitlines()
        assert code == 2, (command, err)
        assert len(lines) == 1 and lines[0].startswith(f"cmcfit: error: {path}: "), lines
        assert cause in lines[0], (command, lines)
        assert out == ""
    assert not model.exists()


@pytest.mark.parametrize("suffix", [".c3d", ".trc"])
def test_memory_is_bounded_by_the_file_size(tmp_path, suffix):
    """A 1 kB file that claims gigabytes: the reader allocates next to nothing."""
    path = tmp_path / f"claim{suffix}"
    if suffix == ".c3d":
        path.write_bytes(_c3d_claiming())
    else:
        path.write_text(TRC.format(rate=100, frames=2_000_000_000, rows="1\t0\t1\t2\t3\n"))
    tracemalloc.start()
    try:
        try:
            read_trial(path)
        except InputError:
            pass
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 2_000_000, peak


def test_error_messages_stay_one_line():
    exc = InputError("odd\nname.trc", "label 'a\rb' and\x0bmore\u2028")
    assert str(exc) == "odd\\nname.trc: label 'a\\rb' and\\x0bmore\\u2028"
    assert exc.source == "odd\nname.trc" and exc.reason == "label 'a\\rb' and\\x0bmore\\u2028"


@pytest.mark.parametrize("storage", ["integer", "float"])
def test_memory_for_a_real_file_is_a_small_multiple_of_its_size(tmp_path, storage):
    """The points alone, as float64, are 3 x an integer-storage file; the whole read stays
    under 8 x."""
    pts = np.random.default_rng(0).uniform(-1000, 1000, size=(20000, 10, 3))
    path = tmp_path / "big.c3d"
    path.write_bytes(build_c3d(pts, [f"M{i}" for i in range(10)], storage=storage))
    size = path.stat().st_size
    tracemalloc.start()
    try:
        read_trial(path)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 8 * size, (peak, size)


# -- cmcfit markers ----------------------------------------------------------------------------


def test_markers_json_c3d():
    r = _run("markers", SAMPLE, "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["format"] == "c3d" and info["processor"] == "intel"
    assert info["rate_hz"] == 50.0 and info["units"] == "mm" and info["n_samples"] == 450
    assert len(info["labels"]) == 26 and info["labels"][0] == "RFT1"
    assert set(info["missing_fraction"]) == set(info["labels"])
    assert all(0.0 <= v <= 1.0 for v in info["missing_fraction"].values())
    assert sum(info["missing_fraction"].values()) * 450 == pytest.approx(226)
    assert {"labels", "rate_hz", "units", "n_samples", "missing_fraction", "format",
            "processor"} <= set(info)


def test_markers_json_mips_and_trc_units():
    info = json.loads(_run("markers", DATA / "c3d" / "Sample02" / "sgi_int.c3d", "--json").stdout)
    assert (info["processor"], info["storage"]) == ("mips", "integer")
    info = json.loads(_run("markers", DATA / "trc" / "motive_m.trc", "--json").stdout)
    assert info["format"] == "trc" and info["units"] == "m" and "processor" not in info
    assert info["missing_fraction"]["Hand:T2"] == pytest.approx(0.2)


def test_markers_text_with_repeated_labels_and_presets(tmp_path):
    r = _run("markers", DATA / "c3d" / "others" / "duplicate_labels.c3d")
    assert r.returncode == 0, r.stderr
    out = r.stdout.splitlines()
    assert out[0].endswith("duplicate_labels.c3d: c3d (intel, float), 48 markers, 1050 samples "
                           "at 100 Hz (10.49 s), stored in mm")
    assert any(line.split()[:2] == ["48", "T8#3"] for line in out)
    assert out[-1].startswith("repeated labels: 'T8' (3 times), 'ACG' (2 times)")
    assert "a marker map must pick one as LABEL#k" in out[-1]
    rng = np.random.default_rng(1)
    from cmcfit.simulate import PhantomOptions, random_hand, simulate_repetition

    trial, _ = simulate_repetition(random_hand(rng), rng, PhantomOptions(n_samples=300),
                                   side="left")
    write_trial(tmp_path / "left.trc", trial)
    r = _run("markers", tmp_path / "left.trc")
    assert r.stdout.splitlines()[-2].startswith("proposed map: --map preset:vicon-left  (left hand")
    assert r.stdout.splitlines()[-1].startswith("  frame: hand TCS (left hand) x LMC3B→LMC3H")
