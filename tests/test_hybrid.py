"""The two-stage estimator's numerical core (cmcfit.fitting.hybrid) and the second phantom."""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pytest
from phantom_b import LEVELS_B, random_case, trials_of

from cmcfit import simulate
from cmcfit.api import prepare
from cmcfit.fitting.costs import Admissible, Weights
from cmcfit.fitting.fit import fit_hand
from cmcfit.fitting.hybrid import (
    _FixedFE,
    hybrid_diagnostics,
    joint_search,
    line_angle_deg,
    search_aa_axis,
    two_stage,
)
from cmcfit.fitting.kernels import TiltObjective, costs_of
from cmcfit.fitting.motion import concatenate, relative_motion
from cmcfit.fitting.search import SearchOptions, axis_to_tilt, hemisphere_tilts, search_axes
from cmcfit.joint import rotation_with_z
from cmcfit.presets import DEFAULT


@cache
def _exact():
    """Two exact repetitions (1500 samples) of one cmcfit phantom hand, and its truth."""
    rng = np.random.default_rng(np.random.SeedSequence([0, 1]))
    hand = simulate.random_hand(rng)
    opt = simulate.PhantomOptions.noiseless(n_samples=1500)
    motions = []
    for r in range(2):
        trial, _ = simulate.simulate_repetition(hand, rng, opt, source=f"rep{r + 1}")
        motions.append(relative_motion(trial.markers[:, :6], source=trial.source))
    return motions, hand.model


@cache
def _two_stage():
    motions, _ = _exact()
    return two_stage(motions, seed=3)


def test_joint_search_is_the_search_on_the_joined_samples():
    """Stage 1 of the two-stage search is the joint search, which is the search on the joined
    samples."""
    motions, _ = _exact()
    a = joint_search(motions, seed=3)
    b = _two_stage().stage1
    assert np.array_equal(a.zh, b.zh) and np.array_equal(a.zt, b.zt) and a.cost == b.cost
    assert a.n_evals == b.n_evals and concatenate(motions).n == 2 * motions[0].n


def test_joint_search_needs_a_repetition():
    with pytest.raises(ValueError, match="at least one repetition"):
        joint_search([])


def test_fixed_fe_objective_is_the_four_d_objective():
    motions, _ = _exact()
    R_h, R_t = rotation_with_z(DEFAULT.fe_hand), rotation_with_z(DEFAULT.aa_thumb)
    f4 = TiltObjective(motions[0], R_h, R_t, Weights(), "recon2", Admissible())
    th = np.array([0.1, -0.2])
    f2 = _FixedFE(TiltObjective(motions[0], R_h, R_t, Weights(), "recon2", Admissible()), th)
    tt = hemisphere_tilts(7)
    assert np.array_equal(f2.batch(tt), f4.batch(np.hstack([np.tile(th, (7, 1)), tt])))
    assert f2(tt[2]) == f4(np.concatenate([th, tt[2]]))
    assert f2.n_evals == 8


def test_stage2_keeps_the_fe_axis_and_beats_a_dense_grid():
    """Stage 2 fixes the FE axis, and its 2-DOF RMS is not above the best of a dense covering of
    the AA hemisphere on all samples (the benchmark's reference, smaller)."""
    s = _two_stage()
    motion = concatenate(_exact()[0])
    assert np.array_equal(s.stage2.zh, s.stage1.zh / np.linalg.norm(s.stage1.zh))
    R_t = rotation_with_z(DEFAULT.aa_thumb)
    from cmcfit.fitting.search import tilt_to_axis

    zt = tilt_to_axis(hemisphere_tilts(1500), R_t)
    axes = np.hstack([np.tile(s.zh, (zt.shape[0], 1)), zt])
    grid = costs_of(motion, axes, Weights(), "recon2")
    assert s.stage2.cost <= grid.min() * (1 + 1e-9)
    again = costs_of(motion, np.concatenate([s.zh, s.zt])[None], Weights(), "recon2")[0]
    assert s.stage2.cost == pytest.approx(again, rel=1e-12)
    assert s.stage2.feasibility.admissible(Admissible())
    assert s.stage2.search == "aa" and s.stage2.n_coarse == 300


def test_two_stage_removes_the_anatomy_bias_on_exact_data():
    """On exact data the anatomy cost turns the AA axis (here about 26°); stage 2 does not."""
    truth = _exact()[1]
    s = _two_stage()
    assert line_angle_deg(s.stage1.zt, truth.aa_axis) > 15
    assert line_angle_deg(s.zt, truth.aa_axis) < 2.5
    assert line_angle_deg(s.zh, truth.fe_axis) < 2.5


