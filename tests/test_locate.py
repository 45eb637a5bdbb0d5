"""Tests of cmcfit.fitting.locate: the normal-equation solver against the dense 9N × 13 reference, exact
recovery on noise-free data, and the explicit residuals."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cmcfit.fitting.locate import Locations, locate, locate_dense, physical_sign, residuals
from cmcfit.fitting.motion import RelativeMotion
from cmcfit.joint import forward, rot_z

REL = 1e-9


def _random_rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def _close(a, b, scale: float, rel: float = REL) -> bool:
    return bool(np.max(np.abs(np.asarray(a) - np.asarray(b))) <= rel * scale)


def _sse_tol(motion: RelativeMotion) -> float:
    """Absolute rounding floor of the normal-equation sse, which is ``Σ|p|² − x·Aᵀy``: it loses
    about eps·Σ|p − offset|² to cancellation, visible only when the fit is almost exact."""
    return 1e-13 * motion.sum_pp


def _assert_same(loc: Locations, ref: Locations, motion: RelativeMotion) -> None:
    scale = max(1.0, float(np.max(np.abs(np.concatenate([ref.p_h, [ref.d], ref.q.ravel()])))))
    assert _close(loc.p_h, ref.p_h, scale)
    assert _close(loc.d, ref.d, scale)
    assert _close(loc.q, ref.q, scale)
    assert loc.sse == pytest.approx(ref.sse, rel=REL, abs=_sse_tol(motion))
    assert loc.side_sign == ref.side_sign
    assert loc.n == ref.n
    assert loc.d_physical == pytest.approx(ref.d_physical, rel=REL, abs=REL * scale)


def _random_problem(seed: int, n: int, kind: str, noise: float, offset: float):
    """Random RelativeMotion inputs: independent random rotations, positions from a random joint
    model plus noise, or plain random positions; a random Rh and random θ1."""
    rng = np.random.default_rng(seed)
    R = _random_rotations(rng, n)
    R_h = _random_rotations(rng, 1)[0]
    theta1 = rng.uniform(-np.pi, np.pi, n) * rng.uniform(0.2, 1.0)
    if kind == "random":
        p = offset + rng.uniform(-100, 100, (n, 3, 3))
    else:
        p_h = offset + rng.normal(0, 30, 3)
        d = rng.normal(0, 10)
        q = rng.normal(0, 40, (3, 3))
        b = np.stack([-np.sin(theta1), np.cos(theta1), np.zeros(n)], -1) @ R_h.T
        p = p_h + d * b[:, None, :] + np.einsum("nij,mj->nmi", R, q)
        p = p + rng.normal(0, noise, p.shape)
    return RelativeMotion.from_arrays(R, p), R_h, theta1


@settings(max_examples=30, deadline=None, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(15, 250),
    kind=st.sampled_from(["model+noise", "random"]),
    noise=st.floats(0.01, 20.0),
    offset=st.floats(-2000.0, 2000.0),
)
def test_locate_matches_dense_reference(seed, n, kind, noise, offset):
    motion, R_h, theta1 = _random_problem(seed, n, kind, noise, offset)
    loc = locate(motion, R_h, theta1)
    ref = locate_dense(motion, R_h, theta1)
    _assert_same(loc, ref, motion)
    # the explicit residuals carry the same sum of squares
    res = residuals(motion, R_h, theta1, loc)
    assert res.shape == (motion.n, 3, 3)
    sse = float(np.sum(res**2))
    assert sse == pytest.approx(ref.sse, rel=REL)
    assert sse == pytest.approx(loc.sse, rel=REL, abs=_sse_tol(motion))
    res_ref = residuals(motion, R_h, theta1, ref)
    assert float(np.sum(res_ref**2)) == pytest.approx(ref.sse, rel=REL)
    # and they are the model minus the data
    b = np.stack([-np.sin(theta1), np.cos(theta1), np.zeros(n)], -1) @ R_h.T
    np.testing.assert_allclose(
        res[:, 1], loc.p_h + loc.d * b + motion.R @ loc.q[1] - motion.p[:, 1], atol=1e-9)


def _exact_problem(seed: int):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(40, 400))
    theta = np.column_stack([
        rng.uniform(-1.0, 1.0, n), rng.uniform(0.8, 2.2, n), rng.uniform(-0.8, 0.8, n)
    ])
    R_h = _random_rotations(rng, 1)[0]
    R_t = _random_rotations(rng, 1)[0]
    p_h = rng.normal(0, 30, 3)
    d = float(rng.uniform(-10, 10))
    pt = rng.normal(0, 30, (3, 3))  # T1..T3 in the thumb FCS
    poses = [forward(theta, R_h, p_h, R_t, pt[i], d) for i in range(3)]
    R = poses[0][0]
    p = np.stack([pose[1] for pose in poses], axis=1)
    q_true = pt @ R_t  # rows Rt^T pti
    return RelativeMotion.from_arrays(R, p), R_h, theta, p_h, d, q_true


@pytest.mark.slow
@settings(max_examples=30, deadline=None, database=None)
@given(st.integers(0, 2**32 - 1))
def test_locate_recovers_exact_synthetic_model(seed):
    motion, R_h, theta, p_h, d, q_true = _exact_problem(seed)
    scale = float(np.max(np.abs(motion.p)))
    for solver in (locate, locate_dense):
        loc = solver(motion, R_h, theta[:, 0])
        np.testing.assert_allclose(loc.p_h, p_h, atol=1e-8 * scale)
        assert loc.d == pytest.approx(d, abs=1e-8 * scale)
        np.testing.assert_allclose(loc.q, q_true, atol=1e-8 * scale)
        res = residuals(motion, R_h, theta[:, 0], loc)
        assert np.max(np.abs(res)) < 1e-8 * scale
        # the sse is ~0 (the normal-equation form only up to its cancellation)
        assert abs(loc.sse) <= _sse_tol(motion)
        assert loc.rms_mm < 1e-3
    _assert_same(locate(motion, R_h, theta[:, 0]), locate_dense(motion, R_h, theta[:, 0]), motion)


def test_locate_invariant_to_rotating_rh_about_z_with_theta1():
    """Only Rh·Rz(θ1) enters the equations: moving a shift between Rh and θ1 changes nothing."""
    motion, R_h, theta, *_ = _exact_problem(11)
    rng = np.random.default_rng(0)
    motion = RelativeMotion.from_arrays(motion.R, motion.p + rng.normal(0, 0.5, motion.p.shape))
    a = locate(motion, R_h, theta[:, 0])
    b = locate(motion, R_h @ rot_z(0.7), theta[:, 0] - 0.7)
    np.testing.assert_allclose(b.p_h, a.p_h, atol=1e-9)
    assert b.d == pytest.approx(a.d, abs=1e-9)
    assert b.sse == pytest.approx(a.sse, rel=1e-9)


def test_side_sign_follows_the_thumb():
    """side_sign is the sign of mean b·(c − ph): with the thumb markers clustered around the AA
    axis at d·b from the FE axis it is sign(d), so that d_physical = |d| for either sign of d."""
    rng = np.random.default_rng(5)
    n = 200
    theta1 = rng.uniform(-0.6, 0.6, n)
    R = _random_rotations(rng, n)
    b = np.stack([-np.sin(theta1), np.cos(theta1), np.zeros(n)], -1)  # Rh = I
    q = np.array([[2.0, 0, 0], [0, 2.0, 0], [0, 0, 2.0]])
    for d in (5.0, -5.0):
        p = d * b[:, None, :] + np.einsum("nij,mj->nmi", R, q)
        for solver in (locate, locate_dense):
            loc = solver(RelativeMotion.from_arrays(R, p), np.eye(3), theta1)
            assert loc.d == pytest.approx(d, abs=1e-9)
            assert loc.side_sign == np.sign(d)
            assert loc.d_physical == pytest.approx(abs(d), abs=1e-9)


def test_physical_sign():
    assert physical_sign(3.0) == 1.0
    assert physical_sign(0.0) == 1.0
    assert physical_sign(-1e-300) == -1.0
