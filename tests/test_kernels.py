"""The compiled kernels against the plain numpy reference (cmcfit.fitting.costs.evaluate), to 1e-9."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from cmcfit.fitting import kernels
from cmcfit.fitting.costs import evaluate
from cmcfit.fitting.kernels import _common, anatomy
from cmcfit.fitting.motion import RelativeMotion
from cmcfit.fitting.search import tilt_to_axis
from cmcfit.joint import forward, rotation_with_z
from cmcfit.options import Weights

TOL = 1e-9
FIELDS = dict(zip(kernels.KERNEL_FIELDS, range(len(kernels.KERNEL_FIELDS))))


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _kernel(motion, zh, zt, w):
    return kernels.cost_terms(motion, zh, zt, w)


def _assert_match(motion, zh, zt, w=None):
    w = w or Weights()
    got = _kernel(motion, zh, zt, w)
    ref = evaluate(motion, zh, zt, w)
    for key in ("total", "ps", "rom", "d"):
        a, b = got[key], ref.terms[key]
        if math.isinf(b):
            assert math.isinf(a)
        elif key == "total":
            assert a == pytest.approx(b, rel=TOL, abs=1e-12), key
        else:
            # a small term (e.g. d ≈ µd) is compared on the scale of the cost it adds to
            assert a == pytest.approx(b, rel=TOL, abs=TOL * 0.1), key
    assert got["d_physical"] == pytest.approx(ref.loc.d_physical, rel=TOL, abs=1e-9)
    # the SSE comes from the normal equations: compare on the scale of what is cancelled
    assert abs(got["sse"] - ref.loc.sse) <= TOL * max(motion.sum_pp, 1.0)
    assert got["n"] == motion.n
    # the admissibility facts: shortest arcs (exact while the largest gap between the samples is
    # wider than a 2.5° half-bin), mode-centred ranges (the literal cost's) and θ2's extremes
    f = ref.feasibility
    for key, value in (("fe_arc", f.fe_arc), ("aa_arc", f.aa_arc)):
        if value < 2 * math.pi - math.radians(2.5):
            assert got[key] == pytest.approx(value, rel=TOL, abs=1e-12), key
        else:
            assert value - 1e-12 <= got[key] <= value + math.radians(2.5), key
    for key, value in (("fe_mode_range", f.fe_mode_range), ("aa_mode_range", f.aa_mode_range),
                       ("t2_min", f.theta2_min), ("t2_max", f.theta2_max)):
        assert got[key] == pytest.approx(value, rel=TOL, abs=1e-12), key


def _motion_from_angles(theta, seed, d=4.0, noise=0.0):
    rng = np.random.default_rng(seed)
    R_h = Rotation.random(random_state=rng).as_matrix()
    R_t = Rotation.random(random_state=rng).as_matrix()
    p_h = rng.normal(0, 20, 3)
    pts = rng.normal(0, 20, (3, 3))
    R, _ = forward(theta, R_h, p_h, R_t, pts[0], d)
    P = np.stack([forward(theta, R_h, p_h, R_t, pts[i], d)[1] for i in range(3)], axis=1)
    P = P + noise * rng.normal(size=P.shape)
    return RelativeMotion.from_arrays(R, P), R_h[:, 2], R_t[2]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(3, 400))
def test_kernel_matches_reference_on_random_inputs(seed, n):
    rng = np.random.default_rng(seed)
    R = Rotation.random(n, random_state=rng).as_matrix()
    P = rng.normal(0, 30, (n, 3, 3))
    motion = RelativeMotion.from_arrays(R, P)
    zh, zt = _unit(rng.normal(size=3)), _unit(rng.normal(size=3))
    w = Weights(sigma_ps_deg=rng.uniform(1, 10), mu_d_mm=rng.uniform(-5, 10),
                sigma_d_mm=rng.uniform(1, 10))
    _assert_match(motion, zh, zt, w)


@pytest.mark.slow
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), where=st.sampled_from(["pi1", "pi3", "zero2", "pi2"]))
def test_kernel_matches_reference_near_singular_angles(seed, where):
    """θ1, θ3 near ±180° (wrapping), and θ2 within 1e-4..1e-3 rad of 0 or π.

    Closer to θ2 = 0 or π, θ1 and θ3 are ill-conditioned in themselves (they rest on Rj13, Rj23
    of size sin θ2): two correct implementations then differ by rounding/sin θ2.
    """
    rng = np.random.default_rng(seed)
    n = 300
    th = np.column_stack([rng.uniform(-0.5, 0.5, n), np.full(n, 1.4) + rng.normal(0, 0.05, n),
                          rng.uniform(-0.3, 0.3, n)])
    if where == "pi1":
        th[:, 0] = np.pi - rng.uniform(-0.05, 0.05, n)
    elif where == "pi3":
        th[:, 2] = -np.pi + rng.uniform(-0.05, 0.05, n)
    elif where == "zero2":
        th[:, 1] = rng.uniform(1e-4, 1e-3, n)
    else:
        th[:, 1] = np.pi - rng.uniform(1e-4, 1e-3, n)
    motion, zh, zt = _motion_from_angles(th, seed, noise=0.1)
    _assert_match(motion, zh, zt)
    # and for axes off the true ones
    _assert_match(motion, _unit(zh + 0.2 * rng.normal(size=3)),
                  _unit(zt + 0.2 * rng.normal(size=3)))


def test_kernel_on_degenerate_inputs():
    # no motion at all: range θ1 = 0, the RoM term is infinite in both
    R = np.repeat(Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()[None], 50, 0)
    P = np.repeat(np.arange(9.0).reshape(1, 3, 3), 50, 0)
    motion = RelativeMotion.from_arrays(R, P)
    got = _kernel(motion, np.array([0, 0, 1.0]), np.array([0, 1.0, 0]), Weights())
    ref = evaluate(motion, np.array([0, 0, 1.0]), np.array([0, 1.0, 0]))
    assert math.isinf(got["rom"]) and math.isinf(ref.terms["rom"])
    assert math.isinf(got["total"]) and math.isinf(ref.terms["total"])
    # the search's objective turns a non-finite cost into a large finite one
    R_ref = np.eye(3)
    f = kernels.TiltObjective(motion, R_ref, R_ref, Weights())
    assert f(np.zeros(4)) == 1e10
    # exact data, true axes: the SSE is ~0 and the physical d recovered
    th = np.column_stack([np.linspace(-0.6, 0.6, 200), np.full(200, 1.5),
                          np.sin(np.linspace(0, 9, 200)) * 0.4])
    motion, zh, zt = _motion_from_angles(th, 3, d=5.0)
    got = _kernel(motion, zh, zt, Weights())
    assert abs(got["d_physical"]) == pytest.approx(5.0, abs=1e-6)
    assert got["sse"] == pytest.approx(0.0, abs=1e-6)
    _assert_match(motion, zh, zt)


def _circle_diff(a, b):
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


@settings(max_examples=300, deadline=None)
@given(y=st.floats(-1e3, 1e3), x=st.floats(-1e3, 1e3))
def test_atan2_fast_matches_numpy(y, x):
    """Equal as angles (the kernel is compiled without signed zeros, so atan2(−0, −1) may give
    +π for −π, and atan2(0, −0) is 0: the two wrap to the same canonical angle)."""
    got, ref = kernels.atan2_fast(y, x), math.atan2(y, x)
    if x == 0 and y == 0:
        assert got == 0.0
    else:
        assert _circle_diff(got, ref) <= 4e-16 * math.pi
        assert -math.pi <= got <= math.pi


def test_atan2_fast_special_values():
    for y, x in [(0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (-1.0, 0.0), (0.0, -1.0), (1.0, 1.0),
                 (-1.0, -1.0), (1e-300, -1.0), (-1e-300, -1.0), (3.0, -1e-300)]:
        assert kernels.atan2_fast(y, x) == pytest.approx(math.atan2(y, x), abs=1e-15), (y, x)


def test_atan2_fast_at_the_edges_of_its_reduction():
    """Where the reduced argument switches from t to (t − 1)/(t + 1) (t = 0.66), at t = 1 and for
    subnormal inputs (their 0.66-multiples round): as accurate as elsewhere."""
    ts = np.concatenate([0.66 + np.arange(-5, 6) * 2.0**-53, [1.0, 1.0 - 2.0**-53, 0.5, 0.0]])
    for t in ts:
        for scale in (1.0, 1e-300, 5e-324 * 7):
            for sy, sx in ((1, 1), (-1, 1), (1, -1), (-1, -1)):
                y, x = sy * t * scale, sx * scale
                for a, b in ((y, x), (x, y)):
                    got, ref = kernels.atan2_fast(a, b), math.atan2(a, b)
                    if a == 0 and b == 0:
                        assert got == 0.0
                    else:
                        assert _circle_diff(got, ref) <= 4e-16 * math.pi, (a, b, got, ref)
    assert kernels.atan2_fast(5e-324, 5e-324) == pytest.approx(math.pi / 4, rel=1e-15)


def _points_on_half_bin_edges(rng, n):
    """(y, x) at random angles, a third of them on the 2.5° half-bin edges (±π included)."""
    half = math.radians(2.5)
    t = np.where(rng.random(n) < 0.3, -math.pi + half * rng.integers(0, 145, n),
                 rng.uniform(-math.pi, math.pi, n))
    r = rng.uniform(1e-3, 2.0, n)
    return r * np.sin(t), r * np.cos(t)


@settings(max_examples=300, deadline=None)
@given(y=st.floats(-1e3, 1e3), x=st.floats(-1e3, 1e3))
def test_pseudo_angle_is_monotone_and_gives_back_the_angle(y, x):
    """:func:`anatomy._psi` maps atan2(y, x) ∈ (−π, π] monotonically onto (0, 4] (checked
    against a point turned by a small angle), and :func:`anatomy._psi_to_angle` gives the angle
    back as atan2 does (as angles: ±π alike)."""
    p = anatomy._psi(y, x)
    assert 0.0 <= p <= 4.0
    if x == 0 and y == 0:
        assert p == 2.0
        return
    ref = math.atan2(y, x)
    assert _circle_diff(anatomy._psi_to_angle(p), ref) <= 1e-15 * math.pi
    a = ref + 1e-3
    if a < math.pi:
        assert anatomy._psi(math.sin(a), math.cos(a)) > anatomy._psi(math.sin(ref),
                                                                        math.cos(ref))
    for inf in (math.inf, -math.inf):
        assert anatomy._psi_to_angle(inf) == inf


@pytest.mark.parametrize("seed", range(4))
def test_half_bin_of_the_pseudo_angle_is_floor_of_the_angle(seed):
    """:func:`anatomy._psi_half_bin` is floor((θ + π) / 2.5°) (π in the last half-bin), but for
    a point within rounding (1e-12 rad) of a half-bin edge, which may land on either side."""
    rng = np.random.default_rng(seed)
    y, x = _points_on_half_bin_edges(rng, 20000)
    t = np.arctan2(y, x)
    half = math.radians(2.5)
    ref = np.clip(np.floor((t + math.pi) / half).astype(np.int64), 0, 143)
    got = np.array([anatomy._psi_half_bin(anatomy._psi(a, b)) for a, b in zip(y, x)])
    edge = np.abs((t + math.pi) / half - np.round((t + math.pi) / half)) * half < 1e-12
    assert np.array_equal(got[~edge], ref[~edge])
    assert np.all(np.abs(got[edge] - ref[edge]) <= 1)
    assert anatomy._psi_half_bin(anatomy._psi(0.0, -1.0)) == 143  # atan2(0, −1) = π


@pytest.mark.parametrize("n", [1, 2, 7, 300, 4395])
def test_bin_block_counts_and_extremes(n):
    """:func:`anatomy._bin_block`: the counts and extremes of each bin its quotients name
    (clamped to the last), exactly, and the θ2 extremes, for any order of the samples."""
    rng = np.random.default_rng(n)
    v1 = rng.uniform(0, 4, n)
    v3 = np.cumsum(rng.normal(0, 0.03, n)) % 4.0
    t2 = rng.uniform(0, math.pi, n)
    f1 = v1 * 36.0
    f3 = np.where(rng.random(n) < 0.05, 144.0, v3 * 36.0)
    n_ = np.zeros(288, dtype=np.int64)
    bins = np.empty((4, 144))
    bins[0::2], bins[1::2] = np.inf, -np.inf
    lo2, hi2 = anatomy._bin_block(v1, v3, t2, f1, f3, n, n_, bins[0], bins[1], bins[2], bins[3],
                                  np.inf, -np.inf)
    assert (lo2, hi2) == (t2.min(), t2.max())
    for v, f, counts, lo, hi in ((v1, f1, n_[:144], bins[0], bins[1]),
                                 (v3, f3, n_[144:], bins[2], bins[3])):
        j = np.minimum(f.astype(np.int64), 143)
        assert np.array_equal(counts, np.bincount(j, minlength=144))
        ref_lo, ref_hi = np.full(144, np.inf), np.full(144, -np.inf)
        np.minimum.at(ref_lo, j, v)
        np.maximum.at(ref_hi, j, v)
        assert np.array_equal(lo, ref_lo) and np.array_equal(hi, ref_hi)


@settings(max_examples=50, deadline=None)
@given(z=st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(
    lambda v: np.linalg.norm(v) > 1e-3))
def test_frame_from_z_is_rotation_with_z(z):
    z = np.array(z)
    assert np.allclose(kernels.frame_from_z(z), rotation_with_z(z), atol=1e-14)


def test_batch_and_tilt_objective_match_single_evaluations():
    rng = np.random.default_rng(0)
    th = np.column_stack([rng.uniform(-0.6, 0.6, 500), 1.5 + rng.normal(0, 0.05, 500),
                          rng.uniform(-0.4, 0.4, 500)])
    motion, _, _ = _motion_from_angles(th, 1, noise=0.3)
    w = Weights()
    tilts = rng.uniform(-1.5, 1.5, (30, 4))
    R_h, R_t = rotation_with_z(np.array([0, 0.3, 1.0])), rotation_with_z(np.array([1.0, 0, 0]))
    f = kernels.TiltObjective(motion, R_h, R_t, w)
    batch = f.batch(tilts)
    assert f.n_evals == 30
    axes = np.array([np.r_[tilt_to_axis(t[:2], R_h), tilt_to_axis(t[2:], R_t)] for t in tilts])
    direct = kernels.costs_of(motion, axes, w)
    ref = np.array([evaluate(motion, a[:3], a[3:], w).total for a in axes])
    assert np.allclose(batch, ref, rtol=TOL, atol=0)
    assert np.allclose(direct, ref, rtol=TOL, atol=0)
    assert f(tilts[3]) == pytest.approx(ref[3], rel=TOL)
    # the reconstruction-RMS flavour equals the numpy rms
    rms = kernels.costs_of(motion, axes[:5], w, method="recon3")
    assert np.allclose(rms, [evaluate(motion, a[:3], a[3:]).rms_mm for a in axes[:5]],
                       rtol=1e-7)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_two_dof_rms_matches_dense_reference(seed):
    from cmcfit.fitting.costs import two_dof_rms

    rng = np.random.default_rng(seed)
    th = np.column_stack([rng.uniform(-0.6, 0.6, 400), 1.5 + rng.normal(0, 0.08, 400),
                          rng.uniform(-0.4, 0.4, 400)])
    motion, zh, zt = _motion_from_angles(th, seed, noise=0.3)
    w = Weights()
    for a, b in ((zh, zt), (_unit(zh + 0.3 * rng.normal(size=3)),
                            _unit(zt + 0.3 * rng.normal(size=3)))):
        ref = two_dof_rms(motion, evaluate(motion, a, b, w))
        got = kernels.costs_of(motion, np.r_[a, b][None], w, method="recon2")[0]
        assert got == pytest.approx(ref, rel=1e-7)
        # θ2 varies, so the 2-DOF model fits worse than the 3-DOF one
        assert got > kernels.costs_of(motion, np.r_[a, b][None], w, method="recon3")[0]


def test_two_dof_rms_is_exact_when_theta2_is_constant():
    th = np.column_stack([np.linspace(-0.6, 0.6, 300), np.full(300, 1.4),
                          0.4 * np.sin(np.linspace(0, 12, 300))])
    motion, zh, zt = _motion_from_angles(th, 5)
    got = kernels.costs_of(motion, np.r_[zh, zt][None], Weights(), method="recon2")[0]
    assert got == pytest.approx(0.0, abs=1e-5)


@pytest.mark.parametrize("rank", [4, 3, 2, 1, 0])
def test_least_norm_is_numpys_minimum_norm_least_squares(rank):
    """The singular-system fallback of the location solves (one-sided Jacobi, written out in the
    kernels instead of numba's ``lstsq``) gives ``numpy.linalg.lstsq``'s minimum-norm solution,
    also when the system is rank-deficient."""
    rng = np.random.default_rng(rank)
    for n in (4, 5):
        for _ in range(20):
            X = rng.normal(size=(n, rank)) * rng.uniform(0.1, 100.0)
            A = X @ X.T  # symmetric, rank ``rank``, as the normal equations are
            r = rng.normal(size=n) * 10.0
            got = _common.least_norm.py_func(A, r)  # its arithmetic, without a compile
            ref = np.linalg.lstsq(A, r, rcond=None)[0]
            scale = max(np.linalg.norm(ref), 1e-300)
            assert np.linalg.norm(got - ref) <= 1e-9 * scale
