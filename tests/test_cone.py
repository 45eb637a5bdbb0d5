"""The calibrated cone (cmcfit.fitting.cone), the wide_cone verdict and the trust tables
(cmcfit.trust): the terms, the model file, the bootstrap widening, and the truth inside the cone
on phantom hands of both generators."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cmcfit.fitting.cone import CALIBRATION, MAX_HALF_ANGLE_DEG, Observed, calibrated_cone
from cmcfit.fitting.verdict import cone_reasons
from cmcfit.results import CalibratedCone, QualityThresholds
from cmcfit.trust import coverage_rows, pooled_rows, recalibrated, verdict_rows

SEARCH_METHODS = ("anatomy", "recon3", "recon2", "anatomy-robust", "hybrid")


def _seen(**kw) -> Observed:
    base = {"rms_mm": 1.0, "repetitions": 2, "between_fe_deg": 4.0, "between_aa_deg": 8.0,
            "two_dof_fe_deg": 3.0, "two_dof_aa_deg": 5.0}
    base.update(kw)
    return Observed(**base)


def test_every_method_has_constants_and_the_literature_axes_are_never_narrow():
    assert set(CALIBRATION) == {*SEARCH_METHODS, "constant"}
    cone = calibrated_cone("constant", _seen(rms_mm=0.0))
    th = QualityThresholds()
    # whatever the data, the literature's axes are as far from a hand as hands are apart
    assert cone.fe_deg > th.max_cone_fe_deg and cone.aa_deg > th.max_cone_aa_deg
    assert calibrated_cone("no-such-method", _seen()) is None


@pytest.mark.parametrize("method", SEARCH_METHODS)
def test_the_half_angle_is_the_root_sum_of_its_terms(method):
    cone = calibrated_cone(method, _seen())
    for axis in ("fe", "aa"):
        parts = cone.parts[axis]
        t = CALIBRATION[method].axis(axis, 2)
        assert parts["bias"] == t.bias
        assert parts["artifact"] == pytest.approx(t.artifact * 1.0)
        assert parts["between"] == pytest.approx(t.between * (4.0 if axis == "fe" else 8.0))
        assert parts["two_dof"] == pytest.approx(
            t.two_dof * max(0.0, (3.0 if axis == "fe" else 5.0) - t.two_dof_free))
        want = min(MAX_HALF_ANGLE_DEG, float(np.sqrt(sum(v * v for v in parts.values()))))
        assert cone.half_angle_deg(axis) == pytest.approx(want)
    assert cone.basis == "two repetitions" and cone.level == 0.95


@pytest.mark.parametrize("method", SEARCH_METHODS)
def test_more_of_every_observation_never_narrows_the_cone(method):
    base = calibrated_cone(method, _seen())
    for key in ("rms_mm", "between_fe_deg", "between_aa_deg", "two_dof_fe_deg",
                "two_dof_aa_deg"):
        wider = calibrated_cone(method, _seen(**{key: 3 * getattr(_seen(), key)}))
        assert wider.fe_deg >= base.fe_deg and wider.aa_deg >= base.aa_deg
    huge = calibrated_cone(method, _seen(rms_mm=1e3, two_dof_fe_deg=90, two_dof_aa_deg=90))
    assert huge.fe_deg == huge.aa_deg == MAX_HALF_ANGLE_DEG


class _Boot:
    """What the widening reads of a bootstrap: its cones' half-angles."""

    class _C:
        def __init__(self, h):
            self.half_angle_deg = h

    def __init__(self, fe, aa):
        self.fe, self.aa = self._C(fe), self._C(aa)


def test_a_bootstrap_only_widens_the_cone():
    from cmcfit.fitting.cone import widened

    cone = calibrated_cone("hybrid", _seen())
    w = widened(cone, _Boot(6.0, 12.0))
    assert w.fe_deg >= cone.fe_deg and w.aa_deg >= cone.aa_deg
    assert w.parts["fe"]["bootstrap"] == 6.0 and w.parts["aa"]["bootstrap"] == 12.0
    assert w.fe_deg == pytest.approx(max(cone.fe_deg, 6.0))
    big = widened(cone, _Boot(40.0, 1.0))  # the wider of the two
    assert big.fe_deg == 40.0 and big.aa_deg == pytest.approx(cone.aa_deg)


