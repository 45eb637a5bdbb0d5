"""A lab's own trial: the documented hand frame, segment checks, severity, advice, angle flags,
and the verdict where people look (reports, exports)."""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest
from heidelberg import heidelberg_trial

import cmcfit
from cmcfit.angle_flags import check_angles, flag_angles, flag_counts
from cmcfit.cli import main
from cmcfit.errors import InputError, UnreliableError
from cmcfit.export import export_model, verdict_comment
from cmcfit.fitting.conditioning import drop_flips, segment_checks
from cmcfit.fitting.motion import relative_motion
from cmcfit.fitting.verdict import (
    CODES,
    QualityThresholds,
    RepetitionFacts,
    assess,
    bootstrap_prior_reasons,
    frame_reasons,
    prior_reasons,
    segment_reasons,
)
from cmcfit.frames import frame_statement, hand_tcs, tcs_from_markers
from cmcfit.io import MarkerMap, resolve_map
from cmcfit.results import RangeOfMotion

HEIDELBERG = "preset:qualisys-heidelberg"
RIGHT = {"H1": "RMC3B", "H2": "RMC3H", "H3": "RMC2H", "T1": "RTMCB", "T2": "RTMCH",
         "T3": "RTMCU"}


def _inline(m: dict[str, str]) -> str:
    return ",".join(f"{k}={v}" for k, v in m.items())


@cache
def _heidelberg_fit(name: str, method: str | None = None):
    """A lab trial fitted with ``method`` (None: the default method)."""
    return cmcfit.fit_hand([heidelberg_trial(name)], marker_map=HEIDELBERG, method=method)


# ------------------------------------------------------------------ 1. the documented frame


def test_hand_tcs_turns_an_ulnar_h3_back_into_the_convention():
    rng = np.random.default_rng(0)
    h1, h2 = rng.normal(size=(5, 3)), rng.normal(size=(5, 3))
    h3 = rng.normal(size=(5, 3))
    R, _, ok = tcs_from_markers(h1, h2, h3)
    Ru, _, oku = hand_tcs(h1, h2, h3, h3_side="ulnar")
    assert np.allclose(Ru[..., 0], R[..., 0]) and np.allclose(Ru[..., 1:], -R[..., 1:])
    assert np.allclose(np.linalg.det(Ru), 1.0) and np.array_equal(ok, oku)
    Rr, _, _ = hand_tcs(h1, h2, h3)
    assert np.array_equal(Rr, R)  # the protocol's side: the same bits
    with pytest.raises(ValueError, match="Expected `h3_side` in"):
        hand_tcs(h1, h2, h3, h3_side="dorsal")


def test_protocol_file_says_where_h3_sits(tmp_path):
    assert MarkerMap.preset("qualisys-heidelberg").h3_side == "ulnar"
    assert MarkerMap.preset("vicon-right").h3_side == "radial"
    p = tmp_path / "p.toml"
    p.write_text('h3_side = "ulnar"\n[markers]\nH1 = "A"\n', encoding="utf-8")
    assert resolve_map(p).h3_side == "ulnar"
    assert resolve_map("H1=CMC2,H2=MP2,H3=MP3,h3_side=ulnar").h3_side == "ulnar"
    with pytest.raises(InputError, match="h3_side must be 'radial' or 'ulnar', got 'up' in"):
        resolve_map("H1=CMC2,h3_side=up")
    p.write_text('h3_side = "palmar"\n[markers]\nH1 = "A"\n', encoding="utf-8")
    with pytest.raises(InputError, match="p.toml: h3_side must be 'radial' or 'ulnar'"):
        resolve_map(p)


@pytest.mark.slow
def test_heidelberg_fit_lies_in_the_documented_frame():
    r = _heidelberg_fit("Thumb_flexion_trial1")
    y, z = r.model.A_h[1, 3], r.model.A_h[2, 3]
    assert y > 0 and z < 0  # radial and palmar of CMC2 (before: y = -19.9, z = +17.1)
    assert "frame_convention" not in r.quality.codes


@pytest.mark.parametrize("y, z, thumb_y, cause", [
    (-20.0, 17.0, -30.0, "H2/H3 swapped"),
    (25.0, 20.0, 40.0, "check --side"),
    (-25.0, -20.0, -40.0, "check --side and H2/H3"),
    (25.0, -20.0, -40.0, "cmcfit markers FILE"),
])
def test_frame_reasons_name_the_likely_cause(y, z, thumb_y, cause):
    thumb = np.zeros((10, 3, 3))
    thumb[:, :, 1] = thumb_y
    thumb[:, 1, 0], thumb[:, 2, 0], thumb[:, 2, 2] = 30.0, 30.0, 12.0  # T3 on the diagonal
    (r,) = frame_reasons(np.array([0.0, y, z]), thumb)
    assert r.code == "frame_convention" and r.severity == "unreliable"
    assert f"y = {y:+.1f} mm, z = {z:+.1f} mm" in r.message and cause in r.advice
    assert frame_reasons(np.array([0.0, 25.0, -20.0]), np.abs(thumb)) == []


