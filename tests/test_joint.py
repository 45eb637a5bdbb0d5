"""Tests of cmcfit.joint: elementary rotations, angle extraction, wrapping, the 5° mode and the
canonical reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cmcfit.joint import (
    MODE_BIN,
    canonical_reference,
    dh_rotation,
    extract_angles,
    forward,
    mode_5deg,
    rot_x,
    rot_y,
    rot_z,
    rotation_with_z,
    wrap_angle,
)

PI = np.pi
EPS_ANGLE = 1e-9

finite_angle = st.floats(-10 * PI, 10 * PI, allow_nan=False, allow_infinity=False)
# θ1, θ3 in (−π, π], with extra weight on the neighbourhood of ±π where the wrap happens.
near_pi = st.sampled_from([PI, np.nextafter(PI, 0), PI - 1e-12, PI - 1e-7, -PI + 1e-12,
                           -PI + 1e-7, np.nextafter(-PI, 0)])
half_open_angle = st.one_of(
    st.floats(-PI, PI, exclude_min=True, allow_nan=False), near_pi
)
theta2_angle = st.floats(0.05, PI - 0.05, allow_nan=False)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


quaternion = st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 4).filter(
    lambda q: np.linalg.norm(q) > 0.1
)


def _rotation(q: tuple[float, ...]) -> np.ndarray:
    """Rotation matrix of a (non-normalised) quaternion (w, x, y, z)."""
    w, x, y, z = _unit(np.asarray(q, dtype=float))
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _angle_diff(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a − b| modulo 2π, radians."""
    d = np.mod(np.asarray(a) - np.asarray(b) + PI, 2 * PI) - PI
    return np.abs(d)


def _assert_rotation(R: np.ndarray, atol: float = 1e-12) -> None:
    I = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), I, atol=atol)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=atol)


# --------------------------------------------------------------------------- rot_x / rot_y / rot_z

@settings(database=None)
@given(st.lists(finite_angle, min_size=1, max_size=8))
def test_elementary_rotations_are_proper_and_fix_their_axis(angles):
    a = np.array(angles)
    for rot, axis in ((rot_x, 0), (rot_y, 1), (rot_z, 2)):
        R = rot(a)
        assert R.shape == (len(angles), 3, 3)
        _assert_rotation(R)
        e = np.eye(3)[axis]
        np.testing.assert_allclose(R @ e, np.broadcast_to(e, (len(angles), 3)), atol=1e-12)
        # rotation angle: trace = 1 + 2 cos a
        np.testing.assert_allclose(np.trace(R, axis1=-2, axis2=-1), 1 + 2 * np.cos(a),
                                   atol=1e-12)


@settings(database=None)
@given(finite_angle, finite_angle)
def test_elementary_rotations_compose_additively(a, b):
    for rot in (rot_x, rot_y, rot_z):
        np.testing.assert_allclose(rot(a) @ rot(b), rot(a + b), atol=1e-11)
        np.testing.assert_allclose(rot(-a), rot(a).T, atol=1e-12)


def test_elementary_rotations_turn_right_handed():
    e = np.eye(3)
    np.testing.assert_allclose(rot_x(PI / 2) @ e[1], e[2], atol=1e-15)
    np.testing.assert_allclose(rot_y(PI / 2) @ e[2], e[0], atol=1e-15)
    np.testing.assert_allclose(rot_z(PI / 2) @ e[0], e[1], atol=1e-15)
    assert rot_z(0.3).shape == (3, 3)


def test_dh_rotation_turns_about_the_fe_axis_then_the_aa_axis():
    """θ1 turns about the hand's z (the FE axis), θ3 about the thumb's z (the AA axis), and θ2 is
    the angle between the two axes (Table I)."""
    theta = np.array([[0.3, 1.2, -2.0], [-3.0, 0.1, 3.1], [1.0, 2.9, 0.4]])
    R = dh_rotation(theta)
    _assert_rotation(R, atol=1e-14)
    ez = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose((R @ ez) @ ez, np.cos(theta[:, 1]), atol=1e-14)
    a, b = 0.7, -1.1
    turned = dh_rotation(theta + np.array([a, 0.0, b]))
    np.testing.assert_allclose(turned, rot_z(a) @ R @ rot_z(b), atol=1e-14)


