"""The export chain, the writers and the commands, without the loaders (test_export_loaders.py
loads the files in OpenSim, MuJoCo and yourdfpy)."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from exportkit import F, fit_hands

from cmcfit.cli import main
from cmcfit.errors import InputError
from cmcfit.export import (
    COORDINATES,
    chain_from_dict,
    chain_from_file,
    export_model,
    mot_text,
    write_mot,
)
from cmcfit.model import JointModel


@pytest.fixture(scope="module")
def hands(phantom_dir, tmp_path_factory):
    return fit_hands(phantom_dir, tmp_path_factory.mktemp("export"))


@pytest.mark.parametrize("side", ["right", "left"])
def test_chain_is_the_fitted_model(hands, side):
    hand = hands[side]
    chain = chain_from_file(hand.model_path)
    pos = chain.marker_positions(hand.theta) * 1000.0
    assert np.max(np.abs(pos[:, 3:] - hand.thumb_markers_mm())) < 1e-9
    assert np.max(np.abs(pos[:, :3] - hand.hand_markers_mm())) < 1e-9
    # every frame of the chain is a proper rotation, for the left hand too
    for A in chain.body_poses(hand.theta).values():
        assert np.allclose(np.linalg.det(A[:, :3, :3]), 1.0)
    assert chain.ps_offset_m == pytest.approx(hand.model.dh_d_mm / 1000.0)
    data = json.loads(hand.model_path.read_text())
    assert np.rad2deg(chain.ranges) == pytest.approx(
        np.array([data["angle_range_deg"][k] for k in ("fe", "ps", "aa")]))
    assert np.rad2deg(chain.neutral[1]) == pytest.approx(data["skew_deg"])


def test_left_hand_is_exported_unmirrored(hands):
    """A mirror is not a rotation: axes (pseudovectors) change sense, offsets (vectors) do not."""
    hand = hands["left"]
    m = hand.model
    chain = chain_from_file(hand.model_path)
    assert chain.side == "left" and chain.mirrored_fit and chain.ps_sign == -1.0
    assert chain.fe_frame[:3, 2] == pytest.approx(-F * m.fe_axis)  # FE axis, hand TCS
    assert chain.thumb_in_aa[2, :3] == pytest.approx(-F * m.aa_axis)  # AA axis, thumb TCS
    assert chain.fe_frame[:3, 3] == pytest.approx(F * m.p_h / 1000.0)
    assert chain.thumb_markers == pytest.approx(F * m.thumb_markers_mm / 1000.0)
    # the exported left hand reproduces the recorded markers (never mirrored) within the fit's
    # error, and the model's own (mirrored) frame does not
    measured = hand.measured_mm()[:, 3:]
    got = chain.marker_positions(hand.theta)[:, 3:] * 1000.0
    rms = np.sqrt(np.mean(np.sum((got - measured) ** 2, axis=-1)))
    wrong = m.thumb_markers_in_hand(hand.theta)
    assert rms < 4.0
    assert np.sqrt(np.mean(np.sum((wrong - measured) ** 2, axis=-1))) > 5 * rms
    # the same right hand seen un-mirrored: the chain of the right model has ps_sign +1
    assert chain_from_file(hands["right"].model_path).ps_sign == 1.0


def test_model_file_marker_keys_round_trip(hands):
    data = json.loads(hands["right"].model_path.read_text())
    assert set(data["hand_markers_mm"]) == {"H1", "H2", "H3"}
    assert set(data["thumb_markers_mm"]) == {"T1", "T2", "T3"}
    assert data["thumb_markers_mm"]["T1"] == [0.0, 0.0, 0.0]
    assert data["hand_markers_mm"]["H1"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    # H2 lies on the hand TCS x axis, at the mean H1-H2 distance of the fitted samples
    assert data["hand_markers_mm"]["H2"][1:] == pytest.approx([0.0, 0.0], abs=1e-9)
    assert data["hand_markers_mm"]["H2"][0] > 20
    m = JointModel.from_dict(data)
    assert m.to_dict()["thumb_markers_mm"] == data["thumb_markers_mm"]
    # the mean recorded positions (here of 50 samples of one repetition, not all fitted samples)
    hand = hands["right"]
    assert hand.measured_mm()[:, :3].mean(axis=0) == pytest.approx(m.hand_markers_mm, abs=0.3)


def test_model_file_errors(hands):
    data = json.loads(hands["right"].model_path.read_text())
    old = {k: v for k, v in data.items() if k != "thumb_markers_mm"}
    with pytest.raises(InputError, match=r"m\.json: model file lacks `thumb_markers_mm`"):
        chain_from_dict(old, source="m.json")
    old = {k: v for k, v in data.items() if k != "angle_range_deg"}
    with pytest.raises(InputError, match="lacks `angle_range_deg`"):
        chain_from_dict(old, source="m.json")
    bad = {**data, "hand_markers_mm": {"H1": [0, 0, 0], "H2": [1, 0, 0]}}
    with pytest.raises(InputError, match="malformed `hand_markers_mm`"):
        JointModel.from_dict(bad, source="m.json")
    bad = {**data, "angle_range_deg": {"fe": [1, 0], "ps": [0, 1], "aa": [0, 1]}}
    with pytest.raises(InputError, match=r"\[min, max\]"):
        chain_from_dict(bad, source="m.json")


@pytest.mark.parametrize("side", ["right", "left"])
def test_files_say_what_they_hold(hands, side, tmp_path):
    hand = hands[side]
    paths = export_model(hand.model_path, "all", tmp_path / "out")
    assert [p.name for p in paths] == [f"S01_{side}.osim", f"S01_{side}.mjcf.xml",
                                       f"S01_{side}.urdf"]
    for p in paths:
        text = p.read_text()
        ET.fromstring(text.split("-->", 1)[1])  # well-formed XML after the comment
        head = text.split("-->", 1)[0]
        assert "Units: metres" in head
        assert "cmc_flexion = θ1, cmc_pronation = θ2, cmc_abduction = θ3" in head
        assert ("exported as a left hand (un-mirrored" in head) == (side == "left")
        for name in (*COORDINATES, "H1", "H2", "H3", "T1", "T2", "T3"):
            assert f'name="{name}"' in text
    osim = ET.fromstring(paths[0].read_text().split("-->", 1)[1])
    assert osim.find("Model/length_units").text == "meters"
    assert [j.tag for j in osim.find("Model/JointSet/objects")] == ["WeldJoint", "PinJoint",
                                                                    "CustomJoint"]
    mjcf = ET.fromstring(paths[1].read_text().split("-->", 1)[1])
    ps = mjcf.find(".//joint[@name='cmc_pronation']")
    assert float(ps.get("ref")) == pytest.approx(chain_from_file(hand.model_path).neutral[1])
    assert ps.get("axis") == ("0 1.0 0" if side == "right" else "0 -1.0 0")


def test_mot_text():
    theta = np.deg2rad([[10.0, 90.0, -5.0], [np.nan, np.nan, np.nan], [11.0, 90.5, -4.0]])
    lines = mot_text(np.array([0.0, 0.01, 0.02]), theta, name="trial").splitlines()
    assert lines[:8] == ["trial", "version=1", "nRows=2", "nColumns=4", "inDegrees=yes",
                         "cmcfit_samples_left_out=1", "endheader",
                         "time\tcmc_flexion\tcmc_pronation\tcmc_abduction"]
    rows = np.array([[float(x) for x in line.split("\t")] for line in lines[8:]])
    assert rows == pytest.approx(np.array([[0.0, 10.0, 90.0, -5.0], [0.02, 11.0, 90.5, -4.0]]))
    with pytest.raises(InputError, match=r"t\.trc: no sample has all six markers"):
        mot_text(np.zeros(2), np.full((2, 3), np.nan), source="t.trc")


def test_write_mot_leaves_nothing_on_error(tmp_path):
    with pytest.raises(InputError):
        write_mot(tmp_path / "a.mot", np.zeros(1), np.full((1, 3), np.nan))
    assert not list(tmp_path.iterdir())


def _fails(args, capsys, *, match, usage=False):
    """Exit code 2, no traceback, the message; one line unless it is click's usage error."""
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and match in err
    assert usage or len(err.strip().splitlines()) == 1


