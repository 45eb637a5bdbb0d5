"""One next step per fit (cmcfit.fitting.advice, docs/verdict.md "The next step"): the decision
table, the step consistent with what was reported, and the advice graph walked on the
lab-mistake cases (benchmarks/lab_mistakes.py) until it ends."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import cmcfit
from cmcfit.fitting.advice import ACTIONS, TABLE, fit_command, next_step
from cmcfit.io import MarkerMap, resolve_map
from cmcfit.names import DEFAULT_METHOD
from cmcfit.results import CODES, Quality, Reason

DATA = Path(__file__).parent / "data"
HD = DATA / "heidelberg"
C3D = DATA / "c3d" / "Sample01" / "Eb015pi.c3d"
HMAP = "preset:qualisys-heidelberg"
FOOT = "H1=RFT1,H2=RFT2,H3=RFT3,T1=LFT1,T2=LFT2,T3=LFT3"
#: Steps that end the advice: the fit is usable (ok or warning), or record again.
ENDS = {"use", "accept", "record", "relabel"}


def _hd(name: str) -> Path:
    return HD / f"Thumb_{name}.csv"


def _phantom(phantom_dir):
    out, truth = phantom_dir
    hand = next(h for h in truth["hands"] if h["side"] == "right")
    mm = MarkerMap.from_toml(out / "protocol_right.toml")
    return [out / t for t in hand["trials"]], replace(mm, side=None)


def _swapped(mm: MarkerMap, a: str, b: str) -> MarkerMap:
    labels = dict(mm.labels)
    labels[a], labels[b] = labels[b], labels[a]
    return replace(mm, labels=labels)


def _apply(step, trials, mm, side):
    """The inputs the step says to fit next."""
    if step.action == "fit_alone":
        return [trials[step.repetition - 1]], mm, side
    assert step.action == "refit" and step.changes, step
    side = step.changes.get("side", side)
    if "swap" in step.changes:
        mm = _swapped(mm, *step.changes["swap"])
    if "order" in step.changes:
        labels = dict(mm.labels)
        for have, want in zip(("T1", "T2", "T3"), step.changes["order"]):
            labels[want] = mm.labels[have]
        mm = replace(mm, labels=labels)
    return trials, mm, side


def walk(trials, mm, side="right", limit=5):
    """Follow the next steps from a fit until one ends the advice; fail on a loop."""
    seen, path = set(), []
    for _ in range(limit):
        key = (tuple(map(str, trials)), tuple(mm.labels.items()), mm.h3_side, side)
        assert key not in seen, f"the advice goes round in a circle: {path}"
        seen.add(key)
        r = cmcfit.fit_hand(trials, marker_map=mm, side=side)
        step = next_step(r)
        assert r.quality.next_step == step.text
        path.append((len(trials), side, r.quality.verdict, step.action))
        if step.action in ENDS:
            if step.action in ("use", "accept"):
                assert r.quality.verdict in ("ok", "warning"), path
            if step.action == "record":
                assert step.text.startswith("record") and "with" in step.text, step.text
            return path, r
        trials, mm, side = _apply(step, trials, mm, side)
    raise AssertionError(f"no end after {limit} steps: {path}")


def _cases(phantom_dir):
    reps, mm = _phantom(phantom_dir)
    hd = resolve_map(HMAP)
    out = {f"heidelberg {n}": ([_hd(n)], hd, "right")
           for n in ("abduction_trial0", "abduction_trial1", "flexion_trial0", "flexion_trial1")}
    out["heidelberg abduction 0+1"] = ([_hd("abduction_trial0"), _hd("abduction_trial1")], hd,
                                       "right")
    out["heidelberg flexion 0+1"] = ([_hd("flexion_trial0"), _hd("flexion_trial1")], hd, "right")
    out["phantom as is"] = (reps, mm, "right")
    out["phantom --side left"] = (reps, mm, "left")
    out["phantom H2/H3 swapped"] = (reps, _swapped(mm, "H2", "H3"), "right")
    out["phantom T2/T3 swapped"] = (reps, _swapped(mm, "T2", "T3"), "right")
    out["phantom T1/T2 swapped"] = (reps, _swapped(mm, "T1", "T2"), "right")
    out["gait C3D foot markers"] = ([C3D], resolve_map(FOOT), "right")
    return out


def test_the_advice_graph_has_no_loop_on_the_lab_mistakes(phantom_dir):
    paths = {}
    for name, (trials, mm, side) in _cases(phantom_dir).items():
        paths[name], _ = walk(trials, mm, side)
    # the input mistakes are corrected by one refit, to the fit of the hand as it is
    for name in ("phantom --side left", "phantom H2/H3 swapped", "phantom T2/T3 swapped",
                 "phantom T1/T2 swapped"):
        assert paths[name][0][3] == "refit" and paths[name][-1] == paths["phantom as is"][0], \
            (name, paths[name])
    assert paths["phantom as is"][0][2] in ("ok", "warning")
    # the lab's recordings end at "record again": markers on the metacarpal, a circumduction
    for name, p in paths.items():
        if name.startswith(("heidelberg", "gait")):
            assert p[-1][3] == "record", (name, p)


def test_record_again_says_what_the_recording_needs():
    r = cmcfit.fit_hand([_hd("abduction_trial0")], marker_map=HMAP)
    text = r.quality.next_step
    assert text.startswith("record again")
    assert "thumb metacarpal" in text and "circumduction" in text and "cmcfit check" in text
    assert "at least 20°" not in text  # the ranges were not short of the threshold


def test_a_pair_never_advises_dropping_the_reported_repetition():
    """A cross-validated fit (the published anatomy cost) reports one repetition's answer."""
    pairs = [[_hd("abduction_trial0"), _hd("abduction_trial1")],
             [_hd("flexion_trial0"), _hd("flexion_trial1")],
             [_hd("abduction_trial1"), _hd("flexion_trial1")],
             [_hd("flexion_trial0"), _hd("abduction_trial0")]]
    for trials in pairs:
        r = cmcfit.fit_hand(trials, marker_map=HMAP, method="anatomy")
        kept = r.cross_validation.choice + 1
        for reason in r.quality.reasons:
            if reason.code in ("repetitions_disagree", "cv_mismatch"):
                assert f"fit repetition {3 - kept} alone" not in reason.advice, reason.advice
                assert f"drop repetition {kept}" not in reason.advice
        assert f"leaving out repetition {kept}" not in r.quality.next_step