# --------------------------------------------------------------------------- forward / extract

@settings(max_examples=150, database=None)
@given(
    st.lists(st.tuples(half_open_angle, theta2_angle, half_open_angle), min_size=1, max_size=6),
    quaternion,
    quaternion,
    st.floats(-20, 20, allow_nan=False),
)
def test_forward_then_extract_returns_the_angles(angles, qh, qt, d):
    theta = np.array(angles, dtype=float)
    R_h, R_t = _rotation(qh), _rotation(qt)
    p_h = np.array([1.0, -2.0, 3.0])
    p_t = np.array([10.0, 4.0, -6.0])
    R, _ = forward(theta, R_h, p_h, R_t, p_t, d)
    _assert_rotation(R, atol=1e-12)
    out = extract_angles(R, R_h, R_t)
    assert out.shape == theta.shape
    # θ2 is on the positive branch and returned as such
    np.testing.assert_allclose(out[:, 1], theta[:, 1], atol=EPS_ANGLE)
    # θ1, θ3 are equal modulo 2π and lie in (−π, π]
    assert np.all(_angle_diff(out[:, 0], theta[:, 0]) < EPS_ANGLE)
    assert np.all(_angle_diff(out[:, 2], theta[:, 2]) < EPS_ANGLE)
    for col in (0, 2):
        assert np.all(out[:, col] > -PI) and np.all(out[:, col] <= PI)


def test_extract_angles_at_plus_minus_pi():
    """θ1 = θ3 = π (and just inside −π) come back as the same physical angle, in (−π, π]."""
    theta = np.array([[PI, 1.0, PI], [-PI + 1e-9, 2.0, -PI + 1e-9], [PI - 1e-9, 0.5, 0.0]])
    R, _ = forward(theta, np.eye(3), np.zeros(3), np.eye(3), np.zeros(3), 3.0)
    out = extract_angles(R, np.eye(3), np.eye(3))
    assert np.all(_angle_diff(out[:, [0, 2]], theta[:, [0, 2]]) < EPS_ANGLE)
    assert np.all(out[:, [0, 2]] > -PI) and np.all(out[:, [0, 2]] <= PI)
    np.testing.assert_allclose(out[:, 1], theta[:, 1], atol=EPS_ANGLE)


def test_forward_translation_is_the_dh_chain():
    theta = np.array([[0.4, 1.3, -0.7]])
    R_h = rot_x(0.2) @ rot_z(1.0)
    R_t = rot_y(-0.5)
    p_h = np.array([-5.0, 25.0, -18.0])
    p_t = np.array([8.0, 3.0, -2.0])
    d = 4.6
    R, p = forward(theta, R_h, p_h, R_t, p_t, d)
    # Ah · Rz(θ1) · Trans(0, d, 0) · Ry(θ2) · Rz(θ3) · At as 4 × 4 products
    def h(Rm, t):
        A = np.eye(4)
        A[:3, :3] = Rm
        A[:3, 3] = t
        return A
    t1, t2, t3 = theta[0]
    A = (h(R_h, p_h) @ h(rot_z(t1), np.zeros(3)) @ h(np.eye(3), [0, d, 0])
         @ h(rot_y(t2), np.zeros(3)) @ h(rot_z(t3), np.zeros(3)) @ h(R_t, p_t))
    np.testing.assert_allclose(R[0], A[:3, :3], atol=1e-14)
    np.testing.assert_allclose(p[0], A[:3, 3], atol=1e-12)


# --------------------------------------------------------------------------- wrap_angle

@settings(max_examples=200, database=None)
@given(st.lists(st.floats(-1e4, 1e4, allow_nan=False), min_size=1, max_size=10))
def test_wrap_angle_maps_into_half_open_interval(angles):
    a = np.array(angles)
    w = wrap_angle(a)
    assert w.shape == a.shape
    assert np.all(w <= PI)
    assert np.all(w > -PI)
    # same angle: differs by a multiple of 2π
    k = (a - w) / (2 * PI)
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)