def test_thumb_marker_order():
    thumb = np.zeros((10, 3, 3))
    thumb[:, :, 1] = 40.0
    thumb[:, 1, 0], thumb[:, 2, 0], thumb[:, 2, 2] = 30.0, 25.0, 5.0  # T2 5 mm farther than T3
    (r,) = frame_reasons(np.array([0.0, 25.0, -20.0]), thumb)
    assert r.code == "thumb_marker_order" and "T2 = the marker now mapped to T3" in r.advice
    # T1/T2 swapped: named as such, not as T2/T3
    swapped = thumb[:, [1, 0, 2]]
    (r,) = frame_reasons(np.array([0.0, 25.0, -20.0]), swapped)
    assert "T1 = the marker now mapped to T2" in r.advice


def test_markers_states_the_frame_of_a_proposed_map(phantom_dir, capsys):
    data, truth = phantom_dir
    hand = next(h for h in truth["hands"] if h["side"] == "right")
    main(["markers", str(data / hand["trials"][0])])
    out = capsys.readouterr().out
    assert ("frame: hand TCS (right hand) x RMC3B→RMC3H (distal), RMC2H radial of that line: "
            "the thumb markers lie at y = +") in out and "radial and palmar as documented" in out
    tr = cmcfit.io.read_trial(data / hand["trials"][0])
    m = resolve_map(_inline(RIGHT)).apply(tr)
    assert "H2/H3 swapped" in frame_statement(m[:, [0, 2, 1, 3, 4, 5]])
    assert "check --side" in frame_statement(m, side="left")
    tr = heidelberg_trial("Thumb_flexion_trial1")
    ulnar = frame_statement(resolve_map(HEIDELBERG).apply(tr), h3_side="ulnar")
    assert "as documented" in ulnar
    assert "not the documented frame" in frame_statement(resolve_map(HEIDELBERG).apply(tr))


@pytest.mark.slow
@pytest.mark.parametrize("side, swap", [("left", None), ("right", ("H2", "H3"))])
def test_phantom_mistakes_are_unreliable(phantom_dir, side, swap):
    data, truth = phantom_dir
    hand = next(h for h in truth["hands"] if h["side"] == "right")
    m = dict(RIGHT)
    if swap:
        m[swap[0]], m[swap[1]] = m[swap[1]], m[swap[0]]
    r = cmcfit.fit_hand([data / hand["trials"][0]], marker_map=_inline(m), side=side)
    assert r.quality.verdict == "unreliable" and "frame_convention" in r.quality.codes
    advice = next(x.advice for x in r.quality.reasons if x.code == "frame_convention")
    assert ("--side" in advice) if side == "left" else ("H2/H3" in advice)


# -------------------------------------------------------------- 2. segment checks before the fit


def test_segment_checks_name_the_heidelberg_jumps():
    tr = heidelberg_trial("Thumb_flexion_trial0")
    mm = resolve_map(HEIDELBERG)
    markers = mm.apply(tr)
    whole = relative_motion(markers, source=tr.source, h3_side=mm.h3_side)
    c = segment_checks(markers, whole, tr.rate_hz, max_turn_deg=30.0, source=tr.source)
    assert c["jumps"]["count"] >= 2 and c["jumps"]["max_deg"] > 150
    assert [558, 559] in [r[:2] for r in c["jumps"]["ranges"]]
    assert max(c["spread_mm"]["thumb"].values()) > 10  # IP on the proximal phalanx
    assert c["triangle_deg"]["thumb"] < 10  # CMC1, MP1, IP nearly collinear
    reasons = segment_reasons([c], borrowed=mm.borrowed())
    codes = [r.code for r in reasons]
    # 199 of 839 samples in a flipped run: too many to trust the rest
    assert "many_frame_jumps" in codes and "non_rigid_segment" in codes
    assert "thin_triangle" in codes
    jumps = next(r for r in reasons if r.code == "many_frame_jumps")
    few = segment_reasons([c], QualityThresholds(max_dropped_share=0.5))
    assert "frame_jumps" in [r.code for r in few]
    assert "558–559" in jumps.message and "re-label" in jumps.advice
    # the frame flips at 558 and flips back at 757: the run between is dropped from the fit
    assert [r[:2] for r in c["jumps"]["dropped"]] == [[559, 757]]
    assert c["jumps"]["n_dropped"] == 199 and "199 samples were dropped" in jumps.message
    kept = drop_flips(whole, c)
    assert kept.n == whole.n - 199 and not kept.keep[559:758].any() and kept.keep[558]
    assert drop_flips(kept, {"jumps": {"dropped": []}}) is kept


