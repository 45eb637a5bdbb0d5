"""The one refit (cmcfit.fitting.refit): the fit, a bootstrap replicate and a sensitivity draw
choose between two repetitions by the same rule, on a hand whose one repetition is
inadmissible (the published anatomy cost, cross-validated: the mode that chooses)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cmcfit import simulate
from cmcfit.fitting.costs import Admissible
from cmcfit.fitting.fit import fit_hand
from cmcfit.fitting.motion import relative_motion
from cmcfit.fitting.refit import Start, choose_repetition, refit
from cmcfit.fitting.search import SearchOptions
from cmcfit.fitting.spec import FitSpec
from cmcfit.options import Weights
from cmcfit.presets import DEFAULT
from cmcfit.sensitivity import _Job, _refit
from cmcfit.stats import line_angle_deg
from cmcfit.uncertainty import bootstrap

#: θ2 within 8° of 90°: the repetition with little pronation is admissible, the other is not.
ADMISSIBLE = Admissible(singularity_margin_deg=82.0)
OPTIONS = SearchOptions(admissible=ADMISSIBLE)


@pytest.fixture(scope="module")
def hand():
    rng = np.random.default_rng(3)
    truth = simulate.random_hand(rng)
    motions = []
    for i, sd in enumerate([0.3, 6.0]):
        o = simulate.PhantomOptions(n_samples=1200, ps_sd_deg=sd)
        markers = simulate.simulate_repetition(truth, rng, o)[0].markers[:, :6]
        motions.append(relative_motion(markers, source=f"rep{i + 1}"))
    return fit_hand(motions, seed=1, options=OPTIONS, method="anatomy"), motions


def _starts(result):
    return Start.from_fit(result.repetitions).warm


def test_the_hand_has_one_inadmissible_repetition_that_a_plain_argmin_would_pick(hand):
    result, _ = hand
    bad = [not rep.feasibility.admissible(ADMISSIBLE) for rep in result.repetitions]
    cv = np.array(result.cross_validation.cost)
    assert bad == [False, True]
    assert cv[1, 0] < cv[0, 1]  # the inadmissible answer cross-validates better
    assert result.cross_validation.choice == 0 == choose_repetition(cv, bad)
    assert choose_repetition(cv, [False, False]) == 1
    a, b = result.repetitions
    assert line_angle_deg(np.asarray(a.aa_axis), np.asarray(b.aa_axis)) > 2.0


def test_a_warm_refit_chooses_as_the_fit(hand):
    result, motions = hand
    found = refit(motions, Start(warm=_starts(result)), method="anatomy",
                  weights=result.weights, reference=result.reference, options=OPTIONS)
    assert found.choice == result.cross_validation.choice
    assert line_angle_deg(found.evaluation.zt, result.model.aa_axis) < 0.5


def test_a_bootstrap_replicate_chooses_as_the_fit(hand):
    result, motions = hand
    # blocks as long as the repetitions: every replicate is the data itself
    u = bootstrap(result, motions, n=2, block_samples=[m.n for m in motions], seed=0)
    assert u.n_failed == 0
    chosen = np.asarray(result.repetitions[0].aa_axis)
    other = np.asarray(result.repetitions[1].aa_axis)
    for zt in u.aa_axes:
        assert line_angle_deg(zt, result.model.aa_axis) < 0.5
        assert line_angle_deg(zt, chosen) < line_angle_deg(zt, other)


def test_a_sensitivity_draw_chooses_as_the_fit(hand):
    result, motions = hand
    job = _Job(task=SimpleNamespace(seed=1), starts=_starts(result),
               nominal_axes=(result.model.fe_axis, result.model.aa_axis), draws=(),
               start="warm")
    spec = FitSpec.build(method="anatomy", options=OPTIONS, seed=1, reference=DEFAULT)
    row = _refit(job, motions, spec.with_weights(Weights()))
    assert row["cv_choice"] == result.cross_validation.choice + 1
    assert row["aa_from_nominal_deg"] < 0.5


def test_start_and_mode_errors(hand):
    _, motions = hand
    with pytest.raises(ValueError, match="Expected one of `seeds`, `warm` or `axes`"):
        Start()
    with pytest.raises(ValueError, match="Expected one of `seeds`, `warm` or `axes`"):
        Start(seeds=(1, 2), warm=((), ()))
    with pytest.raises(ValueError, match="Expected `repetitions` in .*, got 'both'"):
        refit(motions, Start(seeds=(1, 2)), repetitions="both")
    with pytest.raises(ValueError, match="Expected 2 seeds, got 1"):
        refit(motions, Start(seeds=(1,)))
    with pytest.raises(ValueError, match="Expected given axes with the constant method"):
        refit(motions, Start(axes=DEFAULT), method="anatomy")
    with pytest.raises(ValueError, match="Expected at least one warm start"):
        refit(motions, Start(warm=((), ())))


@pytest.fixture(scope="module")
def hybrid_fit(hand):
    _, motions = hand
    return fit_hand(motions, seed=1, method="hybrid"), motions


def test_the_joint_answer_alone_is_the_joint_answer_of_the_whole_refit(hybrid_fit):
    """A bootstrap replicate asks a joint refit for its answer alone (answers=False): the same
    final axes, bit for bit, as the refit that also seeks each repetition's own answer."""
    from cmcfit.uncertainty import _resample

    result, motions = hybrid_fit
    rng = np.random.default_rng(7)
    resampled = [_resample(m, 100, rng) for m in motions]
    start = Start(warm=_starts(result))
    whole = refit(resampled, start, result.spec)
    alone = refit(resampled, start, result.spec, answers=False)
    assert result.spec.repetitions == "joint" and len(whole.answers) == 2
    assert alone.answers == () and alone.cv.shape == (0, 0)
    for key in ("zh", "zt", "theta", "ranges"):
        np.testing.assert_array_equal(getattr(alone.evaluation, key),
                                      getattr(whole.evaluation, key))
    assert alone.evaluation.loc.d_physical == whole.evaluation.loc.d_physical


def test_answers_false_is_ignored_where_the_answer_is_chosen_between_repetitions(hand):
    result, motions = hand
    found = refit(motions, Start(warm=_starts(result)), method="anatomy",
                  weights=result.weights, reference=result.reference, options=OPTIONS,
                  answers=False)
    assert len(found.answers) == 2 and found.choice == result.cross_validation.choice
