"""Conditioning: the static ends of a repetition are clipped, degenerate motion is refused, small
motion gets a warning; what was done reaches the model file and the command line."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

import cmcfit
from cmcfit.api import ConditioningOptions, fit_hand, prepare
from cmcfit.errors import FitError
from cmcfit.fitting.conditioning import (
    ConditioningReport,
    condition,
    describe,
    orientation_spread_deg,
    static_bounds,
    thumb_speed,
    with_rom,
)
from cmcfit.fitting.motion import relative_motion
from cmcfit.io import Trial, write_trial
from cmcfit.results import RepetitionFit
from cmcfit.simulate import PhantomOptions, random_hand, simulate_repetition

RATE = 100.0
MAP = "H1=RMC3B,H2=RMC3H,H3=RMC2H,T1=RTMCB,T2=RTMCH,T3=RTMCU"


def _phantom(seed: int, **kw) -> Trial:
    rng = np.random.default_rng(seed)
    trial, _ = simulate_repetition(random_hand(rng), rng, PhantomOptions(**kw))
    return trial


@pytest.mark.parametrize("seed", range(8))
def test_clip_finds_the_phantoms_static_poses(seed):
    """The default phantom holds still for 1 s (100 samples) at each end."""
    trial = _phantom(seed)
    motion, report = prepare(trial, marker_map=MAP)
    static = round(PhantomOptions().static_s * RATE)
    assert abs(report.clipped_start - static) <= 0.3 * RATE
    assert abs(report.clipped_end - static) <= 0.3 * RATE
    assert motion.keep.size == report.stop - report.start
    assert motion.n == report.n_usable
    assert report.warnings == ()


def test_clip_on_short_phantoms_stays_near_the_static_poses():
    """Shorter phantoms squeeze the movement; their ends slow down under 20 mm/s for a while,
    and that slow part is clipped too, but never the movement itself."""
    for seed in range(4):
        trial = _phantom(seed, n_samples=1200)
        _, report = prepare(trial, marker_map=MAP)
        assert 70 <= report.clipped_start <= 200 and 70 <= report.clipped_end <= 200


def test_left_hand_and_lab_motion_do_not_change_the_clip():
    trial = _phantom(3)
    _, right = prepare(trial, marker_map=MAP)
    mirrored = replace(trial, markers=trial.markers * np.array([-1.0, 1.0, 1.0]), time_s=None)
    _, left = prepare(mirrored, marker_map=MAP, side="left")
    assert (left.start, left.stop) == (right.start, right.stop)


def test_no_clip_keeps_every_sample():
    trial = _phantom(1)
    whole, _ = prepare(trial, marker_map=MAP,
                       conditioning=ConditioningOptions(clip_static=False))
    assert whole.keep.size == trial.n_samples
    _, report = prepare(trial, marker_map=MAP,
                        conditioning=ConditioningOptions(clip_static=False))
    assert (report.start, report.stop) == (0, trial.n_samples)
    assert report.summary() == "static clip off"


def test_thresholds_are_settable():
    trial = _phantom(2)
    _, loose = prepare(trial, marker_map=MAP,
                       conditioning=ConditioningOptions(static_speed_mm_s=60.0))
    _, default = prepare(trial, marker_map=MAP)
    assert loose.clipped_start >= default.clipped_start
    _, long_min = prepare(trial, marker_map=MAP,
                          conditioning=ConditioningOptions(static_min_s=1.5))
    assert (long_min.clipped_start, long_min.clipped_end) == (0, 0)
    assert long_min.summary() == "no static segment at either end"


def test_static_bounds_rules():
    speed = np.r_[np.full(60, 5.0), np.full(200, 50.0), np.full(30, 5.0)]
    assert static_bounds(speed, RATE, threshold_mm_s=20, min_s=0.5) == (60, 260 + 30)
    assert static_bounds(speed, RATE, threshold_mm_s=20, min_s=0.3) == (60, 260)
    # a short burst inside the static pose does not end it; unknown speed is neither
    spiky = speed.copy()
    spiky[20:25] = 80.0
    spiky[30:40] = np.nan
    assert static_bounds(spiky, RATE, threshold_mm_s=20, min_s=0.4) == (60, 290)
    assert static_bounds(np.full(100, 3.0), RATE, threshold_mm_s=20, min_s=0.5) is None


def test_thumb_speed_of_a_known_motion():
    """T markers sliding at 30 mm/s along x of the hand frame, hand still."""
    n = 200
    R = np.repeat(np.eye(3)[None], n, 0)
    p = np.zeros((n, 3, 3)) + np.array([[0, 0, 0], [30, 0, 0], [30, 10, 0]], float)
    p[:, :, 0] += 30.0 * np.arange(n)[:, None] / RATE
    from cmcfit.fitting.motion import RelativeMotion

    speed = thumb_speed(RelativeMotion.from_arrays(R, p), RATE)
    np.testing.assert_allclose(speed[20:-20], 30.0, rtol=1e-9)


def test_static_trial_is_refused():
    rng = np.random.default_rng(4)
    trial, _ = simulate_repetition(random_hand(rng), rng, PhantomOptions(n_samples=600))
    still = np.repeat(trial.markers[:1], 600, axis=0) + rng.normal(0, 0.05, (600, 8, 3))
    tr = Trial(still, trial.labels, rate_hz=RATE, source="still.trc")
    with pytest.raises(
        FitError,
        match=r"^still.trc: the thumb never moves faster than 20 mm/s relative to the hand: a "
        r"static trial\? \(--static-speed-mm-s sets the threshold, --no-clip-static keeps every "
        r"sample\)$",
    ):
        prepare(tr, marker_map=MAP)
    with pytest.raises(FitError, match=r"still.trc: the thumb does not rotate relative to the hand "
                                       r"\(0\.\d+ deg orientation spread, under 1 deg\)"):
        prepare(tr, marker_map=MAP, conditioning=ConditioningOptions(clip_static=False))


def test_thumb_markers_on_the_hand_are_degenerate():
    """A map that names three hand-rigid markers as the thumb: Rm is constant."""
    trial = _phantom(5, n_samples=600, noise_mm=0.0, sta_mm=0.0)
    m = np.array(trial.markers)
    m[:, 3:6] = m[:, 0:3] + np.array([5.0, 1.0, 2.0])  # a copy of the hand markers, offset
    tr = Trial(m, trial.labels, rate_hz=RATE, source="rigid.trc")
    for opts in (ConditioningOptions(), ConditioningOptions(clip_static=False)):
        with pytest.raises(FitError, match="rigid.trc: the thumb (never moves|does not rotate)"):
            prepare(tr, marker_map=MAP, conditioning=opts)


def test_too_few_samples_left_after_clipping():
    trial = _phantom(6, n_samples=1500)
    m = np.array(trial.markers)
    m[180:1370, 4] = np.nan  # most of the movement lost
    tr = Trial(m, trial.labels, rate_hz=RATE, source="gappy.trc")
    with pytest.raises(FitError, match=r"^gappy.trc: only 58 usable samples once the static ends "
                                       r"are clipped \(1.02 s at the start, 13.35 s at the end, "
                                       r"gaps included; at least 100 needed; --no-clip-static "
                                       r"keeps them\)$"):
        prepare(tr, marker_map=MAP)
    assert prepare(tr, marker_map=MAP, conditioning=ConditioningOptions(clip_static=False)).motion.n > 100


def test_few_samples_are_the_verdicts():
    """Conditioning refuses under MIN_SAMPLES and warns of nothing: few samples are the
    verdict's ``few_samples`` (QualityThresholds.min_samples, the one threshold)."""
    trial = _phantom(7, n_samples=600)
    _, report = prepare(trial, marker_map=MAP)
    assert report.warnings == ()
    result = fit_hand([trial], marker_map=MAP, seed=1)
    few = [r for r in result.quality.reasons if r.code == "few_samples"]
    assert [r.value for r in few] == [float(report.n_usable)]
    assert "(< 500)" in few[0].message