def test_segment_reasons_refuse_many_jumps():
    c = {"source": "x", "spread_mm": {"hand": {}, "thumb": {}}, "triangle_deg": {},
         "roll_deg_per_mm": {},
         "jumps": {"count": 50, "n": 1000, "max_deg": 170.0, "threshold_deg": 30.0,
                   "ranges": [[k, k + 1, k / 100] for k in range(0, 500, 10)]}}
    (r,) = segment_reasons([c])
    assert r.code == "many_frame_jumps" and r.severity == "unreliable" and "more" in r.message


def test_phantom_segments_are_rigid(phantom_dir):
    data, truth = phantom_dir
    hand = truth["hands"][0]
    tr = cmcfit.io.read_trial(data / hand["trials"][0])
    mm = resolve_map(data / f"protocol_{hand['side']}.toml")
    markers = mm.apply(tr)
    c = segment_checks(markers, relative_motion(markers, mirror=hand["side"] == "left"),
                       tr.rate_hz)
    assert segment_reasons([c]) == []


@pytest.mark.slow
@pytest.mark.parametrize("name", ["Thumb_abduction_trial0", "Thumb_abduction_trial1",
                                  "Thumb_flexion_trial0", "Thumb_flexion_trial1"])
def test_every_heidelberg_fit_says_the_thumb_is_not_rigid(name):
    r = _heidelberg_fit(name)
    thumb = [x for x in r.quality.reasons if x.code == "non_rigid_segment" and "thumb" in x.message]
    assert thumb and thumb[0].value > 4.0 and "proximal phalanx" in thumb[0].message
    assert r.repetitions[0].conditioning.segments is not None
    assert all(x.advice for x in r.quality.reasons)  # 4. advice on every reason
    if name == "Thumb_flexion_trial0":
        from cmcfit.summary import fit_summary_lines

        assert "199 in flipped runs of the thumb frame" in fit_summary_lines(r)[0]


# ----------------------------------------------------------------------- 3. severity, priors


def _facts(**kw) -> RepetitionFacts:
    base = {"source": "r", "cost": 1.0, "zh": np.array([0.0, 0, 1]),
            "zt": np.array([0.0, 1, 0]), "feasibility": None,
            "rom_deg": RangeOfMotion(fe=60.0, aa=40.0, ps=10.0), "n_samples": 1000, "rms_mm": 2.0}
    base.update(kw)
    return RepetitionFacts(**base)


def test_rms_far_above_the_paper_is_unreliable():
    q = assess([_facts(rms_mm=193.36), _facts(rms_mm=2.0, zh=np.array([0.0, 0.1, 1]))])
    assert q.verdict == "unreliable" and "very_high_rms" in q.codes and "high_rms" not in q.codes
    q = assess([_facts(rms_mm=7.0), _facts()])
    assert q.verdict == "warning" and q.codes == ("high_rms",)
    q = assess([_facts(rms_mm=7.0), _facts()], thresholds=QualityThresholds(unreliable_rms_mm=6.5))
    assert "very_high_rms" in q.codes
    with pytest.raises(ValueError, match="Expected `unreliable_rms_mm` >= `max_rms_mm`"):
        QualityThresholds(unreliable_rms_mm=5.0)


def test_advice_names_the_repetition_to_drop():
    far = {"zh": np.array([1.0, 0, 0]), "zt": np.array([0.0, 0, 1])}  # 90° from _facts()
    cv = np.array([[1.0, 2.0], [9.0, 1.0]])  # repetition 2's solution fits repetition 1 worse
    q = assess([_facts(**far), _facts()], cross_validation=cv)
    advice = {r.code: r.advice for r in q.reasons}
    assert advice["repetitions_disagree"].startswith(
        "repetition 2 is the doubtful one (its solution costs 9.00×")
    assert "fit repetition 1 alone" in advice["cv_mismatch"]
    q = assess([_facts(**far, rms_mm=193.0), _facts()], cross_validation=cv)
    advice = {r.code: r.advice for r in q.reasons}
    assert advice["repetitions_disagree"].startswith(
        "repetition 1 is the doubtful one (its own search is unreliable: very_high_rms)")
    # the cross-validation kept repetition 1: never advise leaving it out
    q = assess([_facts(**far, rms_mm=193.0), _facts()], cross_validation=cv, kept=0)
    r = next(x for x in q.reasons if x.code == "repetitions_disagree")
    assert r.repetition == 1 and "do not use it; record both again" in r.advice
    assert "alone" not in r.advice
    q = assess([_facts(**far), _facts()], cross_validation=cv, kept=0)
    r = next(x for x in q.reasons if x.code == "repetitions_disagree")
    assert r.repetition == 2 and "fit repetition 1 alone" in r.advice