def test_the_final_model_is_judged_as_a_model():
    r = cmcfit.fit_hand([_hd("abduction_trial0"), _hd("abduction_trial1")], marker_map=HMAP)
    model = [x for x in r.quality.reasons if x.message.startswith("the reported model")]
    assert model and all(x.repetition is None for x in model)
    if r.rms_mm > 6:
        assert any(x.code in ("high_rms", "very_high_rms") for x in model)


@pytest.mark.parametrize("mode", [{"repetitions": "joint"}, {"method": "hybrid"}])
def test_joint_and_hybrid_fits_are_judged_at_the_boundary(mode):
    r = cmcfit.fit_hand([_hd("flexion_trial0"), _hd("flexion_trial1")], marker_map=HMAP, **mode)
    f = r.evaluation.feasibility
    adm = r.optimizer.options.admissible
    if f.boundary_distance_deg(adm) < 0.5 or not f.admissible(adm):
        assert {"on_boundary", "inadmissible"} & set(r.quality.codes), r.quality.codes


def test_every_code_has_a_row_and_every_row_an_action():
    covered = set().union(*(codes for codes, _ in TABLE))
    assert covered == set(CODES)
    assert {a for _, a in TABLE} <= set(ACTIONS)


def test_the_next_step_is_in_the_model_file_and_printed_last(tmp_path):
    out = tmp_path / "m.json"
    r = subprocess.run([sys.executable, "-m", "cmcfit", "fit", str(_hd("flexion_trial1")),
                        "--map", HMAP, "-o", str(out)], capture_output=True, text=True,
                       check=False, timeout=600)
    assert r.returncode == 0, r.stderr
    q = json.loads(out.read_text())["quality"]
    lines = r.stdout.splitlines()
    block = lines[1:next(i for i, ln in enumerate(lines) if ln.startswith("  FE axis"))]
    assert block[-1] == f"  next step: {q['next_step']}"
    codes = [ln.split()[1] for ln in block[1:-1]]
    assert len(codes) == len(set(codes))  # each code once
    assert "WARNING cmcfit.io.markermap" not in r.stderr  # the reason says it, not a log line
    assert "advice:" not in r.stdout
    v = subprocess.run([sys.executable, "-m", "cmcfit", "fit", str(_hd("flexion_trial1")),
                        "--map", HMAP, "--verbose"], capture_output=True, text=True,
                       check=False, timeout=600)
    assert v.stdout.count("advice:") == len(q["reasons"])


