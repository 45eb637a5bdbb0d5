"""The fit's spec (cmcfit.fitting.spec.FitSpec) and the method registry
(cmcfit.fitting.methods): built and checked once, frozen, in kernel units, recorded by the model
file; the bootstrap prepares its trials by the fit's spec."""

from __future__ import annotations

import dataclasses
import math

import pytest

from cmcfit.fitting.methods import REGISTRY, FitMethod, method_of
from cmcfit.fitting.spec import FitSpec
from cmcfit.names import DEFAULT_METHOD, METHODS
from cmcfit.options import Admissible, KernelWeights, SearchOptions, Weights
from cmcfit.presets import COONEY
from cmcfit.results import QualityThresholds


def test_the_registry_holds_every_method_once():
    assert tuple(REGISTRY) == METHODS
    for name, how in REGISTRY.items():
        assert isinstance(how, FitMethod) and how.name == name
        assert method_of(name) is how is method_of(how)
    assert REGISTRY["hybrid"].repetitions == "joint"
    assert {n for n, m in REGISTRY.items() if not m.searches} == {"constant"}
    with pytest.raises(ValueError, match=r"Expected `method` in .*, got 'anatomie'"):
        method_of("anatomie")


def test_a_method_pickles_as_its_registry_entry():
    import pickle

    for how in REGISTRY.values():
        assert pickle.loads(pickle.dumps(how)) is how


def test_the_spec_is_frozen_and_fills_the_defaults_once():
    spec = FitSpec.build()
    assert DEFAULT_METHOD == "hybrid" and spec.method is REGISTRY[DEFAULT_METHOD]
    assert spec.weights == Weights() and spec.options == SearchOptions()
    assert spec.thresholds == QualityThresholds() and spec.seed == 0
    assert spec.repetitions == "joint" and spec.constant_axes is COONEY
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.seed = 1  # type: ignore[misc]
    # the published anatomy cost is one argument away, cross-validated as published
    assert FitSpec.build(method="anatomy").repetitions == "cross-validate"
    assert FitSpec.build(method="anatomy", repetitions="each").repetitions == "cross-validate"
    const = FitSpec.build(method="constant", options=SearchOptions(
        admissible=Admissible(max_range_deg=150.0)))
    assert const.options.kind == "none" and const.admissible.max_range_deg == 150.0


def test_the_spec_carries_the_weights_in_kernel_units():
    spec = FitSpec.build(weights=Weights(sigma_ps_deg=4.0, mu_d_mm=3, sigma_d_mm=6.0))
    assert spec.kernel_weights == KernelWeights(math.radians(4.0), 3.0, 6.0)
    assert spec.kernel_weights.kernel is spec.kernel_weights
    assert isinstance(spec.kernel_weights.mu_d_mm, float)
    assert spec.with_weights(Weights()).kernel_weights == Weights().kernel


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"method": "nope"}, r"Expected `method` in"),
    ({"repetitions": "both"}, r"Expected `repetitions` in .*, got 'both'"),
    ({"method": "constant", "repetitions": "joint"},
     r"'cross-validate' with the constant method: `repetitions` joint needs a search method"),
    ({"constant_axes": COONEY}, r"`constant_axes` only with a method that does not search"),
    ({"options": SearchOptions(), "search": "paper"}, r"Give `options` or `search`/`restarts`"),
])
def test_a_bad_spec_is_refused_when_built(kwargs, match):
    with pytest.raises(ValueError, match=match):
        FitSpec.build(**kwargs)


def test_a_spec_of_the_wrong_types_is_refused():
    good = FitSpec.build(method="anatomy")  # cross-validated: the search is what `constant` refuses
    with pytest.raises(TypeError, match="Expected `weights` a Weights, got dict"):
        dataclasses.replace(good, weights={"sigma_ps_deg": 5.0})
    with pytest.raises(ValueError, match="Expected the search of the constant method"):
        dataclasses.replace(good, method=REGISTRY["constant"])


def test_the_api_takes_a_spec_or_its_arguments_not_both(phantom_dir):
    from cmcfit.api import fit_hand

    out, truth = phantom_dir
    hand = truth["hands"][0]
    with pytest.raises(ValueError, match=r"Give `spec` or the settings it holds \(seed\)"):
        fit_hand([out / t for t in hand["trials"]], spec=FitSpec.build(), seed=3)


def test_the_cli_refuses_constant_axes_with_a_search_in_one_line(tmp_path):
    from click.testing import CliRunner

    from cmcfit.cli.fit import fit

    trial = tmp_path / "rep1.trc"
    trial.write_text("x")
    r = CliRunner().invoke(fit, [str(trial), "--constant-fe", "1,0,0"])
    assert r.exit_code == 2
    assert "--constant-fe/--constant-aa only with a method that does not search" in r.output
    assert "Traceback" not in r.output


@pytest.fixture(scope="module")
def turned(phantom_dir):
    """A right hand fitted with a turn threshold that drops samples the default keeps."""
    from cmcfit.api import fit_hand
    from cmcfit.io import resolve_map

    out, truth = phantom_dir
    hand = next(h for h in truth["hands"] if h["side"] == "right")
    trials = [out / t for t in hand["trials"]]
    mm = resolve_map(out / "protocol_right.toml")
    th = QualityThresholds(max_turn_deg=0.5)
    return fit_hand(trials, marker_map=mm, thresholds=th, seed=2), trials, mm


def test_the_model_file_records_the_spec_it_ran_with(turned):
    from cmcfit.model import FitResult

    result, _, _ = turned
    spec = result.spec
    back = FitSpec.from_result(FitResult.from_dict(result.to_dict()),
                               thresholds=spec.thresholds)
    for name in ("method", "weights", "options", "thresholds", "conditioning", "seed",
                 "repetitions"):
        assert getattr(back, name) == getattr(spec, name), name
    assert back.reference.to_dict() == spec.reference.to_dict()
    assert back.kernel_weights == spec.kernel_weights


def test_the_bootstrap_resamples_the_fits_own_samples(turned, monkeypatch):
    """With a non-default ``max_turn_deg`` the replicates see exactly the samples the fit kept
    (the trials were once prepared again with the default thresholds)."""
    import cmcfit.uncertainty as unc
    from cmcfit.api import prepare

    result, trials, mm = turned
    seen = {}

    def capture(res, motions, **kw):
        seen["motions"] = motions
        return "done"

    monkeypatch.setattr(unc, "bootstrap", capture)
    assert unc.bootstrap_trials(result, trials, marker_map=mm, n=2) == "done"
    kept = [rep.n_samples for rep in result.repetitions]
    assert [m.n for m in seen["motions"]] == kept
    assert sum(kept) == result.n_samples
    default = [prepare(t, marker_map=mm).motion.n for t in trials]
    assert default != kept  # the default thresholds keep other samples: the test has teeth
    ours = [prepare(t, marker_map=mm, spec=result.spec).motion for t in trials]
    for a, b in zip(ours, seen["motions"]):
        assert (a.R == b.R).all() and (a.p == b.p).all()
    with pytest.raises(ValueError, match="Expected no `conditioning` for a fit that has"):
        unc.bootstrap_trials(result, trials, marker_map=mm, n=2,
                             conditioning=result.spec.conditioning)
