"""`cmcfit check` (cmcfit.check, docs/protocol.md): what a recording can identify before a fit."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cmcfit.check import chain_straight_share, check_trials
from cmcfit.errors import InputError

HD = Path(__file__).parent / "data" / "heidelberg"
HMAP = "preset:qualisys-heidelberg"
TRIALS = sorted(HD.glob("Thumb_*.csv"))


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "cmcfit", *map(str, args)], capture_output=True,
                          text=True, check=False, timeout=600)


def _phantom(phantom_dir):
    out, truth = phantom_dir
    hand = next(h for h in truth["hands"] if h["side"] == "right")
    return [out / t for t in hand["trials"]], out / "protocol_right.toml"


def test_a_phantom_circumduction_identifies_fe_and_aa(phantom_dir):
    trials, protocol = _phantom(phantom_dir)
    r = _cli("check", *trials, "--map", protocol, "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["identifies"] == {"fe": True, "aa": True, "ps": True}
    assert d["marker_set"] == {"ok": True, "reasons": []}
    assert not d["movement"]["single_plane"] and len(d["trials"]) == 2
    assert d["next_step"].startswith("fit them (cmcfit fit")


@pytest.mark.parametrize("trial", TRIALS, ids=[t.stem for t in TRIALS])
def test_single_plane_trials_with_an_ip_marker_identify_nothing(trial):
    d = check_trials([trial], marker_map=HMAP)
    assert d["identifies"] == {"fe": False, "aa": False, "ps": False}
    codes = {r["code"] for r in d["marker_set"]["reasons"]}
    assert not d["marker_set"]["ok"] and "non_rigid_segment" in codes
    assert d["movement"]["single_plane"]
    assert d["next_step"].startswith("record again") and "thumb metacarpal" in d["next_step"]


def test_the_terminal_lines_end_with_one_next_step():
    r = _cli("check", TRIALS[0], "--map", HMAP)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert "identifies FE no, AA no, PS no" in lines[0]
    assert lines[-1].startswith("next step: record again")
    assert sum(ln.startswith("next step:") for ln in lines) == 1


def test_the_chain_straightness():
    line = np.array([[[0, 0, 0], [40, 0, 0], [70, 5, 0]]], dtype=float)
    triangle = np.array([[[0, 0, 0], [40, 5, 0], [38, -10, 0]]], dtype=float)
    assert chain_straight_share(line) == 1.0 and chain_straight_share(triangle) == 0.0
    assert np.isnan(chain_straight_share(np.full((2, 3, 3), np.nan)))


def test_errors_are_one_line_naming_the_file(tmp_path):
    r = _cli("check", TRIALS[0])  # the identity map: the file has no H1
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert TRIALS[0].name in r.stderr and "Traceback" not in r.stderr
    bad = tmp_path / "q.toml"
    bad.write_text("[quality]\nnot_a_threshold = 1\n")
    r = _cli("check", TRIALS[0], "--map", HMAP, "--quality-thresholds", bad)
    assert r.returncode == 2 and "q.toml" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = _cli("check", tmp_path / "missing.csv", "--map", HMAP)
    assert r.returncode == 2 and "missing.csv" in r.stderr
    with pytest.raises(InputError, match="H1"):
        check_trials([TRIALS[0]])


def test_thresholds_change_what_is_identified(tmp_path):
    loose = tmp_path / "q.toml"
    loose.write_text("[quality]\nmin_samples = 100000\n")
    r = _cli("check", TRIALS[0], "--map", HMAP, "--quality-thresholds", loose, "--json")
    d = json.loads(r.stdout)
    assert not d["samples"]["enough"] and "100000 samples" in d["next_step"]
