"""Ranges as shortest arcs and the admissible set (docs/admissible.md): the numpy reference, the
kernels against it (1e-9), the search objective, the literal published problem (its searches'
results to 1e-12), and the searches over the set on phantom data."""

from __future__ import annotations

import json
import math
import sys
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from cmcfit import simulate
from cmcfit.fitting import kernels
from cmcfit.fitting.costs import Admissible, Feasibility, angle_range, arc_range, evaluate
from cmcfit.fitting.motion import RelativeMotion, relative_motion
from cmcfit.fitting.search import (
    SearchOptions,
    feasibility_of,
    into_hemisphere,
    search_axes,
    tilt_to_axis,
)
from cmcfit.joint import mode_5deg, rotation_with_z, wrap_angle
from cmcfit.names import INFEASIBLE
from cmcfit.options import Weights
from cmcfit.presets import DEFAULT
from cmcfit.reproducibility import compare_models

DATA = Path(__file__).resolve().parent / "data"
TOL = 1e-9
HALF_BIN = math.radians(2.5)


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _largest_gap(a):
    s = np.sort(a)
    return max(float(np.max(np.diff(s), initial=0.0)), float(s[0] + 2 * np.pi - s[-1]))


def _mode_centred(a):
    return angle_range(wrap_angle(a - mode_5deg(a)))


# ------------------------------------------------------------------ the reference (numpy)


def test_arc_range_examples():
    deg = np.radians
    assert arc_range(deg(np.array([170.0, -170.0, 175.0]))) == pytest.approx(deg(20.0))
    assert arc_range(deg(np.array([-30.0, 40.0]))) == pytest.approx(deg(70.0))
    assert arc_range(np.array([0.3])) == 0.0
    # three points 120° apart: the largest gap is 120°, the arc 240°
    assert arc_range(deg(np.array([0.0, 120.0, -120.0]))) == pytest.approx(deg(240.0))


@settings(max_examples=200)
@given(centre=st.floats(-np.pi, np.pi), width=st.floats(0.0, np.radians(174.9)),
       n=st.integers(2, 300), seed=st.integers(0, 2**31 - 1))
def test_arc_equals_the_mode_centred_range_below_180(centre, width, n, seed):
    """Any samples whose mode-centred range is below 180° − 5° have that range as their arc."""
    rng = np.random.default_rng(seed)
    a = wrap_angle(centre + width * (rng.random(n) - 0.5))
    mc = _mode_centred(a)
    if mc < np.radians(175.0):
        assert arc_range(a) == pytest.approx(mc, abs=1e-12)
    assert arc_range(a) <= mc + 1e-12  # the arc is never longer than the mode-centred range


def test_arc_is_shorter_where_the_mode_cut_falls_inside_the_data():
    """The needle's mechanism: samples spanning 203° whose mode-centred range reads ~357°."""
    rng = np.random.default_rng(1)
    # most samples round 0°, a sparse tail reaching +203° (wrapping past 180°)
    a = np.concatenate([rng.normal(0, 0.1, 500), np.radians(rng.uniform(-10, 193, 60))])
    a = wrap_angle(a)
    assert np.degrees(arc_range(a)) == pytest.approx(np.degrees(2 * np.pi - _largest_gap(a)))
    assert np.degrees(arc_range(a)) < 215
    assert np.degrees(_mode_centred(a)) > 340


# ------------------------------------------------------------------ kernels vs reference


def _random_motion(seed, n, spread):
    """Random rotations round one orientation (``spread`` radians of rotation vector)."""
    rng = np.random.default_rng(seed)
    R0 = Rotation.random(random_state=rng)
    R = (R0 * Rotation.from_rotvec(rng.normal(0, spread, (n, 3)))).as_matrix()
    P = rng.normal(0, 30, (n, 3, 3))
    return RelativeMotion.from_arrays(R, P), rng


@settings(max_examples=60)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(20, 600),
       spread=st.sampled_from([0.2, 0.6, 1.2, 2.5]))