def test_stage2_same_seed_same_bits_and_options_respected():
    motions, _ = _exact()
    m = motions[0]
    zh = _two_stage().zh
    a = search_aa_axis(m, zh, seed=5, grid=60, polish=2)
    b = search_aa_axis(m, zh, seed=5, grid=60, polish=2)
    assert np.array_equal(a.zt, b.zt) and a.cost == b.cost and a.n_evals == b.n_evals
    assert len(a.restarts) <= 2 and a.n_coarse == 60
    assert all(r.tilt.shape == (4,) for r in a.restarts)
    assert np.allclose(a.restarts[0].tilt[:2], axis_to_tilt(zh, rotation_with_z(DEFAULT.fe_hand)))
    p = search_aa_axis(m, zh, seed=5, grid=60, polish=2,
                       options=SearchOptions(kind="paper", restarts=1))
    assert np.array_equal(p.zt, a.zt)  # stage 2 is a covering whatever stage 1's search


@pytest.mark.parametrize(("grid", "polish"), [(0, 2), (10, 0)])
def test_stage2_rejects_empty_coverings(grid, polish):
    motions, _ = _exact()
    with pytest.raises(ValueError, match="`grid` and `polish` >= 1"):
        search_aa_axis(motions[0], np.array([0.0, 0.0, 1.0]), grid=grid, polish=polish)


def test_as_search_carries_both_stages():
    s = _two_stage()
    r = s.as_search()
    assert np.array_equal(r.zt, s.stage2.zt) and r.cost == s.stage2.cost
    assert r.n_evals == s.stage1.n_evals + s.stage2.n_evals
    assert len(r.restarts) == len(s.stage1.restarts) + len(s.stage2.restarts)
    assert r.search == "global+aa" and r.seed == s.stage1.seed


@pytest.mark.slow
def test_diagnostics_reuse_the_repetition_searches():
    motions, _ = _exact()
    s = _two_stage()
    seeds = [11, 12]
    d = hybrid_diagnostics(motions, s, seeds=seeds, recon2_seed=1)
    own = [search_axes(m, seed=q) for m, q in zip(motions, seeds)]
    e = hybrid_diagnostics(motions, s, seeds=seeds, recon2_seed=1, repetition_stage1=own)
    assert d.aa_apart_deg == e.aa_apart_deg and d.fe_apart_deg == e.fe_apart_deg
    assert d.aa_to_recon2_deg == line_angle_deg(s.zt, d.recon2.zt)
    assert d.aa_to_recon2_deg < 15 and d.aa_apart_deg < 10 and len(d.repetitions) == 2
    one = hybrid_diagnostics(motions[:1], two_stage(motions[:1]), seeds=[0])
    assert np.isnan(one.aa_apart_deg) and len(one.repetitions) == 1


# --------------------------------------------------------------------------- the second phantom


def test_phantom_b_is_deterministic_and_has_gaps():
    opt = replace(LEVELS_B["default"], n_samples=600)
    a = random_case(np.random.default_rng(3), opt)
    b = random_case(np.random.default_rng(3), opt)
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a.markers, b.markers))
    lost = np.mean(~np.all(np.isfinite(a.markers[0]), axis=(1, 2)))
    assert 0.02 <= lost < 0.1
    assert a.markers[0].shape == (600, 6, 3)


@pytest.mark.slow
def test_phantom_b_truth_is_what_an_exact_fit_recovers():
    """On exact data the 3-DOF reconstruction recovers this generator's truth (it is the
    paper's joint model): the truth is computed in cmcfit's conventions."""
    case = random_case(np.random.default_rng(5), replace(LEVELS_B["exact"], n_samples=1500))
    motions = [prepare(t).motion for t in trials_of(case)]
    fit = fit_hand(motions, method="recon3", seed=0)
    t = case.truth
    assert line_angle_deg(fit.model.fe_axis, t["fe_axis"]) < 0.05
    assert line_angle_deg(fit.model.aa_axis, t["aa_axis"]) < 0.05
    assert fit.model.d_mm == pytest.approx(t["d_mm"], abs=0.02)
    # the truth's skew is over every sample, the static ends included (as for cmcfit's phantom
    # in the validation); the fit sees the samples left after the static ends are clipped
    assert fit.skew_deg == pytest.approx(t["skew_deg"], abs=1.0)


@pytest.mark.slow
def test_warm_diagnostics_find_the_same_answers_on_exact_data():
    """The cheap diagnostics (polishes from the answer and from the joint optima) agree with
    the full searches on exact data: the repetitions' own answers and the 2-DOF axes."""
    motions, truth = _exact()
    s = _two_stage()
    d = hybrid_diagnostics(motions, s, seeds=[11, 12], mode="warm")
    assert d.recon2.search == "warm" and d.aa_to_recon2_deg < 2.0
    assert all(r.stage1.search == "warm" for r in d.repetitions)
    for r in d.repetitions:
        assert line_angle_deg(r.zt, truth.aa_axis) < 5.0
        assert line_angle_deg(r.zh, truth.fe_axis) < 5.0


def test_diagnostics_reject_an_unknown_mode():
    motions, _ = _exact()
    with pytest.raises(ValueError, match="`mode` 'search' or 'warm'"):
        hybrid_diagnostics(motions, _two_stage(), mode="fast")