def test_a_fit_repr_leads_with_its_verdict_and_next_step():
    r = cmcfit.fit_hand([_hd("flexion_trial1")], marker_map=HMAP)
    text = repr(r)
    # the command of a step names the method unless it is the default
    assert r.model.method == DEFAULT_METHOD
    assert "--method" not in fit_command(r, ["rep1.csv"])
    anatomy = replace(r, model=replace(r.model, method="anatomy"))
    assert fit_command(anatomy, ["rep1.csv"]).endswith("--side right --method anatomy")
    assert text.startswith(f"FitResult(verdict={r.quality.verdict!r}")
    assert "next_step=" in text.split("fe_axis")[0]
    html = r._repr_html_()
    assert html.index(r.quality.verdict.upper()) < html.index("FE axis")
    assert "next step" in html


def test_an_old_model_file_reads_without_next_step_or_repetition():
    q = Quality.of([Reason("high_rms", 7.0, "x", "y", repetition=2)])
    d = q.to_dict()
    assert d["reasons"][0]["repetition"] == 2 and "next_step" not in d
    del d["reasons"][0]["repetition"]
    back = Quality.from_dict(d)
    assert back.reasons[0].repetition is None and back.next_step == ""
    assert np.isfinite(back.reasons[0].value)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "cmcfit", *map(str, args)], capture_output=True,
                          text=True, check=False, timeout=600)


def test_angles_use_the_map_the_model_remembers(tmp_path):
    model = tmp_path / "m.json"
    assert _cli("fit", _hd("flexion_trial1"), "--map", HMAP, "-o", model).returncode == 0
    data = json.loads(model.read_text())
    assert data["marker_map"]["given"] == HMAP and data["marker_map"]["h3_side"] == "ulnar"
    r = _cli("angles", model, _hd("abduction_trial0"), "-o", tmp_path / "a.csv")
    assert r.returncode == 0, r.stderr
    assert f"the model's map ({HMAP}), right hand" in r.stdout
    assert (tmp_path / "a.csv").read_text().count("\n") > 100
    # an explicit --map wins: the identity map does not fit these labels
    r = _cli("angles", model, _hd("abduction_trial0"), "--map", "preset:default", "-o",
             tmp_path / "b.csv")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "H1" in r.stderr
    # a model file written before it remembered its map: as before, --map is needed
    del data["marker_map"]
    old = tmp_path / "old.json"
    old.write_text(json.dumps(data))
    r = _cli("angles", old, _hd("abduction_trial0"), "-o", tmp_path / "c.csv")
    assert r.returncode == 2 and "cmcfit: error:" in r.stderr


def test_a_malformed_remembered_map_is_an_input_error():
    from cmcfit.errors import InputError
    from cmcfit.model import JointModel

    r = cmcfit.fit_hand([_hd("flexion_trial1")], marker_map=HMAP)
    data = r.to_dict()
    data["marker_map"] = ["H1"]
    with pytest.raises(InputError, match="`marker_map` must be a table with `labels`"):
        JointModel.from_dict(data, source="m.json")
    assert JointModel.from_dict(r.to_dict()).marker_map == r.model.marker_map
