"""Invariances of the fit on phantom data: rigid moves of the lab, axis flips, mirroring, and
determinism of the search."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial.transform import Rotation

from cmcfit import simulate
from cmcfit.fitting.costs import anatomy_cost, evaluate
from cmcfit.fitting.fit import fit_hand
from cmcfit.fitting.motion import relative_motion
from cmcfit.fitting.search import SearchOptions
from cmcfit.frames import mirror_lab
from cmcfit.model import FitResult
from cmcfit.names import DEFAULT_METHOD

MODEL_KEYS = ("fe_axis", "aa_axis", "d_mm", "skew_deg", "A_h", "A_t")
RESTARTS = 2


@cache
def _phantom(seed: int = 7, n_samples: int = 600, clean: bool = False, nominal: bool = False):
    """A phantom hand and the six protocol markers of two repetitions (read-only arrays)."""
    rng = np.random.default_rng(seed)
    hand = simulate.nominal_hand() if nominal else simulate.random_hand(rng)
    if clean:
        opt = simulate.PhantomOptions.noiseless(n_samples=n_samples)
    else:
        opt = simulate.PhantomOptions(n_samples=n_samples)
    trials = tuple(simulate.simulate_repetition(hand, rng, opt)[0].markers[:, :6]
                   for _ in range(2))
    return hand, trials


SEARCHES = ("global", "paper")


def _fit(trials, *, mirror: bool = False, side: str = "right", seed: int = 0,
         restarts: int = RESTARTS, search: str = "global",
         method: str = DEFAULT_METHOD) -> FitResult:
    motions = [relative_motion(t, mirror=mirror) for t in trials]
    return fit_hand(motions, side=side, seed=seed, method=method,
                    options=SearchOptions(kind=search, restarts=restarts))


@cache
def _baseline(search: str = "global", method: str = DEFAULT_METHOD) -> FitResult:
    return _fit(_phantom()[1], search=search, method=method)


def _assert_same_model(a: FitResult, b: FitResult, atol: float) -> None:
    da, db = a.to_dict(), b.to_dict()
    for key in MODEL_KEYS:
        np.testing.assert_allclose(np.asarray(db[key]), np.asarray(da[key]), rtol=0, atol=atol,
                                   err_msg=key)


def _rotation(q) -> np.ndarray:
    """Rotation matrix of a (w, x, y, z) quaternion (normalised by scipy)."""
    w, x, y, z = q
    return Rotation.from_quat([x, y, z, w]).as_matrix()


quaternion = st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 4).filter(
    lambda q: np.linalg.norm(q) > 0.1
)
translation = st.tuples(*[st.floats(-3000, 3000, allow_nan=False)] * 3).map(np.array)


# --------------------------------------------------------------------------- (a) rigid lab move

@settings(max_examples=25, deadline=None, database=None)
@given(quaternion, translation)
def test_rigid_lab_move_leaves_relative_motion_unchanged(q, t):
    trials = _phantom()[1]
    Q = _rotation(q)
    base = relative_motion(trials[0])
    moved = relative_motion(trials[0] @ Q.T + t)
    np.testing.assert_array_equal(moved.keep, base.keep)
    np.testing.assert_allclose(moved.R, base.R, atol=1e-12)
    np.testing.assert_allclose(moved.p, base.p, atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("search", SEARCHES)
@settings(max_examples=5, deadline=None, database=None)
@given(q=quaternion, t=translation)
def test_rigid_lab_move_leaves_fitted_model_unchanged(search, q, t):
    trials = _phantom()[1]
    Q = _rotation(q)
    moved = [m @ Q.T + t for m in trials]
    # the published anatomy fit, whose searches the tolerances below describe
    result = _fit(moved, search=search, method="anatomy")
    base = _baseline(search, "anatomy")
    if search == "paper":
        _assert_same_model(base, result, atol=1e-8)
    else:
        # A lab move changes Rm only by rounding (~1e-16). The global search's polish restarts
        # Nelder–Mead at the kinks of the range terms, where such a change can stop it at another
        # point of the same kinked valley, within its tolerance (cost 1e-9 per repetition): axes
        # some 1e-4 rad apart, and a final cost on both repetitions within a few 1e-6.
        for ra, rb in zip(base.repetitions, result.repetitions):
            assert rb.search_cost == pytest.approx(ra.search_cost, abs=1e-8)
        assert result.evaluation.total == pytest.approx(base.evaluation.total, rel=1e-5)
        da, db = base.to_dict(), result.to_dict()
        for key, tol in (("fe_axis", 1e-3), ("aa_axis", 1e-3), ("skew_deg", 0.06),
                         ("d_mm", 0.01), ("A_h", 0.05), ("A_t", 0.05)):
            np.testing.assert_allclose(np.asarray(db[key]), np.asarray(da[key]), rtol=0,
                                       atol=tol, err_msg=key)
        return
    assert result.to_dict()["cost"]["total"] == pytest.approx(
        base.to_dict()["cost"]["total"], rel=1e-9)
    assert result.to_dict()["optimizer"]["search"] == "paper"


# --------------------------------------------------------------------------- (b) axis flips

small_tilt = st.tuples(st.floats(-0.35, 0.35), st.floats(-0.35, 0.35), st.floats(-0.35, 0.35))


def _tilted(axis: np.ndarray, rv) -> np.ndarray:
    """``axis`` turned by the small rotation vector ``rv`` (radians)."""
    rv = np.asarray(rv, dtype=float)
    a = np.linalg.norm(rv)
    if a == 0:
        return axis.copy()
    k = rv / a
    v = axis * np.cos(a) + np.cross(k, axis) * np.sin(a) + k * (k @ axis) * (1 - np.cos(a))
    return v / np.linalg.norm(v)


@settings(max_examples=30, deadline=None, database=None)
@given(small_tilt, small_tilt, st.sampled_from([(-1, 1), (1, -1), (-1, -1)]))
def test_flipping_an_axis_leaves_the_cost_unchanged(rv_h, rv_t, flips):
    hand, trials = _phantom()
    motion = relative_motion(trials[0])
    zh = _tilted(hand.model.fe_axis, rv_h)
    zt = _tilted(hand.model.aa_axis, rv_t)
    sh, st_ = flips
    ref = evaluate(motion, zh, zt)
    flipped = evaluate(motion, sh * zh, st_ * zt)
    assert anatomy_cost(motion, sh * zh, st_ * zt) == pytest.approx(
        anatomy_cost(motion, zh, zt), rel=1e-9)
    for key in ("ps", "rom", "d", "total"):
        assert flipped.terms[key] == pytest.approx(ref.terms[key], rel=1e-9, abs=1e-12), key
    assert flipped.loc.d_physical == pytest.approx(ref.loc.d_physical, rel=1e-9, abs=1e-9)
    assert flipped.loc.sse == pytest.approx(ref.loc.sse, rel=1e-9)
    skew = ref.theta[:, 1].mean()
    expected = skew if sh * st_ > 0 else np.pi - skew
    assert flipped.theta[:, 1].mean() == pytest.approx(expected, abs=1e-9)
    # the directed d changes sign with the side of the thumb, not with the physical separation
    assert flipped.loc.d * flipped.loc.side_sign == pytest.approx(
        ref.loc.d * ref.loc.side_sign, rel=1e-9, abs=1e-9)


# --------------------------------------------------------------------------- (c) mirroring

@settings(max_examples=50, database=None)
@given(
    hnp.arrays(np.float64, hnp.array_shapes(min_dims=1, max_dims=3).map(lambda s: s + (3,)),
               elements=st.floats(allow_infinity=True, allow_nan=True)),
    st.integers(0, 2),
)
def test_mirror_lab_twice_is_identity(markers, axis):
    before = markers.copy()
    once = mirror_lab(markers, axis)
    twice = mirror_lab(once, axis)
    np.testing.assert_array_equal(twice, markers)
    np.testing.assert_array_equal(markers, before)  # input untouched
    assert once is not markers
    others = [i for i in range(3) if i != axis]
    np.testing.assert_array_equal(once[..., others], markers[..., others])
    np.testing.assert_array_equal(once[..., axis], -markers[..., axis])


def test_left_hand_fitted_mirrored_equals_right_hand():
    right = _baseline()
    trials = _phantom()[1]
    left = [mirror_lab(t) for t in trials]
    result = _fit(left, mirror=True, side="left")
    _assert_same_model(right, result, atol=0.0)
    assert result.model.mirrored is True
    assert result.model.side == "left"
    assert result.to_dict()["mirrored"] is True
    assert right.model.mirrored is False


def test_phantom_left_hand_is_mirrored_right_hand():
    """simulate's left hand is the same right hand mirrored through the lab x = 0 plane."""
    hand = simulate.random_hand(np.random.default_rng(3))
    opt = simulate.PhantomOptions(n_samples=300)
    r, _ = simulate.simulate_repetition(hand, np.random.default_rng(4), opt)
    lft, _ = simulate.simulate_repetition(hand, np.random.default_rng(4), opt, side="left")
    np.testing.assert_array_equal(mirror_lab(lft.markers), r.markers)
    assert lft.labels[0].startswith("L") and r.labels[0].startswith("R")