def test_kernel_arcs_and_facts_match_the_reference(seed, n, spread):
    motion, rng = _random_motion(seed, n, spread)
    zh, zt = _unit(rng.normal(size=3)), _unit(rng.normal(size=3))
    w = Weights()
    k = kernels.cost_terms(motion, zh, zt, w)
    ev = evaluate(motion, zh, zt, w)
    f = ev.feasibility
    for key, ref, theta in (("fe_arc", f.fe_arc, ev.theta[:, 0]), ("aa_arc", f.aa_arc,
                                                                   ev.theta[:, 2])):
        if _largest_gap(theta) > HALF_BIN + 1e-12:
            assert k[key] == pytest.approx(ref, abs=TOL)
        else:  # (near) full circle: an upper bound at most one half-bin long
            assert ref - 1e-12 <= k[key] <= ref + HALF_BIN + 1e-12
            assert k[key] >= np.radians(357.5) - 1e-12
    assert k["fe_mode_range"] == pytest.approx(f.fe_mode_range, abs=TOL)
    assert k["aa_mode_range"] == pytest.approx(f.aa_mode_range, abs=TOL)
    assert k["t2_min"] == pytest.approx(f.theta2_min, abs=TOL)
    assert k["t2_max"] == pytest.approx(f.theta2_max, abs=TOL)
    # the costs, both ways of measuring the ranges
    lit = evaluate(motion, zh, zt, w, arc=False)
    assert k["total_literal"] == pytest.approx(lit.total, rel=TOL)
    assert kernels.cost_terms(motion, zh, zt, w, arc=False)["total"] == pytest.approx(
        lit.total, rel=TOL)
    if min(_largest_gap(ev.theta[:, 0]), _largest_gap(ev.theta[:, 2])) > HALF_BIN:
        assert k["total"] == pytest.approx(ev.total, rel=TOL)


@pytest.mark.slow
def test_kernel_arcs_when_samples_fill_the_circle():
    """θ1 all the way round: the kernel's arc is within one half-bin of 360°, never below the
    exact arc (both far outside the admissible set)."""
    n = 2000
    th = np.column_stack([np.linspace(-np.pi, np.pi, n, endpoint=False), np.full(n, 1.4),
                          0.3 * np.sin(np.linspace(0, 20, n))])
    R_h = rotation_with_z(_unit([0.2, 0.1, 1.0]))
    R_t = rotation_with_z(_unit([1.0, 0.3, 0.2])).T
    from cmcfit.joint import dh_rotation

    R = R_h @ dh_rotation(th) @ R_t
    motion = RelativeMotion.from_arrays(R, np.random.default_rng(0).normal(0, 20, (n, 3, 3)))
    k = kernels.cost_terms(motion, R_h[:, 2], R_t[2], Weights())
    exact = evaluate(motion, R_h[:, 2], R_t[2]).feasibility.fe_arc
    assert np.degrees(exact) > 359.5
    assert exact - 1e-12 <= k["fe_arc"] <= 2 * np.pi + 1e-12


def test_literal_kernel_is_the_published_cost():
    """With arc=False the kernel computes the mode-centred ranges of before (its result equals
    the numpy literal cost to 1e-9 and, on the golden file's searches, to 1e-12)."""
    motion, rng = _random_motion(3, 800, 1.2)
    w = Weights()
    axes = rng.normal(size=(50, 6))
    got = kernels.costs_of(motion, axes, w, arc=False)
    ref = [evaluate(motion, a[:3], a[3:], w, arc=False).total for a in axes]
    assert np.allclose(got, ref, rtol=TOL, atol=0)


# ------------------------------------------------------------------ the search objective