def test_the_cone_round_trips_through_json():
    cone = calibrated_cone("anatomy", _seen(repetitions=1, between_fe_deg=float("nan"),
                                            between_aa_deg=float("nan")))
    back = CalibratedCone.from_dict(json.loads(json.dumps(cone.to_dict())))
    assert back.fe_deg == cone.fe_deg and back.aa_deg == cone.aa_deg
    assert back.parts == cone.parts and back.basis == "one repetition"
    assert np.isnan(back.observed["between_fe_deg"])


def test_wide_cone_names_the_axis_the_widest_term_and_its_advice():
    th = QualityThresholds()
    narrow = CalibratedCone(5.0, 12.0, 0.95, "hybrid", "two repetitions",
                            {"fe": {"bias": 5.0}, "aa": {"bias": 12.0}}, {})
    assert cone_reasons(narrow, th) == []
    wide = CalibratedCone(5.0, 31.0, 0.95, "hybrid", "two repetitions",
                          {"fe": {"bias": 5.0}, "aa": {"bias": 3.0, "between": 30.0}},
                          {"between_aa_deg": 40.0, "rms_mm": 1.0})
    (r,) = cone_reasons(wide, th)
    assert r.code == "wide_cone" and r.severity == "warning" and r.value == 31.0
    assert "AA 31.0° (limit 22°)" in r.message and "between" in r.message
    assert "40° apart" in r.advice and "record both again" in r.advice
    loose = QualityThresholds(max_cone_aa_deg=40.0)
    assert cone_reasons(narrow, QualityThresholds(max_cone_fe_deg=4.0))[0].value == 5.0
    assert cone_reasons(wide, loose) == []


def _row(gen, level, hand, approach, fe, aa, *, reps=2, verdict="ok", codes="", **seen):
    base = {"rms_mm": 0.5, "between_fe_deg": 2.0, "between_aa_deg": 3.0, "two_dof_fe_deg": 1.0,
            "two_dof_aa_deg": 1.0}
    base.update(seen)
    return {"generator": gen, "level": level, "hand": hand, "approach": approach,
            "repetitions_fitted": reps, "n_repetitions": reps, "fe_err_deg": fe,
            "aa_err_deg": aa, "verdict": verdict, "codes": codes, **base}


def test_recalibrated_rows_decide_wide_cone_again_and_keep_the_other_codes():
    rows = [_row("g", "default", 0, "hybrid", 1.0, 2.0, codes="wide_cone"),
            _row("g", "default", 1, "hybrid", 1.0, 2.0, verdict="warning",
                 codes="non_rigid_segment", two_dof_aa_deg=80.0),
            _row("g", "default", 2, "constant", 9.0, 15.0)]
    a, b, c = recalibrated(rows)
    assert a["verdict"] == "ok" and a["codes"] == ""  # a narrow cone: no wide_cone
    assert b["verdict"] == "warning" and b["codes"].split() == ["non_rigid_segment",
                                                                "wide_cone"]
    assert c["verdict"] == "warning" and c["codes"] == "wide_cone"  # the literature's axes
    assert c["cone_fe_deg"] == CALIBRATION["constant"].fe.bias


def test_coverage_verdict_and_pooled_tables_count_what_they_say():
    rows = []
    for h in range(4):
        rows.append(_row("g", "default", h, "hybrid", 1.0 + h, 2.0, cone_fe_deg=2.5,
                         cone_aa_deg=30.0, verdict="ok" if h < 3 else "warning"))
        rows.append(_row("g", "default", h, "anatomy", 2.0 + h, 25.0, cone_fe_deg=9.0,
                         cone_aa_deg=30.0, verdict="ok"))
    cov = {r["approach"]: r for r in coverage_rows(rows)}
    assert cov["hybrid"]["FE truth in cone"] == 0.5  # errors 1, 2 inside 2.5; 3, 4 outside
    assert cov["hybrid"]["AA truth in cone"] == 1.0
    assert cov["hybrid"]["FE cone median deg"] == 2.5
    assert cov["hybrid"]["FE err median deg"] == 2.5
    assert cov["anatomy"]["sharp"] == "yes"  # 9 <= 3 * 3.5 + 2 and 30 <= 3 * 25 + 2
    ver = {r["approach"]: r for r in verdict_rows(rows)}
    assert (ver["hybrid"]["ok"], ver["hybrid"]["warning"]) == (3, 1)
    assert ver["hybrid"]["ok beyond bounds"] == 0 and ver["hybrid"]["within bounds ok"] == 0.75
    assert ver["anatomy"]["ok beyond bounds"] == 4  # AA 25° > 20°, all ok
    assert ver["anatomy"]["beyond bounds not ok"] == 0.0
    (fe, aa) = pooled_rows(rows, "hybrid", ["anatomy"], levels=("default",))
    assert fe["axis"] == "FE" and fe["mean diff deg"] == pytest.approx(-1.0)
    assert aa["mean diff deg"] == pytest.approx(-23.0) and aa["hands"] == 4