@pytest.mark.parametrize("axis", [1, 2])
def test_mirroring_any_lab_axis_gives_the_same_model(axis):
    """Mirroring about another lab axis differs from MIRROR_AXIS by a rigid rotation of the lab."""
    trials = _phantom()[1]
    result = _fit([mirror_lab(t, axis) for t in trials], mirror=True, side="left")
    _assert_same_model(_baseline(), result, atol=1e-8)


# --------------------------------------------------------------------------- (d) determinism

def _is_timing(key: str) -> bool:
    return key == "elapsed_s" or key.endswith("_time_s")


def _without_elapsed(d):
    """The model file without its wall-clock timings (``elapsed_s``, ``*_time_s``), at any depth."""
    if isinstance(d, dict):
        return {k: _without_elapsed(v) for k, v in d.items() if not _is_timing(str(k))}
    if isinstance(d, list):
        return [_without_elapsed(v) for v in d]
    return d


@pytest.mark.parametrize("search", SEARCHES)
def test_same_seed_gives_same_model_bit_for_bit(search):
    trials = _phantom()[1]
    a = _fit(trials, seed=11, search=search)
    b = _fit(trials, seed=11, search=search)
    assert _without_elapsed(a.to_dict()) == _without_elapsed(b.to_dict())
    assert a.to_dict()["optimizer"]["seed"] == 11