def test_with_rom_records_the_shortest_arcs():
    report = ConditioningReport(source="x", rate_hz=RATE, n_samples=1000, start=100, stop=900,
                                n_usable=800, spread_deg=8.0)
    theta = np.column_stack([np.linspace(0, 0.5, 50), np.full(50, 1.5), np.linspace(0, 0.1, 50)])
    checked = with_rom(report, theta)
    assert checked.rom_deg.fe == pytest.approx(np.degrees(0.5))
    assert checked.rom_deg.aa == pytest.approx(np.degrees(0.1))
    assert checked.warnings == ()
    wrapped = theta.copy()  # θ1 across ±180°: the shortest arc, not max − min
    wrapped[:, 0] = np.where(theta[:, 0] < 0.25, np.pi - 0.25 + theta[:, 0],
                             -np.pi - 0.25 + theta[:, 0])
    assert with_rom(report, wrapped).rom_deg.fe == pytest.approx(np.degrees(0.5))


def test_small_rom_reaches_the_verdict():
    rng = np.random.default_rng(8)
    hand = replace(random_hand(rng), rom_deg=(4.0, 3.0))
    trial, _ = simulate_repetition(hand, rng, PhantomOptions(n_samples=1500))
    # the anatomy cost's answer moves AA under 10° (the two-stage answer's AA axis gives
    # 11.9°): a range under conditioning's old warning threshold, said by the verdict alone
    result = fit_hand([trial], marker_map=MAP, seed=1, method="anatomy")
    cond = result.repetitions[0].conditioning
    assert cond.rom_deg.aa < 10
    assert cond.warnings == ()
    assert "unidentified_dof" in {r.code for r in result.quality.reasons}


