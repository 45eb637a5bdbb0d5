"""The verdict (cmcfit.fitting.verdict): every reason code on constructed inputs, and where it
arises on phantom and real data (the Heidelberg trials in tests/data/heidelberg/)."""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
import pytest
from heidelberg import HEIDELBERG_MAP, TRIALS, heidelberg_trial

from cmcfit import api, simulate
from cmcfit.fitting.costs import Admissible, Feasibility
from cmcfit.fitting.fit import fit_hand
from cmcfit.fitting.motion import relative_motion
from cmcfit.fitting.search import LiteralMinimum
from cmcfit.fitting.verdict import (
    CODES,
    Quality,
    QualityThresholds,
    Reason,
    RepetitionFacts,
    assess,
    assess_fit,
    repetition_difference_mm,
)
from cmcfit.results import RangeOfMotion

_assess = assess


def assess(reps, **kw):
    """:func:`~cmcfit.fitting.verdict.assess` without the ``single_repetition`` reason of a
    one-repetition fit (tested in test_labtrial.py), so that each code is seen alone here."""
    q = _assess(reps, **kw)
    if len(reps) != 1:
        return q
    return Quality.of([r for r in q.reasons if r.code != "single_repetition"])


D = np.deg2rad
ZH = np.array([0.0, 0.0, 1.0])
ZT = np.array([0.0, 1.0, 0.0])


def _feas(fe=90.0, aa=50.0, t2=(75.0, 95.0)):
    return Feasibility(fe_arc=D(fe), aa_arc=D(aa), fe_mode_range=D(fe), aa_mode_range=D(aa),
                       theta2_min=D(t2[0]), theta2_max=D(t2[1]))


def _rep(**kw):
    f = kw.pop("feasibility", _feas())
    base = {"source": "rep", "cost": 1.0, "zh": ZH, "zt": ZT, "feasibility": f,
            "rom_deg": RangeOfMotion(fe=np.rad2deg(f.fe_arc), aa=np.rad2deg(f.aa_arc), ps=20.0),
            "n_samples": 4000, "rms_mm": 2.3}
    base.update(kw)
    return RepetitionFacts(**base)


def _turn(v, deg):
    """v turned by ``deg`` about an axis perpendicular to it."""
    p = np.cross(v, [1.0, 0.0, 0.0] if abs(v[0]) < 0.9 else [0.0, 1.0, 0.0])
    p /= np.linalg.norm(p)
    a = D(deg)
    return np.cos(a) * v + np.sin(a) * p


# ------------------------------------------------------------------ constructed inputs


def test_a_clean_fit_is_ok():
    q = assess([_rep(), _rep(zh=_turn(ZH, 3.0))], cross_validation=np.array([[1.0, 1.1],
                                                                            [1.05, 1.0]]),
               difference_mm=25.0, final=_feas())
    assert q.verdict == "ok" and q.reasons == ()


def test_degenerate_literal_minimum():
    lit = LiteralMinimum(cost=0.8, zh=ZH, zt=ZT, rom_deg=RangeOfMotion(fe=357.0, aa=40.0, ps=20.0),
                         feasibility=Feasibility(D(203), D(40), D(357), D(40), D(70), D(90)),
                         violations={"fe_range": 23.0}, below_by=0.2, reason="its FE range...")
    q = assess([_rep(literal=lit)])
    assert q.codes == ("literal_degenerate",) and q.verdict == "warning"
    assert q.reasons[0].value == pytest.approx(20.0)  # 20 % below
    assert "357" in q.reasons[0].message


def test_on_the_boundary_and_inadmissible():
    q = assess([_rep(feasibility=_feas(fe=180.0))])
    assert q.codes == ("on_boundary",) and q.verdict == "unreliable"
    assert "FE range 180.0°" in q.reasons[0].message
    q = assess([_rep(feasibility=_feas(t2=(10.2, 60.0)))])
    assert q.codes == ("on_boundary",) and "θ2 down to 10.2°" in q.reasons[0].message
    q = assess([_rep(feasibility=_feas(aa=190.0))])
    assert q.codes == ("inadmissible",) and q.reasons[0].value == pytest.approx(10.0)
    # the literal problem has no boundary
    assert assess([_rep(feasibility=_feas(fe=180.0),
                        admissible=Admissible(enabled=False))]).verdict == "ok"
    # the final model on both repetitions
    q = assess([_rep(), _rep()], difference_mm=30.0, final=_feas(fe=300.0))
    assert q.codes == ("inadmissible",) and "final model" in q.reasons[0].message


