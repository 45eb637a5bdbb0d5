"""The verdict wired end to end: computed on every fit, typed in the model file, settable
thresholds and admissible set (API, CLI, manifest), printed by `cmcfit fit`, `--strict`, and the
Heidelberg trials through the command line."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

import cmcfit
from cmcfit.errors import InputError
from cmcfit.fitting.costs import Admissible
from cmcfit.fitting.verdict import (
    CODES,
    VERDICTS,
    Quality,
    QualityThresholds,
    Reason,
)
from cmcfit.io.manifest import read_manifest
from cmcfit.io.thresholds import read_thresholds
from cmcfit.model import FitResult
from cmcfit.options import changed_fields
from cmcfit.study import tasks_of
from cmcfit.summary import verdict_count_lines, verdict_lines
from cmcfit.tables import hand_rows, summary_rows, verdict_counts

HEIDELBERG = Path(__file__).parent / "data" / "heidelberg"
#: Codes about a search, which the constant method (no search) never gives.
SEARCH_CODES = {"literal_degenerate", "inadmissible", "on_boundary", "ambiguous"}


def run(*args):
    return subprocess.run([sys.executable, "-m", "cmcfit", *map(str, args)], capture_output=True,
                          check=False, text=True, timeout=600)


def _hand(phantom_dir, side="right"):
    out, truth = phantom_dir
    hand = next(h for h in truth["hands"] if h["side"] == side)
    return [out / t for t in hand["trials"]], out / f"protocol_{side}.toml"


@pytest.fixture(scope="module")
def fits(phantom_dir):
    trials, protocol = _hand(phantom_dir)
    return {m: cmcfit.fit_hand(trials, marker_map=protocol, method=m,
                               options=cmcfit.SearchOptions(kind="paper", restarts=2))
            for m in ("constant", "anatomy", "recon3", "recon2")}


def test_every_method_gets_a_typed_verdict_that_round_trips(fits):
    for method, result in fits.items():
        q = result.quality
        assert isinstance(q, Quality) and q.verdict in VERDICTS, method
        assert all(r.code in CODES for r in q.reasons)
        data = json.loads(json.dumps(result.to_dict()))
        assert data["quality"]["verdict"] == q.verdict
        assert all({"code", "value", "message"} <= set(r) for r in data["quality"]["reasons"])
        back = FitResult.from_dict(data)
        assert back.quality == q and back == result
    assert not SEARCH_CODES & set(fits["constant"].quality.codes)


def test_a_model_file_without_quality_reads_as_none(fits):
    data = fits["anatomy"].to_dict()
    del data["quality"]
    back = FitResult.from_dict(data)
    assert back.quality is None
    assert verdict_lines(back.quality)[0].startswith("  verdict: none")


def test_thresholds_are_settable_in_the_api(phantom_dir):
    trials, protocol = _hand(phantom_dir)
    strict = QualityThresholds(min_samples=10**6, min_range_deg=179.0)
    r = cmcfit.fit_hand(trials, marker_map=protocol, method="constant", thresholds=strict)
    assert {"few_samples", "unidentified_dof"} <= set(r.quality.codes)
    assert r.quality.verdict == "unreliable"


def test_constant_gets_the_range_checks_of_its_axes(fits):
    reps = fits["constant"].repetitions
    assert all(rep.feasibility is not None for rep in reps)


def test_verdict_lines_put_the_worst_first():
    q = Quality.of([Reason("high_rms", 7.0, "rms 7 mm"),
                    Reason("on_boundary", 0.1, "on the boundary")])
    lines = verdict_lines(q)
    assert lines[0].startswith("  verdict: UNRELIABLE (2 reasons")
    assert lines[1].startswith("    UNRELIABLE on_boundary") and "WARNING high_rms" in lines[2]


def test_hand_rows_and_summary_count_the_verdicts(fits):
    models = list(fits.values())
    models[1] = replace(models[1], quality=Quality.of([Reason("high_rms", 7.0, "x")]))
    models[2] = replace(models[2], quality=Quality.of([Reason("on_boundary", 0.1, "y"),
                                                       Reason("high_rms", 7.0, "x")]))
    rows = hand_rows(models)
    assert rows[1].verdict == "warning" and rows[1].reasons == "high_rms"
    assert rows[2].verdict == "unreliable" and rows[2].reasons == "on_boundary;high_rms"
    methods = [m.model.method for m in models]
    counts = verdict_counts(rows, methods)
    assert counts["anatomy"]["warning"] == 1 and counts["recon3"]["unreliable"] == 1
    summary = {r["method"]: r for r in summary_rows(rows, methods)}
    assert summary["recon3"]["n_unreliable"] == 1 and summary["anatomy"]["n_warning"] == 1
    lines = verdict_count_lines(rows, methods)
    assert any(line.startswith("  recon3") and "1 unreliable" in line for line in lines)
    assert "over all hands" in lines[-1]
    assert lines[1].startswith(f"  {methods[0]:<9} ")  # the published names keep their column


def test_verdict_count_lines_keep_one_column_for_long_method_names(fits):
    model = fits["anatomy"]
    long = replace(model, model=replace(model.model, method="anatomy-robust"))
    lines = verdict_count_lines(hand_rows([model, long]), ["anatomy", "anatomy-robust"])
    assert lines[1].index(" ok,") == lines[2].index(" ok,")


def test_read_thresholds(tmp_path):
    good = tmp_path / "q.toml"
    good.write_text("[quality]\nmin_range_deg = 15\nmin_samples = 100\n")
    th = read_thresholds(good)
    assert th.min_range_deg == 15.0 and th.min_samples == 100 and th.cv_ratio == 1.5
    for text, words in (("[quality]\nmin_rang_deg = 15\n", "min_rang_deg"),
                        ("[quality]\nmin_range_deg = 'x'\n", "min_range_deg"),
                        ("[quality]\ncv_ratio = 0.5\n", "cv_ratio"),
                        ("min_range_deg = 15\n", "[quality]"),
                        ("[quality\n", "TOML")):
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(InputError, match="bad.toml") as err:
            read_thresholds(bad)
        assert words in str(err.value)


def test_manifest_admissible_and_quality(phantom_dir, tmp_path):
    out, _ = phantom_dir
    text = (out / "study.toml").read_text()
    m0 = read_manifest(out / "study.toml")
    edited = text.replace("[defaults]", "[defaults]\nadmissible = { max_range_deg = 170.0 }", 1)
    edited += "\n[quality]\nmin_range_deg = 15.0\n"
    p = out / "study_verdict.toml"
    p.write_text(edited)
    try:
        m = read_manifest(p)
        assert m.admissible == Admissible(max_range_deg=170.0)
        assert m.quality == QualityThresholds(min_range_deg=15.0)
        assert changed_fields(m.quality) == {"min_range_deg": 15.0}
        t0, t = tasks_of(m0)[0], tasks_of(m)[0]
        assert t.admissible == Admissible(max_range_deg=170.0)
        assert t.fingerprint() != t0.fingerprint()  # another set: the fit is redone
        for bad, words in (("admissible = { max_range_deg = 0.0 }", "max_range_deg"),
                           ("admissible = { top = 1 }", "top")):
            p.write_text(text.replace("[defaults]", f"[defaults]\n{bad}", 1))
            with pytest.raises(InputError, match=words):
                read_manifest(p)
        p.write_text(text + "\n[quality]\nnope = 1\n")
        with pytest.raises(InputError, match="nope"):
            read_manifest(p)
    finally:
        p.unlink()


@pytest.mark.slow
def test_cli_admissible_options_are_recorded(phantom_dir, tmp_path):
    trials, protocol = _hand(phantom_dir)
    model = tmp_path / "m.json"
    r = run("fit", *trials, "--map", protocol, "--search", "paper", "--restarts", "2",
            "--max-range-deg", "170", "--singularity-margin-deg", "5", "-o", model)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[1].startswith("  verdict: ")  # first thing after the header
    adm = json.loads(model.read_text())["optimizer"]["admissible"]
    assert adm == {"enabled": True, "max_range_deg": 170.0, "singularity_margin_deg": 5.0}
    r = run("fit", *trials, "--map", protocol, "--search", "paper", "--restarts", "2",
            "--admissible", "off", "-o", model)
    assert r.returncode == 0, r.stderr
    data = json.loads(model.read_text())
    assert data["optimizer"]["admissible"]["enabled"] is False
    assert FitResult.from_dict(data).optimizer.options.admissible == Admissible(
        enabled=False)
    r = run("fit", *trials, "--map", protocol, "--max-range-deg", "0", "-o", model)
    assert r.returncode == 2 and "--max-range-deg" in r.stderr
    assert "Traceback" not in r.stderr


def test_cli_help_shows_the_dataclass_defaults():
    r = run("fit", "--help")
    text = " ".join(r.stdout.split())
    assert "--admissible [on|off]" in text and "default: on" in text
    assert "default: 180.0" in text and "default: 10.0" in text
    assert "--strict" in text and "--quality-thresholds" in text


@pytest.mark.slow
def test_cli_quality_thresholds_file(phantom_dir, tmp_path):
    trials, protocol = _hand(phantom_dir)
    q = tmp_path / "q.toml"
    q.write_text("[quality]\nmin_samples = 1000000\n")
    r = run("fit", *trials, "--map", protocol, "--method", "constant", "--quality-thresholds", q)
    assert r.returncode == 0, r.stderr
    assert "WARNING few_samples" in r.stdout
    q.write_text("[quality]\nmin_sample = 3\n")
    model = tmp_path / "m.json"
    r = run("fit", *trials, "--map", protocol, "--method", "constant", "--quality-thresholds",
            q, "-o", model)
    assert r.returncode == 2 and "q.toml" in r.stderr and "min_sample" in r.stderr
    assert not model.exists() and "Traceback" not in r.stderr


@pytest.mark.slow
def test_cli_on_heidelberg_prints_the_verdict_and_strict_exits_3(tmp_path):
    """abduction 0 has no admissible axes (docs/admissible.md, "Real trials"): unreliable, so
    --strict exits 3 and writes neither the model nor the report; flexion 1 is a warning (one
    repetition, d on its prior, a thumb segment that is not rigid and nearly collinear, and the
    anatomy cost's calibrated AA cone wider than an ok fit's), so --strict writes it."""
    model, page = tmp_path / "m.json", tmp_path / "r.html"
    # the published anatomy cost, whose admissible set and d prior the verdicts below are of
    r = run("fit", HEIDELBERG / "Thumb_abduction_trial0.csv", "--map",
            "preset:qualisys-heidelberg", "--method", "anatomy", "--strict", "-o", model,
            "--report", page, "--no-report-figures")
    assert r.returncode == 3, r.stderr
    lines = r.stdout.splitlines()
    assert lines[1].startswith("  verdict: UNRELIABLE")
    assert "UNRELIABLE inadmissible" in r.stdout and "literal_degenerate" in r.stdout
    assert "--strict" in r.stderr and "nothing written" in r.stderr
    assert list(tmp_path.iterdir()) == []
    r = run("fit", HEIDELBERG / "Thumb_flexion_trial1.csv", "--map",
            "preset:qualisys-heidelberg", "--method", "anatomy", "--strict", "-o", model)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines()[1].startswith("  verdict: WARNING")
    q = json.loads(model.read_text())["quality"]
    assert q["verdict"] == "warning" and {r["code"] for r in q["reasons"]} == {
        "single_repetition", "on_prior", "non_rigid_segment", "thin_triangle", "wide_cone"}