def test_orientation_spread():
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(np.deg2rad(5.0) * np.column_stack(
        [np.zeros(101), np.linspace(-1, 1, 101), np.zeros(101)])).as_matrix()
    assert orientation_spread_deg(R) == pytest.approx(5.0, abs=0.1)
    assert orientation_spread_deg(R, window=5) == pytest.approx(5.0, abs=0.2)
    assert orientation_spread_deg(R[:0]) == 0.0
    noisy = Rotation.from_rotvec(np.random.default_rng(0).normal(0, 0.01, (500, 3))).as_matrix()
    assert orientation_spread_deg(noisy) > 1.5
    assert orientation_spread_deg(noisy, window=25) < 0.5


def test_options_are_checked():
    for kw, match in [({"static_speed_mm_s": 0}, "static_speed_mm_s` > 0, got 0"),
                      ({"static_speed_mm_s": float("nan")}, "static_speed_mm_s` > 0"),
                      ({"static_min_s": -1}, "static_min_s` >= 0, got -1"),
                      ({"min_spread_deg": float("inf")}, "min_spread_deg` >= 0"),
                      ({"static_min_s": float("nan")}, "static_min_s` >= 0")]:
        with pytest.raises(ValueError, match=match):
            ConditioningOptions(**kw)


def test_condition_leaves_an_unclipped_motion_alone():
    trial = _phantom(9, n_samples=600)
    whole = relative_motion(trial.markers[:, :6], source="w")
    same, report = condition(whole, RATE, ConditioningOptions(clip_static=False))
    assert same is whole and report.n_usable == whole.n


def test_describe_matches_the_report():
    trial = _phantom(0)
    _, report = prepare(trial, marker_map=MAP)
    assert describe(report.to_dict()) == report.summary()
    assert report.summary().startswith(f"clipped {report.clipped_start / RATE:.2f} s static at "
                                       "the start and ")


# -- the fit, the model file, the command line --------------------------------------------------


@pytest.fixture(scope="module")
def two_reps(tmp_path_factory):
    out = tmp_path_factory.mktemp("cond")
    rng = np.random.default_rng(11)
    hand = random_hand(rng)
    paths = []
    for i in range(2):
        trial, _ = simulate_repetition(hand, rng, PhantomOptions(n_samples=1500))
        paths.append(out / f"rep{i + 1}.c3d")
        write_trial(paths[-1], trial)
    return out, paths