def test_ambiguous_basins():
    near_far = (1.005, _turn(ZH, 12.0), ZT)
    q = assess([_rep(others=(near_far,))])
    assert q.codes == ("ambiguous",) and q.reasons[0].value == pytest.approx(12.0)
    assert "1.0050" in q.reasons[0].message and "1.0000" in q.reasons[0].message
    # a basin that costs 2 % more, or one 3° away, is not an ambiguity
    assert assess([_rep(others=((1.02, _turn(ZH, 12.0), ZT), (1.001, _turn(ZH, 3.0), ZT)))]
                  ).verdict == "ok"


def test_unidentified_dof_few_samples_and_high_rms():
    q = assess([_rep(feasibility=_feas(aa=8.0))])
    assert q.codes == ("unidentified_dof",) and "AA" in q.reasons[0].message
    assert assess([_rep(n_samples=300)]).codes == ("few_samples",)
    q = assess([_rep(rms_mm=7.5)])
    assert q.codes == ("high_rms",) and q.reasons[0].value == 7.5
    # thresholds are settable
    th = QualityThresholds(min_range_deg=5.0, min_samples=200, max_rms_mm=8.0)
    assert assess([_rep(feasibility=_feas(aa=8.0), n_samples=300, rms_mm=7.5)],
                  thresholds=th).verdict == "ok"


def test_repetitions_disagree_cv_mismatch_and_identical():
    q = assess([_rep(), _rep(zh=_turn(ZH, 30.0))], difference_mm=20.0)
    assert q.codes == ("repetitions_disagree",) and q.reasons[0].value == pytest.approx(30.0)
    q = assess([_rep(), _rep()], cross_validation=np.array([[0.98, 1.82], [1.1, 1.0]]),
               difference_mm=20.0)
    assert q.codes == ("cv_mismatch",)
    assert q.reasons[0].value == pytest.approx(1.82)
    assert "1.82" in q.reasons[0].message and "1.00" in q.reasons[0].message
    q = assess([_rep(), _rep()], difference_mm=0.0)
    assert q.codes == ("identical_repetitions",) and q.verdict == "unreliable"


def test_quality_round_trips_and_is_checked():
    q = Quality.of([Reason("high_rms", 7.0, "x"), Reason("on_boundary", 0.0, "y")])
    assert q.verdict == "unreliable"
    assert Quality.from_dict(q.to_dict()) == q
    assert q.to_dict()["reasons"][1]["severity"] == "unreliable"
    assert set(CODES.values()) <= {"warning", "unreliable"}
    with pytest.raises(ValueError):
        Reason("no_such_code", 0.0, "")
    with pytest.raises(ValueError):
        Quality("fine")
    th = QualityThresholds(cv_ratio=2.0)
    assert QualityThresholds.from_dict(th.to_dict()) == th
    with pytest.raises(ValueError, match="Unknown"):
        QualityThresholds.from_dict({"cv_ration": 2.0})
    with pytest.raises(ValueError):
        QualityThresholds(cv_ratio=0.5)


# ------------------------------------------------------------------ phantom cases


def _phantom_motions(seed, n=1500, reps=2, hand=None, **opts):
    rng = np.random.default_rng(seed)
    hand = hand or simulate.random_hand(rng)
    o = simulate.PhantomOptions(n_samples=n, **opts)
    return [relative_motion(simulate.simulate_repetition(hand, rng, o)[0].markers[:, :6],
                            source=f"h{seed}-{i + 1}") for i in range(reps)]


def test_phantom_hand_is_ok():
    motions = _phantom_motions(21)
    res = fit_hand(motions, seed=1)
    q = assess_fit(res, motions)
    assert q.verdict == "ok", q.to_dict()


@pytest.mark.slow
def test_phantom_trials_of_two_different_hands_disagree():
    """One repetition of a right hand and one of a left hand, both read as right hands."""
    rng = np.random.default_rng(31)
    hand = simulate.random_hand(rng)
    o = simulate.PhantomOptions(n_samples=1500)
    tr = [simulate.simulate_repetition(hand, rng, o)[0].markers[:, :6] for _ in range(2)]
    a, b = relative_motion(tr[0]), relative_motion(tr[1], mirror=True)
    res = fit_hand([a, b], seed=1)
    q = assess_fit(res, [a, b])
    assert {"repetitions_disagree", "cv_mismatch"} <= set(q.codes), q.to_dict()
    # two repetitions of one hand: neither
    q = assess_fit(fit_hand([a, relative_motion(tr[1])], seed=1))
    assert not {"repetitions_disagree", "cv_mismatch"} & set(q.codes)


@pytest.mark.slow
def test_phantom_identical_and_near_identical_repetitions():
    m = _phantom_motions(41, reps=1)[0]
    q = assess_fit(fit_hand([m, m], seed=1), [m, m])
    assert "identical_repetitions" in q.codes and q.verdict == "unreliable"
    rng = np.random.default_rng(0)
    P = m.p + rng.normal(0, 0.2, m.p.shape)
    from cmcfit.fitting.motion import RelativeMotion

    m2 = RelativeMotion.from_arrays(m.R, P)
    assert 0.1 < repetition_difference_mm(m, m2) < 0.5
    q = assess_fit(fit_hand([m, m2], seed=1), [m, m2])
    assert "identical_repetitions" in q.codes
    # a real second repetition is far from identical
    other = _phantom_motions(41, reps=2)[1]
    assert repetition_difference_mm(m, other) > 5.0