def test_other_constants_and_seeds_are_read_as_they_say():
    """``recalibrated(..., calibration=)`` judges with the constants given; hands of another
    seed are other hands in the pooled comparison."""
    from cmcfit.fitting.cone import AxisTerms, MethodTerms

    wide = AxisTerms(40.0, 0.0, 0.0, 0.0)
    other = {"hybrid": MethodTerms(fe=wide, aa=wide, single_fe=wide, single_aa=wide)}
    row = _row("g", "default", 0, "hybrid", 1.0, 2.0)
    (mine,) = recalibrated([row])
    (theirs,) = recalibrated([row], calibration=other)
    assert mine["verdict"] == "ok" and mine["cone_fe_deg"] < 40.0
    assert theirs["cone_fe_deg"] == theirs["cone_aa_deg"] == 40.0
    assert theirs["verdict"] == "warning" and theirs["codes"] == "wide_cone"
    rows = [dict(_row("g", "default", 0, m, fe, 2.0), seed=s)
            for s in (0, 1) for m, fe in (("hybrid", 1.0), ("anatomy", 3.0 + s))]
    (fe, _) = pooled_rows(rows, "hybrid", ["anatomy"], levels=("default",))
    assert fe["hands"] == 2 and fe["mean diff deg"] == pytest.approx(-2.5)


def test_a_methods_own_terms_send_it_to_the_default_method():
    """The bias of any method, and the 2-DOF distance of a method other than the default, are
    narrowed by fitting with the default method; the default's 2-DOF distance and every other
    term by a new recording."""
    from cmcfit.fitting.verdict import methods_own

    def cone(method):
        return CalibratedCone(30.0, 30.0, 0.95, method, "two repetitions", {}, {})

    assert methods_own(cone("anatomy"), "bias") and methods_own(cone("hybrid"), "bias")
    assert methods_own(cone("anatomy"), "two_dof") and methods_own(cone("recon3"), "two_dof")
    assert not methods_own(cone("hybrid"), "two_dof")
    assert not any(methods_own(cone("anatomy"), t) for t in ("artifact", "between", "bootstrap"))


def test_the_default_methods_own_bias_is_not_advised_against():
    """A wide cone of the default method whose widest term is its bias gets the advice of the
    widest term a recording narrows; another method's bias sends it to the default."""
    from cmcfit.fitting.verdict import advised_term

    parts = {"fe": {"bias": 5.5, "artifact": 0.0, "between": 4.0, "two_dof": 4.5},
             "aa": {"bias": 6.5, "artifact": 3.0, "between": 2.0, "two_dof": 0.0}}
    hybrid = CalibratedCone(9.2, 7.4, 0.95, "hybrid", "two repetitions", parts,
                            {"rms_mm": 0.5, "between_fe_deg": 8.0, "two_dof_fe_deg": 3.0})
    assert hybrid.widest_term("fe") == "bias" and advised_term(hybrid, "fe") == "two_dof"
    (r,) = cone_reasons(hybrid)
    assert "the widest term of the FE cone is bias" in r.message
    assert "--method" not in r.advice and "2-DOF reconstruction moves" in r.advice
    anatomy = CalibratedCone(9.2, 7.4, 0.95, "anatomy", "two repetitions", parts, {})
    assert advised_term(anatomy, "fe") == "bias"
    assert "--method hybrid" in cone_reasons(anatomy)[0].advice


