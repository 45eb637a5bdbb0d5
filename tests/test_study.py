"""Cohort studies: manifest, tables, determinism across executors, resume, failures, signals."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cmcfit.errors import InputError
from cmcfit.io.manifest import read_manifest
from cmcfit.io.tables import read_table
from cmcfit.names import STUDY_DEFAULT_METHODS
from cmcfit.simulate import PhantomOptions, simulate_cohort
from cmcfit.study import run_study, task_seed, tasks_of

TABLES = ("hands.csv", "table2_axes.csv", "table3_rom.csv", "table4_repeatability.csv",
          "summary.csv")
VOLATILE = {"elapsed_s", "wall_s", "pid", "search_time_s"}


def _strip(obj):
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in VOLATILE}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _models(out: Path) -> dict:
    return {p.name: _strip(json.loads(p.read_text())) for p in sorted((out / "models").glob(
        "*.json"))}


def _tables(out: Path) -> dict:
    return {t: (out / t).read_text() for t in TABLES}


#: Hands of the cohort below, and its hand-approach fits (the manifest's default methods: the
#: published four and the default method, hybrid).
HANDS = 6
FITS = HANDS * len(STUDY_DEFAULT_METHODS)


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    """Three subjects, both hands, 1500 samples per repetition, and its study on 2 workers."""
    base = tmp_path_factory.mktemp("cohort")
    simulate_cohort(base / "data", n_subjects=3, options=PhantomOptions(n_samples=1500), seed=11)
    manifest = read_manifest(base / "data" / "study.toml")
    assert manifest.methods == ("constant", "anatomy", "recon3", "recon2", "hybrid")
    ref = base / "ref"
    result = run_study(manifest, ref, workers=2)
    assert not result.failures and len(result.fitted) == FITS == 30
    return manifest, ref


# ------------------------------------------------------------------------------- manifest


def _write(tmp_path, text):
    p = tmp_path / "study.toml"
    p.write_text(text)
    return p


HAND = '[[hands]]\nsubject = "S01"\nside = "right"\ntrials = ["a.trc"]\n'


@pytest.mark.parametrize("text, match", [
    ("[defaults]\nseed = 1\n", "no \\[\\[hands\\]\\] entries"),
    ("", "file is empty"),
    ("[defaults]\nmethods = ['anatomy', 'magic']\n" + HAND, "defaults.methods must be"),
    ("[defaults]\nweights = { sigma = 1 }\n" + HAND, "defaults.weights may hold"),
    ("[defaults]\nweights = { sigma_ps_deg = 0 }\n" + HAND,
     "defaults.weights: Expected `sigma_ps_deg` > 0"),
    ("[defaults]\nsearch = 'fast'\n" + HAND, "defaults.search must be"),
    (HAND.replace('"right"', '"middle"'), "side must be 'right' or 'left'"),
    (HAND + HAND, "S01 right appears twice"),
    (HAND.replace('["a.trc"]', '["a", "b", "c"]'), "trials must be a list of one or two"),
    (HAND.replace('"S01"', '"S 01"'), "may hold only letters"),
    (HAND + "colour = 'red'\n", "unknown key"),
    ("[[hands\n", "not valid TOML"),
])
def test_manifest_errors(tmp_path, text, match):
    p = _write(tmp_path, text)
    with pytest.raises(InputError, match=match) as info:
        read_manifest(p)
    assert str(p) in str(info.value)


def test_manifest_paths_maps_and_defaults(tmp_path):
    p = _write(tmp_path, '[defaults]\nmap = { H1 = "A" }\nmethods = ["anatomy"]\nseed = 4\n'
               + HAND + '[[hands]]\nsubject = "S02"\nside = "left"\ntrials = ["x/b.trc"]\n'
               'map = "preset:vicon-left"\n')
    m = read_manifest(p)
    assert m.methods == ("anatomy",) and m.seed == 4
    assert m.hands[0].trials == (tmp_path.resolve() / "a.trc",)
    assert m.hands[0].marker_map.labels["H1"] == "A"
    assert m.hands[1].marker_map.labels["H1"] == "LMC3B"
    assert m.hands[1].trials == (tmp_path.resolve() / "x" / "b.trc",)


@pytest.mark.slow
def test_seeds_depend_on_hand_and_approach_only(cohort):
    manifest, _ = cohort
    tasks = tasks_of(manifest)
    assert len({t.seed for t in tasks}) == len(tasks)
    t = tasks[5]
    assert t.seed == task_seed(manifest.seed, t.subject, t.side, t.method)


# --------------------------------------------------------------------------------- tables


@pytest.mark.slow
def test_outputs_and_tables(cohort):
    manifest, ref = cohort
    models = sorted(p.name for p in (ref / "models").glob("*.json"))
    assert len(models) == FITS and "S01_left_recon2.json" in models
    assert "S01_left_hybrid.json" in models
    for t in TABLES:
        assert (ref / t).is_file()
    for t in TABLES[1:]:
        assert (ref / t.replace(".csv", ".md")).read_text().startswith("# ")
    rows = read_table(ref / "hands.csv")
    need = {"subject", "side", "method", "fe_x", "fe_y", "fe_z", "aa_x", "aa_y", "aa_z", "d_mm",
            "skew_deg", "rom_fe_deg", "rom_aa_deg", "rom_ps_deg", "rms_mm", "cost_total",
            "rep1_fe_x", "rep2_aa_z", "diff_fe_deg", "diff_aa_deg", "diff_skew_deg", "diff_d_mm"}
    assert need <= set(rows[0])
    assert [r["method"] for r in rows[:len(manifest.methods)]] == list(manifest.methods)
    t2 = read_table(ref / "table2_axes.csv")
    for r in t2:  # plain numbers, whatever numpy type they were computed in
        float(r["mean_x"]), float(r["angle_to_constant_deg"])
    for r in rows:
        float(r["fe_x"]), float(r["diff_fe_deg"])
    assert {(r["method"], r["axis"]) for r in t2} == {(m, a) for m in manifest.methods
                                                       for a in ("FE", "AA")}
    const = [r for r in t2 if r["method"] == "constant"]
    assert all(float(r["angle_to_constant_deg"]) < 1e-6 for r in const)
    t4 = {r["method"]: r for r in read_table(ref / "table4_repeatability.csv")}
    assert float(t4["constant"]["fe_within_5deg"]) == 1.0
    assert "Published (Chang & Pollard 2008" in (ref / "summary.md").read_text()
    # the verdicts: per hand in hands.csv, counted per approach in the summary and study.json
    from cmcfit.fitting.verdict import CODES, VERDICTS

    assert all(r["verdict"] in VERDICTS for r in rows)
    assert all(c in CODES for r in rows for c in filter(None, str(r["reasons"]).split(";")))
    summary = {r["method"]: r for r in read_table(ref / "summary.csv")}
    spec = json.loads((ref / "study.json").read_text())
    for method in manifest.methods:
        sel = [r for r in rows if r["method"] == method]
        for v in ("warning", "unreliable"):
            n = sum(r["verdict"] == v for r in sel)
            assert int(summary[method][f"n_{v}"]) == n == spec["verdict_counts"][method][v]
    assert len(spec["verdicts"]) == FITS
    assert spec["verdicts"]["S01_left_recon2"]["verdict"] in VERDICTS
    assert "whatever their verdict" in (ref / "summary.md").read_text()


@pytest.mark.slow
def test_phantom_reproduces_the_robust_findings(cohort):
    """What the phantom reproduces robustly (see the closing note of the study for the rest)."""
    _, ref = cohort
    rows = read_table(ref / "hands.csv")

    def col(method, key):
        return np.array([float(r[key]) for r in rows if r["method"] == method])

    # the anatomy cost keeps the AA axis distal to the FE axis in every hand
    assert np.all(col("anatomy", "d_mm") > 0)
    # its PS range is smaller than that of the constant axes and of the 3-DOF reconstruction
    for other in ("constant", "recon3"):
        assert col("anatomy", "rom_ps_deg").mean() < col(other, "rom_ps_deg").mean()
    # its FE axis is more repeatable between repetitions than the reconstruction approaches'
    for other in ("recon3", "recon2"):
        assert col("anatomy", "diff_fe_deg").mean() < col(other, "diff_fe_deg").mean()


# ------------------------------------------------------------------ executors and resuming


@pytest.mark.slow
def test_one_worker_gives_the_same_results(cohort, tmp_path):
    manifest, ref = cohort
    run_study(manifest, tmp_path / "one", workers=1)
    assert _models(tmp_path / "one") == _models(ref)
    assert _tables(tmp_path / "one") == _tables(ref)


@pytest.mark.slow
@pytest.mark.cluster
def test_dask_cluster_gives_the_same_results(cohort, tmp_path):
    distributed = pytest.importorskip("distributed")
    manifest, ref = cohort
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", scheduler_port=0, dashboard_address=None,
                                  silence_logs=40) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        result = run_study(manifest, tmp_path / "dask", scheduler=cluster.scheduler_address)
        with distributed.Client(cluster) as client:
            assert len(client.scheduler_info()["workers"]) == 2
    assert len(result.fitted) == FITS
    pids = {json.loads(p.read_text())["study"]["pid"] for p in (tmp_path / "dask" / "models"
                                                                ).glob("*.json")}
    assert os.getpid() not in pids and len(pids) >= 1
    assert _models(tmp_path / "dask") == _models(ref)
    assert _tables(tmp_path / "dask") == _tables(ref)


@pytest.mark.slow
@pytest.mark.cluster
def test_unreachable_scheduler_is_a_clear_error(cohort, tmp_path):
    pytest.importorskip("distributed")
    manifest, _ = cohort
    with pytest.raises(InputError, match="cannot reach the Dask scheduler"):
        run_study(manifest, tmp_path / "x", scheduler="tcp://127.0.0.1:9")


@pytest.mark.slow
def test_resume_skips_done_work_and_force_redoes_it(cohort, tmp_path):
    manifest, ref = cohort
    out = tmp_path / "resume"
    shutil.copytree(ref, out)
    victim = out / "models" / "S02_left_anatomy.json"
    victim.unlink()
    before = {p.name: p.stat().st_mtime_ns for p in (out / "models").glob("*.json")}
    result = run_study(manifest, out, workers=2)
    assert result.fitted == ["S02_left_anatomy"] and len(result.skipped) == FITS - 1
    assert before == {p.name: p.stat().st_mtime_ns for p in (out / "models").glob("*.json")
                      if p.name != victim.name}
    assert _tables(out) == _tables(ref)
    result = run_study(manifest, out, workers=2, force=True)
    assert len(result.fitted) == FITS and not result.skipped


@pytest.mark.slow
def test_failed_hand_is_recorded_and_the_study_goes_on(cohort, tmp_path):
    manifest, _ref = cohort
    data = manifest.path.parent
    bad = tmp_path / "data"
    shutil.copytree(data, bad)
    (bad / "S03_left_rep2.trc").write_text("not a trc file\n")
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "cmcfit", "study", bad / "study.toml", "-o", out,
                        "--workers", "2"], capture_output=True, text=True, timeout=600,
                       check=False)
    assert r.returncode == 1
    assert "Traceback" not in r.stderr
    assert f"{len(manifest.methods)} fit(s) failed" in r.stderr and "S03_left_anatomy" in r.stderr
    failures = json.loads((out / "failures.json").read_text())
    assert sorted(failures) == [f"S03_left_{m}" for m in sorted(manifest.methods)]
    assert all("S03_left_rep2.trc" in v for v in failures.values())
    assert len(list((out / "models").glob("*.json"))) == FITS - len(manifest.methods)
    assert "S03" not in [row["subject"] for row in read_table(out / "hands.csv")
                         if row["side"] == "left"]


@pytest.mark.slow
def test_killed_study_resumes_without_refitting(cohort, tmp_path):
    """A real SIGKILL to the study's process group half-way; the rerun completes the study."""
    manifest, ref = cohort
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "cmcfit", "study", manifest.path, "-o", out,
                             "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    models = out / "models"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and len(list(models.glob("*.json"))) < 8:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=60)
    done = {p.name: p.read_bytes() for p in models.glob("*.json")}
    assert 8 <= len(done) < FITS
    for content in done.values():
        json.loads(content)  # every model file is complete
    r = subprocess.run([sys.executable, "-m", "cmcfit", "study", manifest.path, "-o", out,
                        "--workers", "2"], capture_output=True, text=True, timeout=600,
                       check=False)
    assert r.returncode == 0, r.stderr
    assert f"{len(done)} hand-approach fits already done" in r.stderr
    assert f"{FITS - len(done)} fitted, {len(done)} already done" in r.stdout
    assert "Verdicts (hands per approach):" in r.stdout  # the counts, over all the fits
    assert all(re.search(rf"\n  {m} +\d+ ok, \d+ warning, \d+ unreliable", r.stdout)
               for m in manifest.methods)
    for name, content in done.items():
        assert (models / name).read_bytes() == content  # not refitted
    assert not list(models.glob(".*.tmp"))  # a write cut short by the kill is cleaned up
    assert _tables(out) == _tables(ref)
