"""The two-stage estimator's numerical core (cmcfit.fitting.hybrid) and the second phantom."""

from __future__ import annotations

from dataclasses import replace
from functools import cache

import numpy as np
import pytest
from phantom_b import LEVELS_B, random_case, trials_of

from cmcfit import simulate
from cmcfit.api import prepare
from cmcfit.fitting.costs import Admissible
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
from cmcfit.options import Weights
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


@pytest.mark.slow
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


# --------------------------------------------------------------------------- wired into the fit


@cache
def _fit_hybrid():
    motions, _ = _exact()
    return fit_hand(motions, method="hybrid", seed=7)


def test_hybrid_fit_is_the_two_stage_answer_on_both_repetitions():
    truth = _exact()[1]
    fit = _fit_hybrid()
    assert fit.model.method == "hybrid" and fit.repetitions_mode == "joint"
    assert fit.objective.name == "recon2"
    j = fit.joint
    assert j is not None and j.checks is not None and j.stage1_fe_axis is not None
    assert line_angle_deg(fit.model.fe_axis, j.stage1_fe_axis) < 1e-9  # stage 2 keeps FE
    assert line_angle_deg(fit.model.aa_axis, truth.aa_axis) < 2.5
    assert line_angle_deg(fit.model.fe_axis, truth.fe_axis) < 2.5
    assert len(fit.repetitions) == 2  # each repetition's own two-stage answer
    assert j.checks.aa_to_two_dof_deg < 15 and fit.quality.verdict == "ok"
    assert j.checks.aa_apart_deg == pytest.approx(
        line_angle_deg(fit.repetitions[0].aa_axis, fit.repetitions[1].aa_axis), abs=1e-9)


def test_hybrid_model_file_round_trip_and_published_files_unchanged():
    from cmcfit.model import FitResult

    d = _fit_hybrid().to_dict()
    assert d["repetitions_mode"] == "joint" and set(d["joint"]) == {"search", "stage1", "checks"}
    back = FitResult.from_dict(d)
    assert back.joint is not None and back.joint.checks == _fit_hybrid().joint.checks
    assert back.to_dict() == d
    motions, _ = _exact()
    published = fit_hand(motions, method="recon2", seed=7).to_dict()
    assert "joint" not in published and "repetitions_mode" not in published


def test_two_dof_apart_reason():
    from cmcfit.fitting.verdict import QualityThresholds, assess_fit

    fit = _fit_hybrid()
    q = assess_fit(fit, None, QualityThresholds(two_dof_apart_deg=0.0))
    assert "two_dof_apart" in q.codes and q.verdict == "warning"
    assert "2-DOF reconstruction over both axes" in q.reasons[q.codes.index("two_dof_apart")].message


@pytest.mark.slow
def test_joint_anatomy_is_the_joint_search():
    from cmcfit.fitting.refit import repetition_seeds

    motions, _ = _exact()
    fit = fit_hand(motions, method="anatomy", seed=7, repetitions="joint")
    s = joint_search(motions, seed=repetition_seeds(7, 2)[0])
    assert line_angle_deg(fit.model.fe_axis, s.zh) < 1e-9
    assert line_angle_deg(fit.model.aa_axis, s.zt) < 1e-9
    assert fit.repetitions_mode == "joint" and fit.joint.checks is None
    assert fit.joint.search.search_cost == s.cost


@pytest.mark.slow
def test_hybrid_cross_validated_keeps_one_repetitions_answer():
    motions, _ = _exact()
    fit = fit_hand(motions, method="hybrid", seed=7, repetitions="cross-validate")
    assert fit.joint is None and fit.repetitions_mode == "cross-validate"
    kept = fit.repetitions[fit.cross_validation.choice]
    assert line_angle_deg(fit.model.aa_axis, kept.aa_axis) < 1e-9
    assert fit.cross_validation.cost_function == "recon2"


def test_constant_cannot_be_joint():
    from cmcfit.fitting.refit import Start, refit

    motions = _exact()[0]
    with pytest.raises(ValueError, match="'cross-validate' with the constant method"):
        refit(motions, Start(seeds=(1, 2), axes=DEFAULT), method="constant",
              repetitions="joint")
    with pytest.raises(ValueError, match="Expected `repetitions` in"):
        fit_hand(motions, method="anatomy", repetitions="both")  # type: ignore[arg-type]


@pytest.mark.slow
def test_hybrid_bootstrap_refits_jointly():
    from cmcfit.uncertainty import bootstrap

    motions, _ = _exact()
    u = bootstrap(_fit_hybrid(), motions, n=3, block_samples=[100, 100], seed=1)
    assert u.n - u.n_failed == 3 and np.isfinite(u.fe.half_angle_deg)


def test_paired_rows_against_the_best_published_approach():
    from cmcfit.validation import PAIRED_COLUMNS, paired_rows

    rows = []
    for h in range(4):
        for a, fe, aa in (("anatomy", 2.0, 20.0), ("recon2", 5.0, 6.0), ("hybrid", 1.0, 5.0)):
            rows.append({"level": "default", "hand": h, "approach": a,
                         "fe_axis_err_deg": fe + h, "aa_axis_err_deg": aa + h})
    (p,) = paired_rows(rows)
    assert tuple(p) == PAIRED_COLUMNS
    assert p["FE vs"] == "anatomy" and p["FE diff mean deg"] == pytest.approx(-1.0)
    assert p["AA vs"] == "recon2" and p["AA diff mean deg"] == pytest.approx(-1.0)
    assert p["AA diff 95% CI deg"] == "[-1.0, -1.0]"


def test_cli_constant_joint_is_a_usage_error(tmp_path):
    from click.testing import CliRunner

    from cmcfit.cli.fit import fit

    trial = tmp_path / "rep1.trc"
    trial.write_text("x")
    r = CliRunner().invoke(fit, [str(trial), "--method", "constant", "--repetitions", "joint"])
    assert r.exit_code == 2
    assert "--repetitions joint needs a search method" in r.output
    assert not list(tmp_path.glob("*.json"))