@pytest.mark.parametrize("search", SEARCHES)
def test_different_seed_gives_same_best_cost_on_clean_phantom(search):
    _, trials = _phantom(seed=0, n_samples=800, clean=True, nominal=True)
    a = _fit(trials, seed=0, restarts=3, search=search)
    b = _fit(trials, seed=1, restarts=3, search=search)
    da, db = a.to_dict(), b.to_dict()
    # the searches really started differently
    assert da["repetitions"][0]["restarts"][0]["start"] != db["repetitions"][0]["restarts"][0][
        "start"]
    assert db["cost"]["total"] == pytest.approx(da["cost"]["total"], abs=1e-3)
    for ra, rb in zip(da["repetitions"], db["repetitions"]):
        assert rb["search_cost"] == pytest.approx(ra["search_cost"], abs=1e-3)
    # and the axes are the same lines to within the search tolerance
    assert abs(np.dot(da["fe_axis"], db["fe_axis"])) > np.cos(np.deg2rad(1.0))
    assert abs(np.dot(da["aa_axis"], db["aa_axis"])) > np.cos(np.deg2rad(1.0))


_WRAP_XFAIL = pytest.mark.xfail(
    strict=True,
    reason="known limitation of the paper's cost (docs/conventions.md): it is flip-invariant "
    "only while θ1 and θ3 leave a gap on the circle: a flip maps θ to c − θ, whose 5° bins are "
    "not the old bins mirrored, so the canonical mode (and with it the wrap cut at mode ± 180° "
    "and range(θ)) moves by up to 5° when a sequence spans nearly 360°",
)


@pytest.mark.parametrize("arc", [pytest.param(True, id="arc"),
                                 pytest.param(False, id="literal", marks=_WRAP_XFAIL)])
def test_flip_invariance_where_the_angles_wrap(arc):
    """The shortest-arc range (docs/admissible.md) does not depend on the mode, so the cost stays
    flip-invariant where the literal mode-centred one does not."""
    motion = relative_motion(_phantom()[1][0])
    zh = np.array([-0.606197, 0.118387, -0.786454])
    zt = np.array([0.269364, 0.225573, -0.936248])
    ref = evaluate(motion, zh, zt, arc=arc)
    assert np.rad2deg(np.ptp(ref.theta[:, 0])) > 350  # θ1 almost all the way round
    assert evaluate(motion, -zh, zt, arc=arc).total == pytest.approx(ref.total, rel=1e-9)
