"""The phantom against its own truth: kinematics, least squares and file round trip together."""

from __future__ import annotations

import numpy as np
import pytest

import cmcfit
from cmcfit.fitting.costs import anatomy_cost, evaluate
from cmcfit.fitting.locate import residuals
from cmcfit.fitting.motion import relative_motion
from cmcfit.io import read_trial, write_trial
from cmcfit.joint import mode_5deg, wrap_angle
from cmcfit.simulate import (
    PhantomOptions,
    marker_map_for,
    nominal_hand,
    random_hand,
    simulate_repetition,
)


@pytest.mark.parametrize("side", ["right", "left"])
def test_noiseless_phantom_through_trc_is_exact(tmp_path, side):
    rng = np.random.default_rng(11)
    hand = random_hand(rng)
    trial, theta = simulate_repetition(hand, rng, PhantomOptions.noiseless(n_samples=1500),
                                       side=side)
    path = tmp_path / "noiseless.trc"
    write_trial(path, trial)
    back = read_trial(path)
    mm = cmcfit.MarkerMap(labels=marker_map_for(side))
    motion = relative_motion(mm.apply(back), mirror=(side == "left"), source=str(path))
    assert motion.n == 1500

    # the true axes reproduce the markers (location least squares, explicit residuals)
    ev = evaluate(motion, hand.model.fe_axis, hand.model.aa_axis)
    res = residuals(motion, ev.R_h, ev.theta[:, 0], ev.loc)
    assert np.sqrt(np.mean(np.sum(res**2, axis=-1))) < 1e-5
    assert ev.loc.d_physical == pytest.approx(hand.model.d_mm, abs=1e-5)

    # the true model itself reproduces the thumb markers
    R, p = hand.model.thumb_pose(theta)
    pred = hand.thumb_in_hand(theta)
    assert np.max(np.abs(pred - motion.p)) < 1e-5
    assert np.max(np.abs(R - motion.R)) < 1e-6  # TRC stores 6 decimals of mm
    assert np.max(np.abs(p - motion.p[:, 0])) < 1e-5

    # the true model's angles equal the simulated ones, and the canonical ones after the shift
    assert np.max(np.abs(hand.model.angles(motion) - theta)) < 1e-6
    for j in (0, 2):
        diff = wrap_angle(ev.theta[:, j] - theta[:, j])
        assert np.max(np.abs(diff - diff[0])) < 1e-6
        assert abs(mode_5deg(ev.theta[:, j])) <= np.deg2rad(2.5) + 1e-12
    assert np.max(np.abs(ev.theta[:, 1] - theta[:, 1])) < 1e-6


def test_phantom_is_plausible():
    """The nominal hand and its movement look like the paper's cohort."""
    hand = nominal_hand()
    rng = np.random.default_rng(3)
    trial, theta = simulate_repetition(hand, rng, PhantomOptions())
    rom = np.rad2deg(np.ptp(theta, axis=0))
    assert 60 < rom[0] < 100  # FE
    assert 30 < rom[2] < 60  # AA
    assert 3 < rom[1] < 25  # PS varies a little
    assert np.rad2deg(theta[:, 1].mean()) == pytest.approx(87, abs=3)
    # gaps exist, and the extra markers are there
    assert 0 < np.mean((~np.isfinite(trial.markers[:, :6])).any(axis=(1, 2))) < 0.1
    assert len(trial.labels) == 8


@pytest.mark.slow
def test_fit_reaches_cost_of_true_axes_on_every_repetition(phantom_dir):
    out, truth = phantom_dir
    for hand in truth["hands"]:
        side = hand["side"]
        result = cmcfit.fit_hand([out / t for t in hand["trials"]], marker_map=out /
                            f"protocol_{side}.toml", seed=1, method="anatomy")
        assert result.model.side == side
        assert result.model.mirrored == (side == "left")
        for rep, name in zip(result.repetitions, hand["trials"]):
            motion = cmcfit.prepare(out / name, marker_map=out / f"protocol_{side}.toml").motion
            true_cost = anatomy_cost(motion, np.array(hand["fe_axis"]), np.array(hand["aa_axis"]))
            assert rep.search_cost <= true_cost + 1e-9
        # the axes are near the truth (noisy phantom: loose bounds)
        fe = abs(np.dot(result.model.fe_axis, hand["fe_axis"]))
        assert np.degrees(np.arccos(min(fe, 1.0))) < 15


def test_truth_file_has_model_schema(phantom_dir):
    out, truth = phantom_dir
    for hand in truth["hands"]:
        model = cmcfit.JointModel.from_dict(hand, source="truth.json")
        assert np.allclose(model.fe_axis, hand["fe_axis"])
        assert hand["d_mm"] > 0
        assert set(hand["rom_deg"]) == {"fe", "aa", "ps"}
        for name in hand["trials"]:
            assert (out / name).is_file()


def test_a_cohort_simulated_on_a_pool_is_the_same(tmp_path):
    """The hands simulated as parallel jobs (the demo's pool) give the same files, byte for
    byte, as one after the other."""
    from cmcfit.executors import open_executor
    from cmcfit.simulate import simulate_cohort

    opts = PhantomOptions(n_samples=300)
    here = simulate_cohort(tmp_path / "here", n_subjects=2, options=opts, seed=5)
    with open_executor(2) as pool:
        there = simulate_cohort(tmp_path / "pool", n_subjects=2, options=opts, seed=5,
                                executor=pool)
    assert here == there
    files = sorted(p.name for p in (tmp_path / "here").iterdir())
    assert len(files) == 4 * 2 + 2 + 2  # trials, protocols, truth.json, study.toml
    assert files == sorted(p.name for p in (tmp_path / "pool").iterdir())
    for name in files:
        assert (tmp_path / "here" / name).read_bytes() == (tmp_path / "pool" / name
                                                           ).read_bytes(), name
