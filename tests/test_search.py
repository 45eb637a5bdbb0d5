"""Tests of the axis search in cmcfit.fitting.fit: it reaches the true axes' cost on phantom data, its tilt
parametrisation round-trips, its diagnostics count what they say, and bad arguments are refused."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from cmcfit import simulate
from cmcfit.fitting.costs import anatomy_cost
from cmcfit.fitting.fit import fit_hand
from cmcfit.fitting.motion import relative_motion
from cmcfit.fitting.search import (
    AGREE_TOL,
    SearchOptions,
    axis_to_tilt,
    into_hemisphere,
    search_axes,
    tilt_to_axis,
)
from cmcfit.joint import rotation_with_z
from cmcfit.presets import DEFAULT

N_REPS = 3
# the default search, and the published one asked for by name
SEARCH_KWARGS = [pytest.param({}, id="default"), pytest.param({"kind": "paper"}, id="paper")]


@cache
def _phantom():
    """A random hand and three noisy repetitions of its calibration movement."""
    rng = np.random.default_rng(42)
    hand = simulate.random_hand(rng)
    opt = simulate.PhantomOptions(n_samples=1500)
    motions = tuple(
        relative_motion(simulate.simulate_repetition(hand, rng, opt)[0].markers[:, :6],
                        source=f"rep{i + 1}")
        for i in range(N_REPS)
    )
    return hand, motions


@cache
def _search(i: int, kwargs: tuple):
    return search_axes(_phantom()[1][i], seed=i, options=SearchOptions(**dict(kwargs)))


def _ref_frames():
    return rotation_with_z(DEFAULT.fe_hand), rotation_with_z(DEFAULT.aa_thumb)


@pytest.mark.parametrize("kwargs", SEARCH_KWARGS)
@pytest.mark.parametrize("i", range(N_REPS))
def test_search_reaches_the_cost_of_the_true_axes(i, kwargs):
    hand, motions = _phantom()
    motion = motions[i]
    result = _search(i, tuple(kwargs.items()))
    truth = anatomy_cost(motion, hand.model.fe_axis, hand.model.aa_axis)
    assert np.isfinite(truth)
    assert result.cost <= truth
    # the reported axes are unit vectors and give the reported cost
    assert np.linalg.norm(result.zh) == pytest.approx(1.0, abs=1e-12)
    assert np.linalg.norm(result.zt) == pytest.approx(1.0, abs=1e-12)
    assert anatomy_cost(motion, result.zh, result.zt) == pytest.approx(result.cost, rel=1e-9)
    # and they are near the true lines: the FE axis closely, the AA axis (which the cost pins
    # down less well on noisy data, cf. the published 22° mean AA deviation) loosely
    assert abs(result.zh @ hand.model.fe_axis) > np.cos(np.deg2rad(15))
    assert abs(result.zt @ hand.model.aa_axis) > np.cos(np.deg2rad(40))


@pytest.mark.parametrize("kwargs", SEARCH_KWARGS)
def test_n_agree_counts_restarts_within_tolerance_of_best(kwargs):
    R_ref_h, R_ref_t = _ref_frames()
    for i in range(N_REPS):
        result = _search(i, tuple(kwargs.items()))
        costs = np.array([r.cost for r in result.restarts])
        assert result.cost == costs.min()
        assert result.n_agree == int(np.sum(costs <= result.cost + AGREE_TOL))
        assert 1 <= result.n_agree <= len(result.restarts)
        best = result.restarts[int(np.argmin(costs))]
        # the answer is the best restart's line, as the vector in the reference's hemisphere
        np.testing.assert_array_equal(result.zh, into_hemisphere(
            tilt_to_axis(best.tilt[:2], R_ref_h), R_ref_h[:, 2]))
        np.testing.assert_array_equal(result.zt, into_hemisphere(
            tilt_to_axis(best.tilt[2:], R_ref_t), R_ref_t[:, 2]))
        assert result.zh @ R_ref_h[:, 2] >= 0 and result.zt @ R_ref_t[:, 2] >= 0
        # each restart's cost is the anatomy cost where it stopped
        for r in result.restarts:
            c = anatomy_cost(_phantom()[1][i], tilt_to_axis(r.tilt[:2], R_ref_h),
                             tilt_to_axis(r.tilt[2:], R_ref_t))
            assert r.cost == pytest.approx(c, rel=1e-9)
        assert result.n_evals >= sum(1 for _ in result.restarts)
        assert result.seed == i


def test_paper_search_uses_the_requested_restarts_from_one_hemisphere():
    result = _search(0, (("kind", "paper"),))
    assert len(result.restarts) == 10
    for r in result.restarts:
        # both starting tilts inside the disc of radius π/2
        assert np.hypot(*r.start[:2]) <= np.pi / 2
        assert np.hypot(*r.start[2:]) <= np.pi / 2
        assert r.n_evals <= 800


def test_same_seed_same_search_bit_for_bit():
    motion = _phantom()[1][0]
    a = search_axes(motion, options=SearchOptions(kind="paper", restarts=3), seed=9)
    b = search_axes(motion, options=SearchOptions(kind="paper", restarts=3), seed=9)
    np.testing.assert_array_equal(a.zh, b.zh)
    np.testing.assert_array_equal(a.zt, b.zt)
    assert a.cost == b.cost
    assert [r.to_dict() for r in a.restarts] == [r.to_dict() for r in b.restarts]


# --------------------------------------------------------------------------- tilt parametrisation

quaternion = st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 4).filter(
    lambda q: np.linalg.norm(q) > 0.1
)


def _rotation(q) -> np.ndarray:
    """Rotation matrix of a (w, x, y, z) quaternion (normalised by scipy)."""
    w, x, y, z = q
    return Rotation.from_quat([x, y, z, w]).as_matrix()


tilts = st.tuples(st.floats(0, np.pi - 1e-3), st.floats(-np.pi, np.pi)).map(
    lambda t: np.array([t[0] * np.cos(t[1]), t[0] * np.sin(t[1])])
)


@settings(max_examples=200, database=None)
@given(tilts, quaternion)
def test_tilt_to_axis_then_back_is_identity(tilt, q):
    R_ref = _rotation(q)
    axis = tilt_to_axis(tilt, R_ref)
    assert np.linalg.norm(axis) == pytest.approx(1.0, abs=1e-12)
    # the tilt length is the angle from the reference direction
    assert axis @ R_ref[:, 2] == pytest.approx(np.cos(np.hypot(*tilt)), abs=1e-12)
    back = axis_to_tilt(axis, R_ref)
    np.testing.assert_allclose(back, tilt, atol=1e-10)
    np.testing.assert_allclose(tilt_to_axis(back, R_ref), axis, atol=1e-12)
    if np.hypot(*tilt) > 1e-3:  # away from the pole the round trip is exact to rounding
        np.testing.assert_allclose(back, tilt, atol=1e-10)


@settings(max_examples=200, database=None)
@given(st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 3).filter(
    lambda v: np.linalg.norm(v) > 1e-3), quaternion)
def test_axis_to_tilt_then_back_is_identity(v, q):
    R_ref = _rotation(q)
    axis = np.asarray(v) / np.linalg.norm(v)
    tilt = axis_to_tilt(np.asarray(v), R_ref)  # any length is accepted
    assert np.hypot(*tilt) <= np.pi + 1e-12
    np.testing.assert_allclose(tilt_to_axis(tilt, R_ref), axis, atol=1e-12)


def test_axis_to_tilt_is_accurate_next_to_the_reference():
    a = 3e-9
    axis = np.array([np.sin(a), 0.0, np.cos(a)])
    np.testing.assert_allclose(axis_to_tilt(axis, np.eye(3)), [0.0, a], rtol=1e-6, atol=1e-15)


def test_tilt_special_values():
    R = np.eye(3)
    np.testing.assert_allclose(tilt_to_axis(np.zeros(2), R), [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(axis_to_tilt(np.array([0, 0, 1.0]), R), [0, 0], atol=1e-15)
    np.testing.assert_allclose(tilt_to_axis(np.array([0, np.pi / 2]), R), [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(tilt_to_axis(np.array([np.pi / 2, 0]), R), [0, -1, 0],
                               atol=1e-15)
    # the antipode has tilt length π
    assert np.hypot(*axis_to_tilt(np.array([0, 0, -1.0]), R)) == pytest.approx(np.pi)


# --------------------------------------------------------------------------- errors

def test_search_options_refuse_zero_restarts():
    with pytest.raises(ValueError, match=r"Expected `restarts` >= 1, got 0"):
        SearchOptions(restarts=0)
    with pytest.raises(ValueError, match=r"Expected `restarts` >= 1, got -2"):
        SearchOptions(kind="paper", restarts=-2)


def test_search_axes_refuses_unknown_method():
    motion = _phantom()[1][0]
    with pytest.raises(ValueError, match=r"Expected `method` in \(.*'anatomy'.*\), got 'nope'"):
        search_axes(motion, method="nope")


def test_search_options_refuse_unknown_search():
    with pytest.raises(ValueError, match=r"Expected `search` in .*got 'newton'"):
        SearchOptions(kind="newton")  # type: ignore[arg-type]


def test_fit_hand_refuses_bad_arguments():
    motions = list(_phantom()[1])
    with pytest.raises(ValueError, match=r"Expected one or two repetitions, got 3"):
        fit_hand(motions)
    with pytest.raises(ValueError, match=r"Expected one or two repetitions, got 0"):
        fit_hand([])
    with pytest.raises(ValueError, match=r"Expected `side` 'right' or 'left', got 'up'"):
        fit_hand(motions[:1], side="up")
