"""Each export in its format's own real loader: OpenSim, MuJoCo, yourdfpy.

The coordinates are set to the fitted angles of a phantom trial at 50 samples (as `cmcfit angles`
reports them) and the markers must land where cmcfit's own forward kinematics puts them, to
1e-6 mm; OpenSim also reads the `.mot` file of `cmcfit angles --format mot` and replays it. The
left hand is exported un-mirrored: its markers match the recorded (never mirrored) ones.
"""

from __future__ import annotations

import numpy as np
import pytest
from exportkit import fit_hands

from cmcfit.cli import main
from cmcfit.export import COORDINATES, chain_from_file, export_model

TOL_MM = 1e-6
THUMB = ("T1", "T2", "T3")
HAND = ("H1", "H2", "H3")

@pytest.fixture(scope="module")
def osim():
    """OpenSim, without the opensim.log it would otherwise write into the working directory."""
    module = pytest.importorskip("opensim",
                                 reason="opensim (pip install opensim) is not installed")
    module.Logger.removeFileSink()
    return module


@pytest.fixture(scope="module")
def hands(phantom_dir, tmp_path_factory):
    return fit_hands(phantom_dir, tmp_path_factory.mktemp("export_loaders"))


def _check_unmirrored(hand, thumb_mm):
    """The exported hand against the recorded markers: right within the fit's error; a left hand
    exported mirrored would be tens of mm off."""
    measured = hand.measured_mm()
    rms = np.sqrt(np.mean(np.sum((thumb_mm - measured[:, 3:]) ** 2, axis=-1)))
    assert rms < 4.0
    if hand.model.mirrored:
        mirrored = hand.model.thumb_markers_in_hand(hand.theta)
        assert np.sqrt(np.mean(np.sum((mirrored - measured[:, 3:]) ** 2, axis=-1))) > 5 * rms


def _osim_markers(model, state, names):
    ms = model.getMarkerSet()
    return np.array([[ms.get(n).getLocationInGround(state).get(j) for j in range(3)]
                     for n in names]) * 1000.0


@pytest.mark.parametrize("side", ["right", "left"])
def test_opensim_model_and_mot_replay(osim, hands, side, tmp_path):
    hand = hands[side]
    (path,) = export_model(hand.model_path, "osim", tmp_path / "hand.osim")
    model = osim.Model(str(path))
    state = model.initSystem()
    coords = model.getCoordinateSet()
    assert [coords.get(i).getName() for i in range(coords.getSize())] == list(COORDINATES)
    chain = chain_from_file(hand.model_path)
    for i, name in enumerate(COORDINATES):
        c = coords.get(name)
        assert (c.getRangeMin(), c.getRangeMax()) == pytest.approx(tuple(chain.ranges[i]))
        assert not c.getDefaultClamped()
    got = []
    for theta in hand.theta:
        for name, value in zip(COORDINATES, theta):
            coords.get(name).setValue(state, float(value), False)
        model.realizePosition(state)
        got.append(_osim_markers(model, state, HAND + THUMB))
    got = np.array(got)
    assert np.max(np.abs(got[:, 3:] - hand.thumb_markers_mm())) < TOL_MM
    assert np.max(np.abs(got[:, :3] - hand.hand_markers_mm())) < TOL_MM
    _check_unmirrored(hand, got[:, 3:])

    # the .mot of `cmcfit angles --format mot`, read and replayed by OpenSim
    mot = tmp_path / "angles.mot"
    main(["angles", str(hand.model_path), str(hand.trial), "--map", str(hand.protocol),
          "--format", "mot", "-o", str(mot)])
    storage = osim.Storage(str(mot))
    assert storage.isInDegrees()
    model.getSimbodyEngine().convertDegreesToRadians(storage)
    labels = [storage.getColumnLabels().get(i) for i in range(storage.getColumnLabels().getSize())]
    assert labels == ["time", *COORDINATES]
    from cmcfit.api import angles

    ja = angles(hand.model, hand.trial, marker_map=hand.protocol)
    usable = np.isfinite(ja.theta[:, 0])
    assert storage.getSize() == int(usable.sum())
    replayed, theta_back = [], []
    for k in range(storage.getSize()):
        row = storage.getStateVector(k).getData()
        q = [row.get(j) for j in range(3)]
        theta_back.append(q)
        for name, value in zip(COORDINATES, q):
            coords.get(name).setValue(state, value, False)
        model.realizePosition(state)
        replayed.append(_osim_markers(model, state, THUMB))
    theta_back = np.array(theta_back)
    assert np.max(np.abs(theta_back - ja.theta[usable])) < 1e-12
    expected = hand.thumb_markers_mm(ja.theta[usable])
    assert np.max(np.abs(np.array(replayed) - expected)) < TOL_MM


