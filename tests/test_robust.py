"""The robust anatomy cost (``anatomy-robust``, docs/robust.md): numpy reference against the plain
cost, invariance to a rigid move of the lab, robustness to outliers, the admissible set, the CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cmcfit.fitting import kernels
from cmcfit.fitting.costs import (
    COSTS,
    Admissible,
    RobustOptions,
    anatomy_robust_cost,
    arc_range,
    evaluate,
    locate_huber,
    robust_terms,
    trimmed_arc,
)
from cmcfit.fitting.kernels import robust
from cmcfit.fitting.locate import locate
from cmcfit.fitting.motion import relative_motion
from cmcfit.fitting.search import RobustTiltObjective, axis_to_tilt
from cmcfit.joint import joint_angles, rotation_with_z
from cmcfit.names import COMPILED_OBJECTIVES, INFEASIBLE, METHODS, OBJECTIVES, PAPER_METHODS
from cmcfit.simulate import PhantomOptions, random_hand, simulate_repetition

PLAIN = RobustOptions(trim=0.0, scale="sd", huber_k=np.inf)


@pytest.fixture(scope="module")
def phantom():
    rng = np.random.default_rng(5)
    hand = random_hand(rng)
    trial, _ = simulate_repetition(hand, rng, PhantomOptions(n_samples=1200))
    return hand, trial.markers[:, :6]


def _spiked(markers: np.ndarray, seed: int = 1) -> np.ndarray:
    m = markers.copy()
    rng = np.random.default_rng(seed)
    k = rng.choice(m.shape[0], size=m.shape[0] // 125, replace=False)  # 0.8 %: within the 1 % trim
    m[k, 4] += 30.0
    return m


def test_names():
    assert "anatomy-robust" in METHODS and "anatomy-robust" in OBJECTIVES
    assert "anatomy-robust" not in PAPER_METHODS and "anatomy-robust" not in COMPILED_OBJECTIVES
    assert COSTS["anatomy-robust"] is anatomy_robust_cost


def test_without_trimming_mad_or_huber_it_is_the_plain_cost(phantom):
    hand, markers = phantom
    m = relative_motion(markers)
    rng = np.random.default_rng(0)
    for zh, zt in [(hand.model.fe_axis, hand.model.aa_axis), *(
            (rng.normal(size=3), rng.normal(size=3)) for _ in range(3))]:
        ev = evaluate(m, zh, zt)
        t = robust_terms(m, zh, zt, options=PLAIN)
        for key in ("total", "ps", "rom", "d"):
            assert t[key] == pytest.approx(ev.terms[key], rel=1e-12, abs=1e-12)


def test_huber_fit_without_outliers_weights_is_least_squares(phantom):
    hand, markers = phantom
    m = relative_motion(markers)
    theta, R_h, _ = joint_angles(m.R, hand.model.fe_axis, hand.model.aa_axis)
    ref = locate(m, R_h, theta[:, 0])
    big = locate_huber(m, R_h, theta[:, 0], RobustOptions(huber_k=1e12))
    assert big.d == pytest.approx(ref.d, abs=1e-8)
    np.testing.assert_allclose(big.p_h, ref.p_h, atol=1e-7)
    np.testing.assert_allclose(big.q, ref.q, atol=1e-7)
    assert big.sse == pytest.approx(ref.sse, rel=1e-8)
    assert big.side_sign == ref.side_sign


def test_close_to_the_plain_cost_on_clean_data(phantom):
    """What trimming 1 % at each end, the MAD and the Huber weights change on clean data: the
    calibration movement reaches its extremes briefly, so the trimmed arcs are 86-96 % of the full
    ones on these phantoms (seeds 5-7), the RoM ratio and the PS term move by at most 11 % and d by
    at most 0.2 mm; the total by at most 10 %."""
    hand, markers = phantom
    m = relative_motion(markers)
    zh, zt = hand.model.fe_axis, hand.model.aa_axis
    ev = evaluate(m, zh, zt)
    t = robust_terms(m, zh, zt)
    fe, _, aa = ev.ranges
    assert 0.8 * fe < t["fe_arc"] <= fe and 0.8 * aa < t["aa_arc"] <= aa
    assert t["rom"] == pytest.approx(ev.terms["rom"], rel=0.15)
    assert t["ps"] == pytest.approx(ev.terms["ps"], rel=0.15)
    assert t["d_physical"] == pytest.approx(ev.loc.d_physical, abs=0.5)
    assert t["total"] == pytest.approx(ev.terms["total"], rel=0.15)


def test_rigid_move_of_the_lab_changes_nothing(phantom):
    hand, markers = phantom
    R = Rotation.from_euler("xyz", [30, -50, 120], degrees=True).as_matrix()
    moved = markers @ R.T + np.array([300.0, -120.0, 55.0])
    a = robust_terms(relative_motion(markers), hand.model.fe_axis, hand.model.aa_axis)
    b = robust_terms(relative_motion(moved), hand.model.fe_axis, hand.model.aa_axis)
    for key in ("total", "ps", "rom", "d", "d_physical"):
        assert b[key] == pytest.approx(a[key], rel=1e-7, abs=1e-9)


def test_flipping_an_axis_leaves_the_cost_unchanged(phantom):
    hand, markers = phantom
    m = relative_motion(markers)
    zh, zt = hand.model.fe_axis, hand.model.aa_axis
    c = anatomy_robust_cost(m, zh, zt)
    assert anatomy_robust_cost(m, -zh, zt) == pytest.approx(c, rel=1e-9)
    assert anatomy_robust_cost(m, zh, -zt) == pytest.approx(c, rel=1e-9)


def test_trimmed_arc():
    rng = np.random.default_rng(3)
    a = rng.uniform(-np.pi, np.pi, 50) * 0.4 + 2.5
    a = np.angle(np.exp(1j * a))
    assert trimmed_arc(a, 0.0) == pytest.approx(arc_range(a), abs=1e-12)
    core = np.radians(np.linspace(-30.0, 30.0, 200))
    spiked = np.r_[core, np.radians([120.0])]
    assert np.degrees(arc_range(spiked)) == pytest.approx(150.0)
    assert np.degrees(trimmed_arc(spiked, 0.01)) < 60.0


def test_spikes_move_the_robust_cost_less(phantom):
    hand, markers = phantom
    zh, zt = hand.model.fe_axis, hand.model.aa_axis
    clean, bad = relative_motion(markers), relative_motion(_spiked(markers))
    plain = (evaluate(clean, zh, zt).terms, evaluate(bad, zh, zt).terms)
    robust = (robust_terms(clean, zh, zt), robust_terms(bad, zh, zt))
    assert abs(robust[1]["total"] - robust[0]["total"]) < 0.5 * abs(
        plain[1]["total"] - plain[0]["total"])
    d_plain = (evaluate(clean, zh, zt).loc.d_physical, evaluate(bad, zh, zt).loc.d_physical)
    assert abs(robust[1]["d_physical"] - robust[0]["d_physical"]) < abs(d_plain[1] - d_plain[0])


def test_the_search_objective_respects_the_admissible_set(phantom):
    hand, markers = phantom
    m = relative_motion(markers)
    zh, zt = hand.model.fe_axis, hand.model.aa_axis
    R_h, R_t = rotation_with_z(zh), rotation_with_z(zt)
    tilt = np.concatenate([axis_to_tilt(zh, R_h), axis_to_tilt(zt, R_t)])
    t = robust_terms(m, zh, zt)
    inside = RobustTiltObjective(m, R_h, R_t, None, Admissible())
    assert inside(tilt) == pytest.approx(t["total"], rel=1e-9)
    fe_deg = float(np.degrees(t["fe_arc"]))
    tight = RobustTiltObjective(m, R_h, R_t, None, Admissible(max_range_deg=fe_deg - 1.0))
    assert tight(tilt) >= INFEASIBLE
    literal = RobustTiltObjective(m, R_h, R_t, None, Admissible(enabled=False))
    assert literal(tilt) == pytest.approx(t["total"], rel=1e-9)
    assert inside.n_evals == 1


@pytest.mark.parametrize("kw, match", [({"trim": 0.3}, "trim"), ({"scale": "iqr"}, "scale"),
                                       ({"huber_k": 0.0}, "huber_k"),
                                       ({"iterations": -1}, "iterations")])
def test_bad_options(kw, match):
    with pytest.raises(ValueError, match=match):
        RobustOptions(**kw)


@pytest.mark.slow
def test_cli_method_anatomy_robust(phantom_dir, tmp_path):
    out, truth = phantom_dir
    hand = next(h for h in truth["hands"] if h["side"] == "right")
    model = tmp_path / "model.json"
    r = subprocess.run([sys.executable, "-m", "cmcfit", "fit", *(out / t for t in hand["trials"]),
                        "--map", out / "protocol_right.toml", "--method", "anatomy-robust",
                        "--search", "paper", "--restarts", "1", "-o", model],
                       capture_output=True, text=True, timeout=600, check=False)
    assert r.returncode == 0, r.stderr
    data = json.loads(model.read_text())
    assert data["method"] == "anatomy-robust"
    assert data["cross_validation"]["cost_function"] == "anatomy-robust"
    assert len(data["repetitions"]) == 2 and np.isclose(np.linalg.norm(data["fe_axis"]), 1.0)
    bad = subprocess.run([sys.executable, "-m", "cmcfit", "fit", *(out / t for t in
                          hand["trials"]), "--method", "anatomy-robustish"],
                         capture_output=True, text=True, timeout=600, check=False)
    assert bad.returncode == 2 and "anatomy-robust" in bad.stderr
    boot = subprocess.run([sys.executable, "-m", "cmcfit", "fit", *(out / t for t in
                           hand["trials"]), "--map", out / "protocol_right.toml", "--method",
                           "anatomy-robust", "--search", "paper", "--restarts", "1",
                           "--bootstrap", "4", "-o", tmp_path / "b.json"],
                          capture_output=True, text=True, timeout=600, check=False)
    assert boot.returncode == 0, boot.stderr
    assert json.loads((tmp_path / "b.json").read_text())["method"] == "anatomy-robust"


# ------------------------------------------------------------------ the compiled robust cost


@pytest.mark.parametrize("options", [RobustOptions(), PLAIN, RobustOptions(trim=0.05, iterations=1),
                                     RobustOptions(scale="sd", huber_k=1.5)],
                         ids=["default", "plain", "trim5", "sd"])
@pytest.mark.parametrize("spiked", [False, True], ids=["clean", "spiked"])
def test_the_kernel_equals_the_numpy_reference(phantom, options, spiked):
    """Every term and admissible fact of the robust cost, kernel against numpy, to 1e-9."""
    hand, markers = phantom
    m = relative_motion(_spiked(markers) if spiked else markers)
    rng = np.random.default_rng(3)
    axes = [(hand.model.fe_axis, hand.model.aa_axis)] + [
        (rng.normal(size=3), rng.normal(size=3)) for _ in range(25)]
    for zh, zt in axes:
        ref = robust_terms(m, zh, zt, None, options)
        got = kernels.robust_cost_terms(m, zh, zt, None, options)
        assert got.keys() == ref.keys()
        for k, v in ref.items():
            assert got[k] == pytest.approx(v, rel=1e-9, abs=1e-9), k


def test_the_compiled_objective_equals_the_numpy_objective(phantom):
    hand, markers = phantom
    m = relative_motion(_spiked(markers))
    R_h, R_t = rotation_with_z(hand.model.fe_axis), rotation_with_z(hand.model.aa_axis)
    tilts = np.random.default_rng(4).uniform(-1.2, 1.2, (40, 4))
    for adm in (Admissible(), Admissible(max_range_deg=60.0), Admissible(enabled=False)):
        fast = RobustTiltObjective(m, R_h, R_t, None, adm)
        ref = RobustTiltObjective(m, R_h, R_t, None, adm, compiled=False)
        np.testing.assert_allclose(fast.batch(tilts), ref.batch(tilts), rtol=1e-9, atol=1e-9)
        assert fast.n_evals == ref.n_evals == 40


@pytest.mark.parametrize("n, spread_deg", [(500, 350.0), (500, 359.5), (7, 40.0), (1, 0.0),
                                           (400, 120.0)])
def test_the_kernel_trimmed_arc_equals_the_reference(n, spread_deg):
    """Both ways of finding the largest gap: from the half-bins (a gap above 2.5°) and from the
    sorted samples (none that wide)."""
    rng = np.random.default_rng(n)
    a = np.radians(rng.uniform(-spread_deg / 2, spread_deg / 2, n) + 70.0)
    a = np.arctan2(np.sin(a), np.cos(a))
    j = np.minimum(np.floor((a + np.pi) / np.radians(2.5)).astype(np.int64), 143)
    lo, hi = np.full(144, np.inf), np.full(144, -np.inf)  # the extremes of each half-bin
    np.minimum.at(lo, j, a)
    np.maximum.at(hi, j, a)
    for trim in (0.0, 0.01, 0.1):
        got = robust._trimmed_arc_kernel(a, lo, hi, np.empty(n), np.empty(n), trim, 1 - trim)
        assert got == pytest.approx(trimmed_arc(a, trim), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("n", [1, 2, 3, 10, 1001, 4000])
def test_order_statistics_equal_numpy(n):
    rng = np.random.default_rng(n)
    for x in (rng.normal(size=n), np.round(rng.normal(size=n), 1), np.full(n, 2.5),
              np.r_[rng.normal(size=n - 1), 1e6] if n > 1 else np.ones(1)):
        buf = np.empty(n)
        assert robust._median(x, n, buf) == np.median(x)
        lo, hi = robust._quantiles(x, n, 0.01, 0.99, buf)
        assert (lo, hi) == pytest.approx(tuple(np.quantile(x, [0.01, 0.99])), rel=1e-15)


def test_the_cross_validation_cost_is_the_kernel_and_equals_the_reference(phantom):
    """refit.cost_of (the cross-validation's and the model file's objective) evaluates the
    robust kernel, equal to the numpy reference to 1e-9, whatever ``arc`` says."""
    from cmcfit.fitting.refit import cost_of
    from cmcfit.options import Weights

    hand, markers = phantom
    m = relative_motion(_spiked(markers))
    rng = np.random.default_rng(6)
    for zh, zt in [(hand.model.fe_axis, hand.model.aa_axis)] + [
            (rng.normal(size=3), rng.normal(size=3)) for _ in range(10)]:
        ref = robust_terms(m, zh, zt)["total"]
        for arc in (True, False):
            got = cost_of("anatomy-robust", m, zh, zt, Weights(), arc)
            assert got == pytest.approx(ref, rel=1e-9, abs=1e-12)
            assert got == kernels.robust_cost_terms(m, zh, zt, Weights())["total"]


# ------------------------------------------------------------------ the robust global search


def _polishes_on_all_samples(monkeypatch, m, options):
    """Run the robust global search on ``m``; the sample counts of the objectives it polished."""
    from cmcfit.fitting import search

    sizes = []
    polish = search.polish_tilt

    def spy(f, *args, **kwargs):
        sizes.append(f.motion.n)
        return polish(f, *args, **kwargs)

    monkeypatch.setattr(search, "polish_tilt", spy)
    s = search.search_axes(m, method="anatomy-robust", options=options, seed=0)
    return s, sizes


def test_the_global_search_polishes_the_cells_on_the_subsample_and_two_on_all(phantom,
                                                                              monkeypatch):
    from cmcfit.fitting.search import ROBUST_FINALISTS, SearchOptions, tilt_to_axis
    from cmcfit.presets import DEFAULT
    from cmcfit.stats import line_angle_deg

    hand, markers = phantom
    m = relative_motion(markers)
    opts = SearchOptions()
    s, sizes = _polishes_on_all_samples(monkeypatch, m, opts)
    n_sub = m.subsample(opts.coarse_samples).n
    assert sizes.count(n_sub) == opts.polish and sizes.count(m.n) == ROBUST_FINALISTS
    # every restart carries its cost on all samples, and the answer is the lowest
    R_h, R_t = rotation_with_z(DEFAULT.fe_hand), rotation_with_z(DEFAULT.aa_thumb)
    f = RobustTiltObjective(m, R_h, R_t, None, opts.admissible)
    assert len(s.restarts) == opts.polish
    for r in s.restarts:
        assert r.cost == pytest.approx(f(r.tilt), rel=1e-12)
    assert s.cost == min(r.cost for r in s.restarts)
    assert s.n_evals < sum(r.n_evals for r in s.restarts)  # n_evals: on all samples only
    zh = tilt_to_axis(min(s.restarts, key=lambda r: r.cost).tilt[:2], R_h)
    assert line_angle_deg(zh, s.zh) < 1e-9
    assert line_angle_deg(s.zh, hand.model.fe_axis) < 10.0


def test_the_global_search_polishes_every_cell_on_all_samples_when_no_finalist_is_admissible(
        phantom, monkeypatch):
    from cmcfit.fitting.search import SearchOptions

    _, markers = phantom
    m = relative_motion(markers)
    opts = SearchOptions(polish=3, admissible=Admissible(max_range_deg=2.0))
    s, sizes = _polishes_on_all_samples(monkeypatch, m, opts)
    assert sizes.count(m.n) == 3
    assert s.cost < INFEASIBLE  # the least inadmissible answer, its cost without the set