def _joint_motion(seed, n=1500):
    """Exact joint motion (θ1 ±34°, θ2 86 ± 3°, θ3 ±23°) with noise, and its true axes."""
    from cmcfit.joint import forward

    rng = np.random.default_rng(seed)
    th = np.column_stack([rng.uniform(-0.6, 0.6, n), 1.5 + rng.normal(0, 0.05, n),
                          rng.uniform(-0.4, 0.4, n)])
    R_h = Rotation.random(random_state=rng).as_matrix()
    R_t = Rotation.random(random_state=rng).as_matrix()
    pts = rng.normal(0, 20, (3, 3))
    R, _ = forward(th, R_h, rng.normal(0, 20, 3), R_t, pts[0], 4.0)
    P = np.stack([forward(th, R_h, np.zeros(3), R_t, pts[i], 4.0)[1] for i in range(3)], axis=1)
    P = P + 0.2 * rng.normal(size=P.shape)
    return RelativeMotion.from_arrays(R, P), R_h[:, 2], R_t[2], rng


def test_objective_is_the_cost_inside_the_set_and_ranks_violations_above():
    motion, zh, zt, rng = _joint_motion(5)
    w = Weights()
    adm = Admissible(max_range_deg=100.0, singularity_margin_deg=10.0)
    R_h, R_t = rotation_with_z(zh), rotation_with_z(zt)
    f = kernels.TiltObjective(motion, R_h, R_t, w, "anatomy", adm)
    tilts = rng.uniform(-0.8, 0.8, (300, 4))
    obj = f.batch(tilts)
    axes = np.array([np.r_[tilt_to_axis(t[:2], R_h), tilt_to_axis(t[2:], R_t)] for t in tilts])
    cost = kernels.costs_of(motion, axes, w)
    inside = obj < INFEASIBLE
    assert 0 < inside.sum() < len(tilts)  # both kinds are present
    # untouched inside the set (to rounding: the kernel turns tilts into axes itself)
    assert np.allclose(obj[inside], cost[inside], rtol=1e-12, atol=0)
    assert obj[~inside].min() > np.max(cost[inside])
    for i in np.flatnonzero(~inside)[:20]:
        fz = feasibility_of(motion, axes[i, :3], axes[i, 3:])
        assert not fz.admissible(adm)
        assert obj[i] - INFEASIBLE == pytest.approx(sum(fz.violations(adm).values()),
                                                            rel=1e-6)
    for i in np.flatnonzero(inside)[:20]:
        assert feasibility_of(motion, axes[i, :3], axes[i, 3:]).admissible(adm)
    # the literal objective: mode-centred, no constraint
    g = kernels.TiltObjective(motion, R_h, R_t, w, "anatomy", adm, literal=True)
    assert np.allclose(g.batch(tilts), kernels.costs_of(motion, axes, w, arc=False), rtol=1e-12,
                       atol=0)
    assert f.best_literal == pytest.approx(g.batch(tilts).min())


def test_admissible_settings_are_checked():
    with pytest.raises(ValueError, match="max_range_deg"):
        Admissible(max_range_deg=0.0)
    with pytest.raises(ValueError, match="singularity_margin_deg"):
        Admissible(singularity_margin_deg=90.0)
    a = Admissible(max_range_deg=170.0, singularity_margin_deg=5.0)
    assert Admissible.from_dict(a.to_dict()) == a
    f = Feasibility(1.0, 2.0, 1.0, 2.0, 0.5, 2.5)
    back = Feasibility.from_dict(f.to_dict())
    for k in f.__dataclass_fields__:
        assert getattr(back, k) == pytest.approx(getattr(f, k), abs=1e-12)
    assert f.to_dict()["fe_arc_deg"] == pytest.approx(np.degrees(1.0))


def _as_result(row: dict) -> dict:
    """A row of published_search.json (floats as ``float.hex``) as the numbers of a result, under
    the names :func:`cmcfit.reproducibility.compare_models` knows: the axes, the search's cost,
    the cost terms (relative to their total) and the ranges in degrees; the evaluation count is
    the search's route, not its answer. The axes are lines: each as the vector in its reference's
    hemisphere, as a search reports them now (the file's code reported the vector where
    Nelder–Mead stopped)."""
    hx = float.fromhex
    zh = into_hemisphere(np.array([hx(v) for v in row["zh"]]), DEFAULT.fe_hand)
    zt = into_hemisphere(np.array([hx(v) for v in row["zt"]]), DEFAULT.aa_thumb)
    return {"repetition": row["repetition"], "search": row["search"],
            "zh": zh.tolist(), "zt": zt.tolist(),
            "search_cost": hx(row["cost"]), "n_basins": row["n_basins"],
            "cost": {k: hx(v) for k, v in row["terms"].items()},
            "rom_deg": [math.degrees(hx(v)) for v in row["rom"]]}