def test_fit_result_and_model_file_say_what_was_clipped(two_reps, tmp_path):
    _, paths = two_reps
    result = fit_hand(paths, marker_map="preset:vicon-right", seed=0)
    for rep in result.repetitions:
        cond = rep.conditioning
        assert 70 <= cond.clipped_start <= 200 and 70 <= cond.clipped_end <= 200
        assert (cond.start, cond.stop) == (cond.clipped_start, 1500 - cond.clipped_end)
        assert cond.n_usable == rep.n_samples
        assert cond.options.clip_static is True and cond.options.static_speed_mm_s == 20.0
        assert cond.rom_deg is not None
    assert result.n_samples == sum(r.n_samples for r in result.repetitions)
    cmcfit.save_model(result, tmp_path / "m.json")
    saved = json.loads((tmp_path / "m.json").read_text())
    assert saved["repetitions"][1]["conditioning"] == \
        result.repetitions[1].conditioning.to_dict()
    back = RepetitionFit.from_dict(saved["repetitions"][1]).conditioning
    assert back is not None and back.to_dict() == saved["repetitions"][1]["conditioning"]
    off = fit_hand(paths, marker_map="preset:vicon-right", seed=0,
                   conditioning=ConditioningOptions(clip_static=False))
    assert off.n_samples > result.n_samples


def _run(*args):
    return subprocess.run([sys.executable, "-m", "cmcfit", *map(str, args)], capture_output=True,
                          text=True, timeout=600, check=False)


@pytest.mark.slow
def test_cli_summary_and_options(two_reps, tmp_path):
    _, paths = two_reps
    r = _run("fit", *paths, "--map", "preset:vicon-right", "-o", tmp_path / "m.json")
    assert r.returncode == 0, r.stderr
    lines = [s for s in r.stdout.splitlines() if s.startswith("  conditioning, repetition")]
    assert len(lines) == 2 and all("static at the start and" in s for s in lines)
    r = _run("fit", paths[0], "--map", "preset:vicon-right", "--no-clip-static",
             "--static-speed-mm-s", "30", "-o", tmp_path / "n.json")
    assert r.returncode == 0, r.stderr
    assert "  conditioning, repetition 1: static clip off" in r.stdout
    data = json.loads((tmp_path / "n.json").read_text())
    assert data["repetitions"][0]["conditioning"]["static_speed_mm_s"] == 30.0
    assert data["repetitions"][0]["conditioning"]["kept"] == [0, 1500]


@pytest.mark.slow
def test_cli_warning_lines(tmp_path):
    trial = _phantom(7, n_samples=600)
    write_trial(tmp_path / "short.trc", trial)
    r = _run("fit", tmp_path / "short.trc", "--map", MAP, "-o", tmp_path / "m.json")
    assert r.returncode == 0, r.stderr
    assert "usable samples (< 500)" in r.stdout  # the verdict's few_samples
    assert "  warning: repetition 1:" not in r.stdout  # said once, by the verdict


@pytest.mark.parametrize(("args", "match"), [
    (["--static-speed-mm-s", "0"], "'--static-speed-mm-s': expected a finite number > 0"),
    (["--static-min-s", "-1"], "'--static-min-s': expected a finite number >= 0"),
])
def test_cli_bad_conditioning_options(two_reps, tmp_path, args, match):
    _, paths = two_reps
    r = _run("fit", paths[0], "--map", "preset:vicon-right", *args, "-o", tmp_path / "m.json")
    assert r.returncode == 2 and match in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "m.json").exists()


def test_cli_static_trial_one_line_exit_2(tmp_path):
    rng = np.random.default_rng(4)
    trial, _ = simulate_repetition(random_hand(rng), rng, PhantomOptions(n_samples=600))
    still = np.repeat(trial.markers[:1], 600, axis=0) + rng.normal(0, 0.05, (600, 8, 3))
    write_trial(tmp_path / "still.trc", Trial(still, trial.labels, rate_hz=RATE))
    r = _run("fit", tmp_path / "still.trc", "--map", MAP, "-o", tmp_path / "m.json")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        (f"cmcfit: error: {tmp_path / 'still.trc'}: the thumb never moves faster than 20 mm/s "
         "relative to the hand: a static trial? (--static-speed-mm-s sets the threshold, "
         "--no-clip-static keeps every sample)")
    ]