def _b_trials(level: str, i: int, n_samples: int = 3000):
    import sys
    from dataclasses import replace
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from phantom_b import LEVELS_B, random_case, trials_of

    opt = replace(LEVELS_B[level], n_samples=n_samples)
    case = random_case(np.random.default_rng(np.random.SeedSequence([0, 1000 + i])), opt)
    return trials_of(case, f"b-{level}-{i}"), None, case.truth


def _cmcfit_trials(level: str, i: int, n_samples: int = 3000):
    from cmcfit.validation import LEVELS, phantom_hand

    ph = phantom_hand({x.name: x for x in LEVELS}[level], i, seed=0, n_samples=n_samples)
    return ph.trials, ph.marker_map, ph.truth


@pytest.mark.slow
@pytest.mark.parametrize("make", [_cmcfit_trials, _b_trials], ids=["cmcfit", "b"])
def test_on_phantoms_of_both_generators_the_cone_holds_the_truth_and_ok_bounds_it(make):
    """The default method's calibrated cone about each axis holds the true axis, an ok fit is
    within 10° FE / 20° AA of it, and one repetition's cone is no narrower than the two's
    median spread charges it (docs/validation.md, "Calibrated cones")."""
    from cmcfit.api import fit_hand
    from cmcfit.stats import line_angle_deg
    from cmcfit.trust import BOUNDS_DEG

    for i in range(2):
        trials, mm, truth = make("default", i)
        fit = fit_hand(trials, side="right", marker_map=mm, seed=i)
        assert fit.model.method == "hybrid" and fit.cone.basis == "two repetitions"
        fe = float(line_angle_deg(fit.model.fe_axis, truth["fe_axis"]))
        aa = float(line_angle_deg(fit.model.aa_axis, truth["aa_axis"]))
        assert fe <= fit.cone.fe_deg and aa <= fit.cone.aa_deg
        if fit.quality.verdict == "ok":
            assert fe <= BOUNDS_DEG["fe"] and aa <= BOUNDS_DEG["aa"]
        else:
            assert fit.quality.verdict == "warning"
        one = fit_hand(trials[:1], side="right", marker_map=mm, seed=i)
        assert one.cone.basis == "one repetition"
        a, b = CALIBRATION["hybrid"].typical_between[1]
        assert one.cone.aa_deg >= CALIBRATION["hybrid"].aa.between * (a + b * one.rms_mm)


@pytest.mark.slow
def test_the_published_anatomy_cost_is_told_to_fit_with_the_default_method():
    """Its AA cone holds at least its measured bias (21°); where the cone is wide from the
    method's own terms (its bias, or its distance to the 2-DOF reconstruction the default method
    takes the AA axis from) and nothing else is doubted, the next step is to fit with the
    default method, not to record again."""
    from cmcfit.api import fit_hand
    from cmcfit.fitting.verdict import methods_own, widest_axis

    trials, mm, _ = _cmcfit_trials("exact", 1)
    fit = fit_hand(trials, side="right", marker_map=mm, method="anatomy", seed=1)
    assert fit.cone.parts["aa"]["bias"] == CALIBRATION["anatomy"].aa.bias
    assert fit.cone.aa_deg >= CALIBRATION["anatomy"].aa.bias
    assert fit.cone.aa_deg > QualityThresholds().max_cone_aa_deg
    assert set(fit.quality.codes) == {"wide_cone"} and fit.quality.verdict == "warning"
    axis = widest_axis(fit.cone, QualityThresholds())
    assert methods_own(fit.cone, fit.cone.widest_term(axis))
    assert "--method hybrid (the default)" in fit.quality.reasons[0].advice
    assert fit.quality.next_step.startswith("fit with the default method")
    assert "--method" not in fit.quality.next_step.split(": ", 1)[1]


def test_the_widest_term_is_the_bootstraps_only_where_it_sets_the_half_angle():
    cone = CalibratedCone(30.0, 30.0, 0.95, "anatomy", "two repetitions",
                          {"fe": {"bias": 22.5, "two_dof": 19.8, "bootstrap": 21.0},
                           "aa": {"bias": 5.0, "bootstrap": 30.0}}, {})
    assert cone.widest_term("fe") == "bias"  # rss 30.0 of the others > 21.0
    assert cone.widest_term("aa") == "bootstrap"
    (r,) = cone_reasons(cone, QualityThresholds())
    assert "the widest term of the FE cone is bias" in r.message