def test_admissible_off_reproduces_the_published_search():
    """tests/data/published/published_search.json holds both searches' results computed by the
    code before the admissible set (commit bbff66f); admissible off must give the same results
    within the reproducibility contract (docs/reproducibility.md): the same axes, costs, ranges
    and basins to the contract's tolerances. The file was written on another machine; the
    evaluation counts (the route of the search) are not compared."""
    sys.path.insert(0, str(DATA / "published"))
    try:
        import make_published
    finally:
        sys.path.pop(0)
    ref = json.loads((DATA / "published" / "published_search.json").read_text())
    got = make_published.main({"admissible": Admissible(enabled=False)}, {"arc": False})
    assert len(got["rows"]) == len(ref["rows"])
    for a, b in zip(got["rows"], ref["rows"]):
        breaches = compare_models(_as_result(a), _as_result(b))
        assert not breaches, [str(x) for x in breaches]


# ------------------------------------------------------------------ searches on phantoms


@cache
def _hard_phantom():
    """A phantom repetition whose literal minimum is degenerate (benchmarks/bench_search.py,
    set ``hard``, repetition 1: θ2 reaches 0°, FE 'range' 356° mode-centred)."""
    rng = np.random.default_rng(100)
    hand = simulate.random_hand(rng)
    opt = simulate.PhantomOptions(n_samples=4500, sta_mm=1.5, noise_mm=0.5)
    trial, _ = simulate.simulate_repetition(hand, rng, opt, source="hand100-rep1")
    return relative_motion(trial.markers[:, :6], source=trial.source)


@pytest.mark.slow
def test_search_over_the_set_rejects_the_degenerate_literal_minimum():
    motion = _hard_phantom()
    res = search_axes(motion, seed=0)
    adm = Admissible()
    assert res.feasibility is not None and res.feasibility.admissible(adm)
    # the answer's cost is the published one (its ranges are below 180°)
    ev = evaluate(motion, res.zh, res.zt, arc=False)
    assert ev.total == pytest.approx(res.cost, rel=1e-9)
    lit = res.literal
    assert lit is not None and lit.degenerate and lit.cost < res.cost
    assert lit.violations and lit.below_by == pytest.approx(res.cost - lit.cost)
    assert "θ2" in lit.reason or "range" in lit.reason
    assert res.literal_time_s < res.elapsed_s
    # the literal problem, as published, lands outside the set
    off = search_axes(motion, seed=0, options=SearchOptions(admissible=Admissible(enabled=False)))
    assert off.cost < res.cost
    assert not feasibility_of(motion, off.zh, off.zt).admissible(adm)
    assert off.literal is None


@pytest.mark.parametrize("search,method", [("global", "anatomy"), ("paper", "anatomy"),
                                           ("global", "recon3"), ("global", "recon2")])
def test_both_searches_stay_inside_the_set(search, method):
    rng = np.random.default_rng(11)
    hand = simulate.random_hand(rng)
    trial, _ = simulate.simulate_repetition(hand, rng, simulate.PhantomOptions(n_samples=1200))
    motion = relative_motion(trial.markers[:, :6])
    adm = Admissible(max_range_deg=150.0, singularity_margin_deg=20.0)
    res = search_axes(motion, options=SearchOptions(kind=search, admissible=adm), method=method,
                      seed=2)
    assert res.feasibility.admissible(adm)
    assert res.admissible == adm
    assert res.optima and res.optima[0].cost == pytest.approx(res.cost)
    for o in res.optima:
        assert feasibility_of(motion, o.zh, o.zt).admissible(adm) or o.cost >= INFEASIBLE
