"""Typed results and options: what runs is what is written, seeds, the notebook view."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

import cmcfit
from cmcfit.fitting.fit import fit_hand, hand_seed, repetition_seeds
from cmcfit.fitting.motion import relative_motion
from cmcfit.fitting.search import SearchOptions
from cmcfit.model import FitResult
from cmcfit.simulate import PhantomOptions, random_hand, simulate_repetition


@pytest.fixture(scope="module")
def motions():
    rng = np.random.default_rng(3)
    hand = random_hand(rng)
    opts = PhantomOptions(n_samples=900)
    return [relative_motion(simulate_repetition(hand, rng, opts, source=f"rep{i}")[0]
                            .markers[:, :6], source=f"rep{i}") for i in (1, 2)]


def test_the_model_file_records_the_options_that_ran(motions):
    opts = SearchOptions(kind="paper", restarts=2, tol_x=1e-3, max_evals=120)
    # the anatomy search runs the restarts itself (a two-stage fit's repetition is polished
    # from the joint search's optima)
    result = fit_hand(motions[:1], options=opts, seed=4, method="anatomy")
    written = result.to_dict()["optimizer"]
    assert SearchOptions.from_dict(written) == opts
    assert written["tol_x"] == 1e-3 and written["max_evals"] == 120
    rep = result.repetitions[0]
    assert len(rep.restarts) == 2
    assert all(r.n_evals <= 120 + 5 for r in rep.restarts)  # Nelder-Mead stops within a step


def test_search_options_fill_the_tolerances_of_their_kind():
    assert (SearchOptions(kind="paper").tol_x, SearchOptions(kind="paper").max_evals) == \
        (1e-4, 800)
    assert (SearchOptions().tol_f, SearchOptions().max_evals) == (1e-9, 2000)
    with pytest.raises(ValueError, match="`tol_x` > 0"):
        SearchOptions(tol_x=0.0)


def test_constant_method_records_no_search(motions):
    result = fit_hand(motions, method="constant")
    assert result.optimizer.options.kind == "none"
    assert result.to_dict()["optimizer"]["restarts"] == 0
    assert FitResult.from_dict(result.to_dict()) == result


def test_a_generator_seed_is_one_draw_recorded_as_the_fit_seed(motions):
    a = fit_hand(motions[:1], options=SearchOptions(kind="paper", restarts=2),
                 seed=np.random.default_rng(9))
    s = hand_seed(np.random.default_rng(9))
    b = fit_hand(motions[:1], options=SearchOptions(kind="paper", restarts=2), seed=s)
    assert a.optimizer.seed == s
    assert a == b
    # the search that ran with repetition 0's seed: the joint one of a joint fit (the default
    # method's), else the repetition's own
    searched = a.joint.search if a.joint is not None else a.repetitions[0]
    assert searched.seed == repetition_seeds(s, 1)[0]
    with pytest.raises(TypeError, match="`seed`"):
        hand_seed(1.5)  # type: ignore[arg-type]


def test_a_one_repetition_hybrid_fit_reads_back_equal_despite_its_nans(motions):
    from cmcfit.io.results import json_bytes

    result = fit_hand(motions[:1], method="hybrid", seed=2)
    assert np.isnan(result.joint.checks.fe_apart_deg)  # one repetition: nothing to be apart
    back = FitResult.from_dict(json.loads(json_bytes(result.to_dict())))
    assert np.isnan(back.joint.checks.fe_apart_deg) and back == result


def test_results_read_back_and_compare_by_value(motions, tmp_path):
    result = fit_hand(motions, options=SearchOptions(kind="paper", restarts=2), seed=1)
    cmcfit.save_model(result, tmp_path / "m.json")
    back = FitResult.from_dict(json.loads((tmp_path / "m.json").read_text()))
    assert back == result and back.evaluation is None
    assert back.cross_validation.choice == result.cross_validation.choice
    assert back.repetitions[1].fe_axis == result.repetitions[1].fe_axis
    assert replace(back, skew_deg=back.skew_deg + 1) != result
    text = repr(result)
    assert len(text) < 1000 and "skew_deg=" in text and "\n" not in text


def test_a_model_file_that_lacks_a_key_is_refused_with_its_name(motions):
    data = fit_hand(motions[:1], method="constant").to_dict()
    del data["cross_validation"]
    with pytest.raises(cmcfit.InputError, match="x.json.*lacks the key 'cross_validation'"):
        FitResult.from_dict(data, source="x.json")


def test_prepare_returns_one_type(phantom_dir):
    out, truth = phantom_dir
    hand = truth["hands"][0]
    prepared = cmcfit.prepare(out / hand["trials"][0], marker_map=out / "protocol_right.toml")
    assert isinstance(prepared, cmcfit.Prepared)
    motion, report = prepared
    assert motion is prepared.motion and report.n_usable == motion.n