@pytest.mark.parametrize("side", ["right", "left"])
def test_mujoco_model(hands, side, tmp_path):
    mujoco = pytest.importorskip("mujoco", reason="mujoco (pip install mujoco) is not installed")
    hand = hands[side]
    (path,) = export_model(hand.model_path, "mjcf", tmp_path / "hand.xml")
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    assert [model.joint(i).name for i in range(model.njnt)] == list(COORDINATES)
    chain = chain_from_file(hand.model_path)
    for i, name in enumerate(COORDINATES):
        assert model.joint(name).range == pytest.approx(chain.ranges[i])
    assert np.all(model.body_mass[1:] > 0)  # moving bodies need a mass
    # the default pose qpos0 is the neutral pose, and qpos is θ itself (the PS hinge's ref)
    assert model.qpos0 == pytest.approx(chain.neutral)
    got = []
    for theta in hand.theta:
        for name, value in zip(COORDINATES, theta):
            data.qpos[model.joint(name).qposadr[0]] = value
        mujoco.mj_kinematics(model, data)
        got.append([data.site(n).xpos * 1000.0 for n in HAND + THUMB])
    got = np.array(got)
    assert np.max(np.abs(got[:, 3:] - hand.thumb_markers_mm())) < TOL_MM
    assert np.max(np.abs(got[:, :3] - hand.hand_markers_mm())) < TOL_MM
    # the metacarpal body is the thumb TCS, a proper rotation for the left hand too
    R = data.body("thumb_metacarpal").xmat.reshape(3, 3)
    assert np.linalg.det(R) == pytest.approx(1.0)
    _check_unmirrored(hand, got[:, 3:])


@pytest.mark.parametrize("side", ["right", "left"])
def test_urdf_model(hands, side, tmp_path):
    yourdfpy = pytest.importorskip("yourdfpy",
                                   reason="yourdfpy (pip install yourdfpy) is not installed")
    hand = hands[side]
    (path,) = export_model(hand.model_path, "urdf", tmp_path / "hand.urdf")
    robot = yourdfpy.URDF.load(str(path), load_meshes=False)
    assert robot.validate()
    assert robot.base_link == "hand"
    assert list(robot.actuated_joint_names) == list(COORDINATES)
    chain = chain_from_file(hand.model_path)
    for i, name in enumerate(COORDINATES):
        limit = robot.joint_map[name].limit
        assert (limit.lower, limit.upper) == pytest.approx(tuple(chain.ranges[i]))
    got = []
    for theta in hand.theta:
        robot.update_cfg(dict(zip(COORDINATES, theta)))
        got.append([robot.get_transform(n, "hand")[:3, 3] * 1000.0 for n in HAND + THUMB])
    got = np.array(got)
    assert np.max(np.abs(got[:, 3:] - hand.thumb_markers_mm())) < TOL_MM
    assert np.max(np.abs(got[:, :3] - hand.hand_markers_mm())) < TOL_MM
    _check_unmirrored(hand, got[:, 3:])
