"""The command-line tool end to end, and its behaviour on bad input."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from cmcfit.io import Trial, read_trial, write_trial
from cmcfit.simulate import PhantomOptions, random_hand, simulate_repetition

MODEL_KEYS = {
    "schema", "method", "side", "mirrored", "fe_axis", "aa_axis", "A_h", "A_t", "d_mm",
    "skew_deg", "rom_deg", "rms_mm", "cost", "n_samples", "weights", "optimizer", "repetitions",
    "cross_validation",
}


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "cmcfit", *map(str, args)], capture_output=True, check=False,
                          text=True, cwd=cwd, timeout=600)


@pytest.mark.slow
def test_fit_and_angles_commands(phantom_dir, tmp_path):
    out, truth = phantom_dir
    hand = next(h for h in truth["hands"] if h["side"] == "left")
    model = tmp_path / "model.json"
    # the published anatomy cost, cross-validated: its model file holds both repetitions'
    # searches and the cross-validation
    r = run("fit", *(out / t for t in hand["trials"]), "--side", "left", "--map",
            out / "protocol_left.toml", "--method", "anatomy", "--search", "paper", "--restarts",
            "3", "-o", model)
    assert r.returncode == 0, r.stderr
    assert "FE axis" in r.stdout and "RoM" in r.stdout and "time:" in r.stdout
    data = json.loads(model.read_text())
    assert MODEL_KEYS <= set(data)
    assert data["schema"] == "cmcfit.model/1"
    assert data["side"] == "left" and data["mirrored"] is True
    assert np.array(data["A_h"]).shape == (4, 4)
    assert np.isclose(np.linalg.norm(data["fe_axis"]), 1.0)
    assert len(data["repetitions"]) == 2
    assert np.array(data["cross_validation"]["cost"]).shape == (2, 2)
    assert data["cross_validation"]["choice"] in (0, 1)
    assert data["optimizer"]["search"] == "paper" and data["optimizer"]["restarts"] == 3
    assert all(len(rep["restarts"]) == 3 for rep in data["repetitions"])
    assert data["weights"] == {"sigma_ps_deg": 5.0, "mu_d_mm": 5.0, "sigma_d_mm": 5.0}
    assert set(data["cost"]) == {"total", "ps", "rom", "d"}

    # angles of the first repetition: one row per sample, NaN where markers were missing
    angles = tmp_path / "angles.csv"
    trial = out / hand["trials"][0]
    r = run("angles", model, trial, "--map", out / "protocol_left.toml", "-o", angles)
    assert r.returncode == 0, r.stderr
    lines = angles.read_text().splitlines()
    assert lines[0] == "time_s,fe_deg,ps_deg,aa_deg,flags"
    tr = read_trial(trial)
    assert len(lines) - 1 == tr.n_samples
    rows = np.array([[float(x) for x in line.split(",")[:4]] for line in lines[1:]])
    gaps = (~np.isfinite(tr.markers[:, :6])).any(axis=(1, 2))
    assert np.all(np.isnan(rows[gaps, 1])) and np.all(np.isfinite(rows[~gaps, 1:]))
    # the model's angles on the fitted data span what the model file reports (both repetitions
    # together, so each one spans at most that)
    assert np.ptp(rows[~gaps, 1]) <= data["rom_deg"]["fe"] + 1e-6


def test_weights_and_map_string(phantom_dir, tmp_path):
    out, truth = phantom_dir
    hand = next(h for h in truth["hands"] if h["side"] == "right")
    spec = ",".join(f"{k}={v}" for k, v in hand["map"].items())
    model = tmp_path / "m.json"
    r = run("fit", out / hand["trials"][0], "--map", spec, "--method", "anatomy", "--restarts",
            "2", "--mu-d-mm", "3", "--sigma-ps-deg", "4", "-o", model)
    assert r.returncode == 0, r.stderr
    data = json.loads(model.read_text())
    assert data["weights"] == {"sigma_ps_deg": 4.0, "mu_d_mm": 3.0, "sigma_d_mm": 5.0}
    assert len(data["repetitions"]) == 1 and data["side"] == "right"
    # the default search is the global one, and it says what it did (the anatomy search's own
    # record: every cell of its grid a coarse candidate)
    opt = data["optimizer"]
    assert opt["search"] == "global"
    assert opt["coarse_candidates"] == [opt["grid_per_axis"] ** 2]
    assert opt["basins_within_1pct"][0] >= 1 and opt["evaluations"] > 0


def test_the_default_method_is_hybrid_and_anatomy_is_one_flag_away(phantom_dir, tmp_path):
    from cmcfit.cli.fit import fit
    from cmcfit.names import DEFAULT_METHOD

    option = next(p for p in fit.params if p.name == "method")
    assert option.default == DEFAULT_METHOD == "hybrid"
    out, truth = phantom_dir
    hand = next(h for h in truth["hands"] if h["side"] == "right")
    trials = [out / t for t in hand["trials"]]
    for args, method, mode in (((), "hybrid", "joint"),
                               (("--method", "anatomy"), "anatomy", None)):
        model = tmp_path / f"{method}.json"
        r = run("fit", *trials, "--map", out / "protocol_right.toml", *args, "-o", model)
        assert r.returncode == 0, r.stderr
        data = json.loads(model.read_text())
        # hybrid combines the repetitions jointly; the published anatomy fit cross-validates
        # them as before (its model file has no repetitions_mode)
        assert data["method"] == method and data.get("repetitions_mode") == mode
        assert ("joint" in data) == (mode == "joint")


def test_simulate_command(tmp_path):
    r = run("simulate", tmp_path / "sim", "--samples", "300", "--seed", "3", "--format", "csv")
    assert r.returncode == 0, r.stderr
    truth = json.loads((tmp_path / "sim" / "truth.json").read_text())
    assert [h["side"] for h in truth["hands"]] == ["right", "left"]
    for h in truth["hands"]:
        for t in h["trials"]:
            assert read_trial(tmp_path / "sim" / t).n_samples == 300


# ---------------------------------------------------------------------------- bad input


@pytest.fixture(scope="module")
def clean_trial():
    rng = np.random.default_rng(5)
    trial, _ = simulate_repetition(random_hand(rng), rng, PhantomOptions(n_samples=400,
                                                                         gap_fraction=0.0))
    return trial


def _labels_map(trial: Trial) -> str:
    return ",".join(f"{k}={v}" for k, v in zip(("H1", "H2", "H3", "T1", "T2", "T3"),
                                               trial.labels[:6]))


def _with_markers(trial: Trial, markers: np.ndarray) -> Trial:
    return replace(trial, markers=markers, time_s=None)


def _bad_files(trial, tmp_path):
    m = np.array(trial.markers)
    few = m.copy()
    few[:350, 4] = np.nan  # 50 usable samples left
    collinear = m.copy()
    collinear[:, 2] = 0.5 * (m[:, 0] + m[:, 1])
    nan_col = m.copy()
    nan_col[:, 5] = np.nan
    cases = {
        "few.trc": (_with_markers(trial, few), "only 50 usable samples"),
        "collinear.trc": (_with_markers(trial, collinear), "collinear"),
        "nancol.trc": (_with_markers(trial, nan_col), "no sample has all six markers"),
    }
    for name, (tr, _) in cases.items():
        write_trial(tmp_path / name, tr)
    (tmp_path / "garbage.trc").write_bytes(b"\x00\x01 this is not a trc file \xff" * 10)
    cases["garbage.trc"] = (None, "")
    return {k: v[1] for k, v in cases.items()}


@pytest.mark.parametrize("case", ["few.trc", "collinear.trc", "nancol.trc", "garbage.trc",
                                  "missing.trc", "label"])
def test_bad_input_one_line_error_exit_2(clean_trial, tmp_path, case):
    expected = _bad_files(clean_trial, tmp_path)
    out = tmp_path / "model.json"
    mapping = _labels_map(clean_trial)
    if case == "label":
        good = tmp_path / "good.trc"
        write_trial(good, clean_trial)
        target, mapping, needle = good, mapping.replace(clean_trial.labels[4], "NOPE"), "NOPE"
    elif case == "missing.trc":
        target, needle = tmp_path / "missing.trc", "does not exist"
    else:
        target, needle = tmp_path / case, expected[case]
    r = run("fit", target, "--map", mapping, "--restarts", "1", "-o", out)
    assert r.returncode == 2
    err = r.stderr.strip()
    assert "Traceback" not in r.stderr
    assert len(err.splitlines()) == 1, err
    assert str(target) in err and needle in err
    assert not out.exists()
    assert not list(tmp_path.glob(".model.json*"))


@pytest.mark.parametrize(("args", "named"), [
    (["--sigma-ps-deg", "0"], "--sigma-ps-deg"),
    (["--sigma-d-mm", "-1"], "--sigma-d-mm"),
    (["--static-speed-mm-s", "0"], "--static-speed-mm-s"),
    (["--fe-reference", "1,2"], "--fe-reference"),
    (["--constant-aa", "0,0,0"], "--constant-aa"),
    (["--restarts", "0"], "--restarts"),
    (["--search", "newton"], "--search"),
    (["--map", "H9=X"], None),
])
def test_bad_option_exits_2_naming_the_option(phantom_dir, tmp_path, args, named):
    out, truth = phantom_dir
    trial = out / truth["hands"][0]["trials"][0]
    r = run("fit", trial, *args, "-o", tmp_path / "m.json")
    assert r.returncode == 2, args
    assert "Traceback" not in r.stderr
    if named is None:  # not an option's value but the map's content: the message names it
        assert "H9" in r.stderr, r.stderr
    else:
        assert re.search(rf"Invalid value for '?{named}'?:", r.stderr), r.stderr
    assert not (tmp_path / "m.json").exists()


def test_bad_simulate_option_names_it(tmp_path):
    r = run("simulate", tmp_path / "out", "--noise-mm", "-1")
    assert r.returncode == 2
    assert re.search(r"Invalid value for '?--noise-mm'?:", r.stderr), r.stderr
    assert not (tmp_path / "out").exists()


def test_bad_model_file(phantom_dir, tmp_path):
    out, truth = phantom_dir
    bad = tmp_path / "model.json"
    bad.write_text('{"schema": "something/else"}')
    r = run("angles", bad, out / truth["hands"][0]["trials"][0], "-o", tmp_path / "a.csv")
    assert r.returncode == 2
    assert "not a cmcfit model file" in r.stderr and str(bad) in r.stderr
    assert not (tmp_path / "a.csv").exists()


@pytest.mark.slow
def test_input_files_are_not_modified(phantom_dir, tmp_path):
    out, truth = phantom_dir
    hand = truth["hands"][0]
    before = {t: (out / t).read_bytes() for t in hand["trials"]}
    r = run("fit", *(out / t for t in hand["trials"]), "--map", out / "protocol_right.toml",
            "--restarts", "1", "-o", tmp_path / "m.json")
    assert r.returncode == 0, r.stderr
    assert before == {t: (out / t).read_bytes() for t in hand["trials"]}