def test_one_repetition_is_a_warning():
    q = assess([_facts()])
    assert q.verdict == "warning" and q.codes == ("single_repetition",)
    assert "second repetition" in q.reasons[0].advice
    assert assess([_facts(), _facts()]).codes == ()


def test_d_on_its_prior():
    (r,) = prior_reasons(4.99, 3.9e-6, 5.0)
    assert r.code == "on_prior" and "µd = 5 mm" in r.message
    assert prior_reasons(4.5, 3.9e-6, 5.0) == [] and prior_reasons(4.99, 0.01, 5.0) == []
    # the anatomy cost's prior on d (the two-stage fit is not checked for it)
    assert "on_prior" in _heidelberg_fit("Thumb_flexion_trial1", "anatomy").quality.codes
    # the bootstrap's "d 4.96 to 5.10 mm" of a fit with cost d = 0.0000 is the prior's
    (r,) = bootstrap_prior_reasons((4.96, 5.10), 5.0, 5.0, 3.9e-6)
    assert r.code == "on_prior" and "4.96 to 5.10 mm" in r.message and "not the data's" in r.message
    assert bootstrap_prior_reasons((4.96, 4.99), 5.0, 5.0, 3.9e-6)  # what flexion 1 gives
    assert bootstrap_prior_reasons((3.0, 5.5), 5.0, 5.0, 3.9e-6) == []  # wide: the data's
    assert bootstrap_prior_reasons((4.5, 4.6), 5.0, 5.0, 3.9e-6) == []  # away from µd
    assert bootstrap_prior_reasons((4.96, 5.10), 5.0, 5.0, 0.01) == []  # the data pull d


# ---------------------------------------------------------------------- 4. advice, the docs table


def test_every_reason_has_advice_in_the_model_file():
    d = _heidelberg_fit("Thumb_flexion_trial1").to_dict()
    assert d["quality"]["reasons"] and all(r["advice"] for r in d["quality"]["reasons"])
    back = cmcfit.model.FitResult.from_dict(json.loads(json.dumps(d)))
    assert back.quality.reasons[0].advice == d["quality"]["reasons"][0]["advice"]


def test_docs_table_lists_every_code():
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "verdict.md").read_text("utf-8")
    rows = {line.split("|")[1].strip().strip("`"): line.split("|")[2].strip()
            for line in text.splitlines() if line.startswith("| `")}
    assert rows == dict(CODES)