def test_export_command(hands, tmp_path, capsys):
    model = hands["left"].model_path
    main(["export", str(model), "--format", "urdf", "-o", str(tmp_path / "l.urdf")])
    assert "wrote" in capsys.readouterr().out and (tmp_path / "l.urdf").is_file()
    main(["export", str(model), "--format", "all", "-o", str(tmp_path / "new" / "dir")])
    assert len(list((tmp_path / "new" / "dir").iterdir())) == 3
    capsys.readouterr()  # what it printed (with the verdict line of a model that is not ok)
    _fails(["export", model, "--format", "osim", "-o", tmp_path], capsys, match="is a folder")
    _fails(["export", model, "--format", "all", "-o", tmp_path / "l.urdf"], capsys,
           match="is a file")
    _fails(["export", model, "--format", "sdf", "-o", tmp_path / "x"], capsys,
           match="Invalid value for '--format'",
           usage=True)
    old = json.loads(model.read_text())
    del old["hand_markers_mm"]
    (tmp_path / "old.json").write_text(json.dumps(old))
    _fails(["export", tmp_path / "old.json", "--format", "all", "-o", tmp_path / "o"], capsys,
           match="old.json: model file lacks `hand_markers_mm`")
    assert not (tmp_path / "o").exists()


def test_angles_format(hands, tmp_path, capsys):
    hand = hands["right"]
    base = ["angles", str(hand.model_path), str(hand.trial), "--map", str(hand.protocol)]
    main([*base, "-o", str(tmp_path / "a.mot")])  # the suffix picks mot
    assert (tmp_path / "a.mot").read_text().splitlines()[1] == "version=1"
    main([*base, "--format", "csv", "-o", str(tmp_path / "b.mot")])
    assert (tmp_path / "b.mot").read_text().startswith("time_s,fe_deg,ps_deg,aa_deg")
    main([*base, "-o", str(tmp_path / "c.csv")])
    assert (tmp_path / "c.csv").read_text().startswith("time_s,fe_deg")
    capsys.readouterr()
    _fails([*base, "--format", "trc", "-o", tmp_path / "d"], capsys,
           match="Invalid value for '--format'",
           usage=True)