def test_phantom_without_abduction_does_not_identify_the_aa_axis():
    rng = np.random.default_rng(51)
    hand = dataclasses.replace(simulate.random_hand(rng), rom_deg=(38.0, 2.0))
    motions = _phantom_motions(51, reps=1, hand=hand)
    # the anatomy cost's answer: its AA range under the threshold (the two-stage answer's AA
    # axis makes 32° of the 2° of abduction, and its verdict does not say unidentified_dof)
    q = assess_fit(fit_hand(motions, seed=1, method="anatomy"), motions)
    assert "unidentified_dof" in q.codes, q.to_dict()


def test_phantom_with_few_samples():
    motions = _phantom_motions(61, n=400, reps=1)
    q = assess_fit(fit_hand(motions, seed=1), motions)
    assert "few_samples" in q.codes


@pytest.mark.slow
def test_phantom_degenerate_literal_minimum_is_reported():
    from test_admissible import _hard_phantom

    m = _hard_phantom()
    res = fit_hand([m], seed=0, method="anatomy")  # the literal problem of the anatomy cost
    q = assess_fit(res, [m])
    assert "literal_degenerate" in q.codes
    assert res.repetitions[0].literal_minimum.degenerate


# ------------------------------------------------------------------ real trials


@cache
def _real_fit(names: tuple[str, ...]):
    """The published anatomy fit of real trials: its search's facts are what is checked."""
    trials = [heidelberg_trial(n) for n in names]
    res = api.fit_hand(trials, marker_map=HEIDELBERG_MAP, method="anatomy")
    motions = [api.prepare(t, marker_map=HEIDELBERG_MAP).motion for t in trials]
    return res, assess_fit(res, motions)


REAL = [(n,) for n in TRIALS] + [TRIALS[:2], TRIALS[2:]]


@pytest.mark.parametrize("names", REAL, ids=["+".join(n) for n in REAL])
def test_real_trials_are_admissible_or_say_so(names):
    """Every answer lies in the admissible set, or the verdict says it does not; an answer on
    the boundary, or with too little motion in a DOF, is flagged."""
    res, q = _real_fit(names)
    adm = Admissible()
    for rep in res.repetitions:
        f = rep.feasibility
        codes = q.codes
        if not f.admissible(adm):
            assert "inadmissible" in codes
        elif f.boundary_distance_deg(adm) < QualityThresholds().boundary_deg:
            assert "on_boundary" in codes
        for dof in ("fe_arc", "aa_arc"):
            if np.rad2deg(getattr(f, dof)) < QualityThresholds().min_range_deg:
                assert "unidentified_dof" in codes
        # the reported range of motion is the shortest arc: never the literal 357°
        if f.admissible(adm):
            assert rep.cost["total"] == pytest.approx(rep.search_cost, rel=1e-9)
    if not all(r.feasibility.admissible(adm)
               for r in res.repetitions):
        assert q.verdict == "unreliable"


def test_real_abduction_trial_is_refused():
    """An isolated abduction trial whose admissible minimum sat on the boundary (FE range 180°)
    while the thumb frame was flipped over samples 525–794: that run is dropped, and a trial
    that loses more than a tenth of its samples so is unreliable (on_boundary itself is tested
    on constructed inputs above)."""
    res = api.fit_hand([heidelberg_trial(TRIALS[1])], marker_map="preset:qualisys-heidelberg")
    q = res.quality
    assert "many_frame_jumps" in q.codes and q.verdict == "unreliable"
    assert "frame_convention" not in q.codes
    # the inline map does not say that H3 = MP3 sits ulnar: the frame check names it
    _, q = _real_fit((TRIALS[1],))
    assert "frame_convention" in q.codes
    assert res.repetitions[0].conditioning.segments["jumps"]["n_dropped"] == 270
    assert res.rom_deg.fe <= 180.0 + 1e-6


def test_real_pairs_are_flagged():
    for names in (TRIALS[:2], TRIALS[2:]):
        _, q = _real_fit(names)
        assert q.verdict == "unreliable"
        assert "repetitions_disagree" in q.codes or "cv_mismatch" in q.codes


def test_real_trial_given_twice_is_identical():
    t = heidelberg_trial(TRIALS[3])
    res = api.fit_hand([t, t], marker_map=HEIDELBERG_MAP)
    m = api.prepare(t, marker_map=HEIDELBERG_MAP).motion
    q = assess_fit(res, [m, m])
    assert "identical_repetitions" in q.codes