def test_fit_prints_the_advice(tmp_path):
    import subprocess
    import sys

    trial = heidelberg_trial("Thumb_flexion_trial1").source
    r = subprocess.run([sys.executable, "-m", "cmcfit", "fit", trial, "--map", HEIDELBERG, "-o",
                        str(tmp_path / "m.json")], capture_output=True, text=True, check=False,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "WARNING single_repetition" in r.stdout
    assert "  next step: record again" in r.stdout and "advice:" not in r.stdout
    assert r.stdout.count("sits on the thumb proximal phalanx") == 1  # each reason once
    assert "proximal phalanx" not in r.stderr  # no log line repeats a reason
    v = subprocess.run([sys.executable, "-m", "cmcfit", "fit", trial, "--map", HEIDELBERG,
                        "--verbose"], capture_output=True, text=True, check=False, cwd=tmp_path)
    assert "      advice: record a second repetition" in v.stdout


# ---------------------------------------------------------------------------- 5. angle flags


def test_flag_angles():
    theta = np.deg2rad([[0.0, 90, 0], [70.0, 90, 0], [np.nan] * 3, [0.0, 175, 0]])
    flags = flag_angles(theta, {"fe": (-10.0, 60.0), "ps": (80.0, 100.0), "aa": (-20.0, 20.0)})
    assert flags == ["", "fe_range;jump", "", "ps_range;singular"]
    assert flag_counts(flags)["any"] == 2
    with pytest.raises(ValueError, match="Expected margin_deg >= 0"):
        flag_angles(theta, None, margin_deg=-1)


def test_angles_command_flags_and_warns(tmp_path, capsys):
    model = tmp_path / "m.json"
    model.write_text(json.dumps(_heidelberg_fit("Thumb_flexion_trial1").to_dict()))
    other = heidelberg_trial("Thumb_flexion_trial0").source
    main(["angles", str(model), other, "--map", HEIDELBERG, "-o", str(tmp_path / "a.csv")])
    out = capsys.readouterr().out
    assert "flags:" in out and "% of the samples are flagged" in out
    assert "the model's verdict is WARNING" in out
    lines = (tmp_path / "a.csv").read_text().splitlines()
    assert lines[0] == "time_s,fe_deg,ps_deg,aa_deg,flags"
    assert any(line.endswith(",fe_range;ps_range;aa_range") for line in lines[1:])
    check = check_angles(json.loads(model.read_text()), np.zeros((3, 3)) + np.deg2rad(20))
    assert check.verdict == "warning" and check.counts["any"] >= 0


# ------------------------------------------------------------ 6. the verdict where people look


def test_export_records_the_verdict_and_refuses_unreliable(tmp_path, capsys):
    model = tmp_path / "m.json"
    model.write_text(json.dumps(_heidelberg_fit("Thumb_flexion_trial1").to_dict()))
    (path,) = export_model(model, "urdf", tmp_path / "m.urdf")
    text = path.read_text()
    assert text.startswith('<?xml') and "cmcfit verdict: warning" in text
    assert "advice:" in text
    d = json.loads(model.read_text())
    d["quality"]["verdict"] = "unreliable"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(d))
    with pytest.raises(UnreliableError, match="bad.json: the model's verdict is unreliable"):
        export_model(bad, "all", tmp_path / "out")
    assert not (tmp_path / "out").exists()
    with pytest.raises(SystemExit) as exc:
        main(["export", str(bad), "--format", "osim", "-o", str(tmp_path / "b.osim")])
    assert exc.value.code == 3 and not (tmp_path / "b.osim").exists()
    capsys.readouterr()
    main(["export", str(bad), "--format", "osim", "-o", str(tmp_path / "b.osim"),
          "--allow-unreliable"])
    assert "cmcfit verdict: unreliable" in (tmp_path / "b.osim").read_text()
    assert "verdict is UNRELIABLE" in capsys.readouterr().err
    assert "- -" in verdict_comment({"verdict": "warning", "reasons": [
        {"code": "x", "severity": "warning", "message": "use --side", "advice": ""}]})


def test_hand_report_starts_with_the_verdict(tmp_path):
    from cmcfit.report import write_hand_report

    r = _heidelberg_fit("Thumb_flexion_trial1")
    files = write_hand_report(r, [heidelberg_trial("Thumb_flexion_trial1")],
                              tmp_path / "hand.html", marker_map=resolve_map(HEIDELBERG),
                              side="right", figures=False)
    page = files.page.read_text()
    first = page.index('<section id="verdict">')
    assert first < page.index('<section id="summary">') and first < page.index("data-plot")
    assert "What to do:" in page[first:page.index('<section id="summary">')]


# ------------------------------------------------------------------------------ 7. first steps


def test_first_steps(tmp_path, capsys):
    from pathlib import Path

    from cmcfit.names import PRESET_NAMES

    trial = heidelberg_trial("Thumb_flexion_trial1").source
    with pytest.raises(SystemExit) as exc:
        main(["fit", trial, "--map", "qualisys-heidelberg"])
    assert exc.value.code == 2
    assert "is a preset: write --map preset:qualisys-heidelberg" in capsys.readouterr().err
    with pytest.raises(InputError, match="`cmcfit markers .*` lists them"):
        cmcfit.fit_hand([heidelberg_trial("Thumb_flexion_trial1")], marker_map="H1=NOPE")
    main(["fit", trial, "--map", HEIDELBERG])
    assert "no -o given: the model was not written" in capsys.readouterr().out
    from click.testing import CliRunner

    from cmcfit.cli import cli

    help_text = " ".join(CliRunner().invoke(cli, ["fit", "--help"]).output.split())
    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text("utf-8")
    for name in PRESET_NAMES:
        assert f"preset:{name}" in help_text and f"preset:{name}" in readme
    model = tmp_path / "m.json"
    model.write_text(json.dumps(_heidelberg_fit("Thumb_flexion_trial1").to_dict()))
    with pytest.raises(InputError, match="looks like a file name: --format all writes"):
        export_model(model, "all", tmp_path / "x.osim")
    assert not (tmp_path / "x.osim").exists()