def test_wrap_angle_fixed_points_and_ends():
    a = np.array([0.0, 1.0, -1.0, PI, -PI, 3 * PI, -3 * PI, 2 * PI, -0.5 * PI])
    np.testing.assert_allclose(
        wrap_angle(a), [0.0, 1.0, -1.0, PI, PI, PI, PI, 0.0, -0.5 * PI], atol=1e-15
    )
    inside = np.linspace(-PI + 1e-6, PI, 101)
    np.testing.assert_allclose(wrap_angle(inside), inside, atol=1e-15)


def test_wrap_angle_just_above_pi_stays_in_half_open_interval():
    a = np.nextafter(PI, 4.0)  # one ulp above the float π: np.mod rounds up to exactly 2π
    assert wrap_angle(a) > -PI
    assert wrap_angle(np.array([a, -a]))[0] == pytest.approx(-PI + (a - PI) + 2 * PI)


# --------------------------------------------------------------------------- mode_5deg

def _deg(*v: float) -> np.ndarray:
    return np.deg2rad(np.array(v, dtype=float))


def test_mode_5deg_centre_of_most_populated_bin():
    a = _deg(12.0, 11.0, 13.9, -40.0, -41.0, 100.0)
    assert mode_5deg(a) == pytest.approx(np.deg2rad(12.5), abs=1e-12)
    a = _deg(-177.0, -176.0, -178.9, 0.5, 1.0)
    assert mode_5deg(a) == pytest.approx(np.deg2rad(-177.5), abs=1e-12)
    a = _deg(-1.0, -2.0, -4.0, 1.0, 2.0)  # [−5°, 0°) beats [0°, 5°)
    assert mode_5deg(a) == pytest.approx(np.deg2rad(-2.5), abs=1e-12)
    assert MODE_BIN == pytest.approx(np.deg2rad(5.0))


def test_mode_5deg_ties_go_to_lowest_bin():
    a = _deg(42.0, 43.0, -88.0, -87.0, 170.0, 171.0)
    assert mode_5deg(a) == pytest.approx(np.deg2rad(-87.5), abs=1e-12)
    # order of the samples does not matter
    assert mode_5deg(a[::-1]) == pytest.approx(np.deg2rad(-87.5), abs=1e-12)


def test_mode_5deg_ends_of_the_range():
    # π belongs to the last bin [175°, 180°], −π (just inside) to the first
    assert mode_5deg(np.array([PI, PI, 0.1])) == pytest.approx(np.deg2rad(177.5), abs=1e-12)
    lo = np.nextafter(-PI, 0.0)
    assert mode_5deg(np.array([lo, lo, 0.1])) == pytest.approx(np.deg2rad(-177.5), abs=1e-12)


# --------------------------------------------------------------------------- canonical_reference

def _window_counts(a: np.ndarray) -> np.ndarray:
    """Counts of wrapped angles in 5° windows centred on multiples of 5° (index 0: [−2.5°, 2.5°))."""
    j = np.floor((wrap_angle(a) + MODE_BIN / 2) / MODE_BIN).astype(int) % 72
    return np.bincount(j, minlength=72)


