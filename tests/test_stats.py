"""Spherical mean (Buss & Fillmore 2001), hemisphere folding, line angles, describe."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from cmcfit.stats import (
    describe,
    fold_to_hemisphere,
    line_angle_deg,
    spherical_mean,
    vector_angle_deg,
)


def _cluster(seed: int, n: int, spread: float = 0.3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centre = Rotation.random(random_state=rng).apply([0, 0, 1.0])
    v = centre + spread * rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_mean_of_symmetric_points_is_their_centre():
    a = np.deg2rad(30)
    pts = np.array([[np.sin(a) * np.cos(t), np.sin(a) * np.sin(t), np.cos(a)]
                    for t in np.linspace(0, 2 * np.pi, 7)[:-1]])
    np.testing.assert_allclose(spherical_mean(pts), [0, 0, 1], atol=1e-12)
    # two points: the midpoint of the arc
    np.testing.assert_allclose(spherical_mean(np.array([[1.0, 0, 0], [0, 0, 1.0]])),
                               [np.sqrt(0.5), 0, np.sqrt(0.5)], atol=1e-12)


def test_mean_is_the_karcher_mean():
    """The mean minimises the sum of squared arc lengths (first-order condition: the logs sum to
    zero), and differs from the normalised Euclidean mean for a spread-out set."""
    v = _cluster(3, 25, spread=0.8)
    q = spherical_mean(v)
    c = np.clip(v @ q, -1, 1)
    logs = (v - c[:, None] * q) * (np.arccos(c) / np.linalg.norm(v - c[:, None] * q, axis=1))[
        :, None]
    assert np.linalg.norm(logs.sum(axis=0)) < 1e-10
    e = v.mean(axis=0)
    assert vector_angle_deg(q, e / np.linalg.norm(e)) > 1e-3

    def f(p):
        return np.sum(np.arccos(np.clip(v @ p, -1, 1)) ** 2)

    rng = np.random.default_rng(0)
    for _ in range(20):
        p = q + 0.01 * rng.normal(size=3)
        assert f(p / np.linalg.norm(p)) >= f(q) - 1e-12


@settings(max_examples=30)
@given(seed=st.integers(0, 10**6), n=st.integers(2, 40))
def test_mean_commutes_with_rotations_and_ignores_order_and_flips(seed, n):
    v = _cluster(seed, n)
    ref = spherical_mean(v)
    rng = np.random.default_rng(seed + 1)
    R = Rotation.random(random_state=rng).as_matrix()
    np.testing.assert_allclose(spherical_mean(v @ R.T), R @ ref, atol=1e-9)
    np.testing.assert_allclose(spherical_mean(v[rng.permutation(n)]), ref, atol=1e-9)
    flips = np.where(rng.random(n) < 0.5, -1.0, 1.0)[:, None]
    folded = fold_to_hemisphere(v * flips, ref)
    np.testing.assert_allclose(spherical_mean(folded), ref, atol=1e-9)


def test_weights_and_errors():
    v = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    q = spherical_mean(v, weights=np.array([3.0, 1.0]))
    assert vector_angle_deg(q, [1, 0, 0]) == pytest.approx(22.5, abs=1e-9)
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        spherical_mean(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="non-zero"):
        spherical_mean(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="cancel out"):
        spherical_mean(np.array([[1.0, 0, 0], [-1.0, 0, 0]]))
    with pytest.raises(ValueError, match="non-negative weights"):
        spherical_mean(v, weights=np.array([1.0, -1.0]))


def test_line_angles_and_folding():
    assert line_angle_deg(np.array([1.0, 0, 0]), np.array([-1.0, 0, 0])) == pytest.approx(0.0)
    assert line_angle_deg(np.array([1.0, 0, 0]), np.array([-1.0, 1.0, 0])) == pytest.approx(45)
    assert vector_angle_deg(np.array([1.0, 0, 0]), np.array([-1.0, 1.0, 0])) == pytest.approx(135)
    f = fold_to_hemisphere(np.array([[0, 0, -2.0], [1.0, 0, 0.1]]), np.array([0, 0, 1.0]))
    np.testing.assert_allclose(f, [[0, 0, 1.0], [1 / np.sqrt(1.01), 0, 0.1 / np.sqrt(1.01)]])


def test_describe():
    d = describe(np.array([1.0, 2.0, 3.0, np.nan]))
    assert d == {"mean": 2.0, "sd": 1.0, "min": 1.0, "max": 3.0, "n": 3}
    assert describe(np.array([]))["n"] == 0