@st.composite
def angle_sets(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    centre1 = draw(st.one_of(st.floats(-PI, PI, exclude_min=True), near_pi))
    centre3 = draw(st.one_of(st.floats(-PI, PI, exclude_min=True), near_pi))
    rng = np.random.default_rng(seed)
    n = int(rng.integers(30, 300))
    spread1, spread3 = rng.uniform(0.05, 1.2, 2)
    t1 = wrap_angle(centre1 + spread1 * rng.standard_normal(n))
    t2 = rng.uniform(0.2, PI - 0.2, n)
    t3 = wrap_angle(centre3 + spread3 * rng.standard_normal(n))
    return np.column_stack([t1, t2, t3]), rng


@settings(max_examples=60, database=None)
@given(angle_sets(), quaternion, quaternion)
def test_canonical_reference_centres_the_mode_and_keeps_the_rotation(data, qh, qt):
    theta, _ = data
    R_h, R_t = _rotation(qh), _rotation(qt)
    shifted, R_h2, R_t2 = canonical_reference(theta, R_h, R_t)
    assert shifted.shape == theta.shape
    np.testing.assert_array_equal(shifted[:, 1], theta[:, 1])
    for col in (0, 2):
        assert np.all(shifted[:, col] > -PI) and np.all(shifted[:, col] <= PI)
        counts = _window_counts(shifted[:, col])
        # the old mode bin is now the window centred on zero: it holds the most samples
        assert counts[0] == counts.max()
        assert counts.max() == np.bincount(
            np.clip(np.floor((theta[:, col] + PI) / MODE_BIN).astype(int), 0, 71)
        ).max()
    # the shift only moved a rotation about z between the frames and the angles
    np.testing.assert_allclose(R_h2 @ rot_z(shifted[:, 0]), R_h @ rot_z(theta[:, 0]), atol=1e-12)
    np.testing.assert_allclose(rot_z(shifted[:, 2]) @ R_t2, rot_z(theta[:, 2]) @ R_t, atol=1e-12)
    before = R_h @ dh_rotation(theta) @ R_t
    after = R_h2 @ dh_rotation(shifted) @ R_t2
    np.testing.assert_allclose(after, before, atol=1e-12)
    # frames keep their axes: zh is still the third column of Rh, zt the third row of Rt
    np.testing.assert_allclose(R_h2[:, 2], R_h[:, 2], atol=1e-14)
    np.testing.assert_allclose(R_t2[2, :], R_t[2, :], atol=1e-14)
    # and extracting with the new frames gives the shifted angles
    again = extract_angles(before, R_h2, R_t2)
    assert np.all(_angle_diff(again, shifted) < 1e-9)


def test_canonical_reference_peaked_sequence_mode_is_zero():
    """A dominant static pose lands in one of the two bins touching zero after the shift."""
    rng = np.random.default_rng(3)
    static1, static3 = np.deg2rad(63.1), np.deg2rad(-171.2)
    t1 = np.concatenate([np.full(50, static1), static1 + rng.uniform(-1, 1, 40)])
    t3 = np.concatenate([np.full(50, static3), wrap_angle(static3 + rng.uniform(-1, 1, 40))])
    theta = np.column_stack([t1, np.full(90, 1.5), t3])
    shifted, _, _ = canonical_reference(theta, np.eye(3), np.eye(3))
    for col in (0, 2):
        assert abs(mode_5deg(shifted[:, col])) == pytest.approx(np.deg2rad(2.5), abs=1e-12)
        assert np.all(np.abs(shifted[:50, col]) < MODE_BIN / 2)


# --------------------------------------------------------------------------- rotation_with_z

near_ex = st.tuples(
    st.sampled_from([1.0, -1.0]),
    st.floats(-1e-3, 1e-3, allow_nan=False),
    st.floats(-1e-3, 1e-3, allow_nan=False),
).map(lambda t: np.array(t))
switch = st.tuples(
    st.sampled_from([0.9, -0.9]), st.floats(-1e-9, 1e-9), st.floats(0, 2 * PI)
).map(lambda t: np.array([t[0] + t[1], np.sqrt(1 - (t[0] + t[1]) ** 2) * np.cos(t[2]),
                          np.sqrt(1 - (t[0] + t[1]) ** 2) * np.sin(t[2])]))
any_vector = st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 3).map(np.array).filter(
    lambda v: np.linalg.norm(v) > 1e-3
)
unit_vectors = st.one_of(any_vector, near_ex, switch,
                         st.sampled_from([np.eye(3)[i] * s for i in range(3) for s in (1, -1)]))


@settings(max_examples=200, database=None)
@given(unit_vectors)
def test_rotation_with_z_is_proper_with_third_column_z(v):
    z = _unit(np.asarray(v, dtype=float))
    R = rotation_with_z(z)
    assert R.shape == (3, 3)
    _assert_rotation(R, atol=1e-12)
    np.testing.assert_allclose(R[:, 2], z, atol=1e-14)
    assert np.all(np.isfinite(R))


def test_rotation_with_z_normalises_its_input():
    R = rotation_with_z(np.array([0.0, 0.0, 5.0]))
    np.testing.assert_allclose(R, np.eye(3), atol=1e-15)


def test_the_cooney_constant_is_cooney_axes_bit_for_bit():
    from cmcfit.presets import COONEY, AxisReference, cooney_axes

    computed = AxisReference(*cooney_axes())
    assert np.array_equal(COONEY.fe_hand, computed.fe_hand)
    assert np.array_equal(COONEY.aa_thumb, computed.aa_thumb)
