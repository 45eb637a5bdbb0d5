"""Weight sensitivity (cmcfit.sensitivity, ``cmcfit sensitivity``): the draws, the refits on
1 and 2 workers and on a Dask cluster, resuming, warm against cold, the tables and the CLI."""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np
import pytest
from scipy.stats import spearmanr

from cmcfit.io.manifest import read_manifest
from cmcfit.report.sensitivity_figures import binned_dependence
from cmcfit.sensitivity import (
    OUTPUTS,
    WEIGHTS,
    Ranges,
    draw_weights,
    ordering_breaks,
    run_sensitivity,
    spearman_table,
    write_outputs,
)

DRAWS = 3


def _run(*args):
    return subprocess.run([sys.executable, "-m", "cmcfit", *map(str, args)],
                          check=False, capture_output=True, text=True, timeout=600)


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def manifest(phantom_dir):
    out, _ = phantom_dir
    return read_manifest(out / "study.toml")


@pytest.fixture(scope="module")
def one_worker(manifest, tmp_path_factory):
    out = tmp_path_factory.mktemp("sens1")
    r = run_sensitivity(manifest, out, draws=DRAWS, seed=3, workers=1)
    write_outputs(r, Ranges(), 3, "warm", figures=False)
    return r


# ------------------------------------------------------------------------------- the draws


def test_draws_are_a_latin_hypercube_in_the_ranges():
    ranges = Ranges(sigma_ps_deg=(1.0, 3.0), mu_d_mm=(-2.0, 6.0), sigma_d_mm=(4.0, 5.0))
    w = draw_weights(8, ranges, seed=5)
    assert w.shape == (8, 3)
    for j, name in enumerate(WEIGHTS):
        lo, hi = getattr(ranges, name)
        strata = np.floor((w[:, j] - lo) / (hi - lo) * 8).astype(int)
        assert sorted(strata) == list(range(8))  # one draw in each eighth of each range
    np.testing.assert_array_equal(w, draw_weights(8, ranges, seed=5))
    assert not np.array_equal(w, draw_weights(8, ranges, seed=6))


def test_bad_ranges_and_counts():
    with pytest.raises(ValueError, match="low < high"):
        Ranges(mu_d_mm=(5.0, 5.0))
    with pytest.raises(ValueError, match="`sigma_ps_deg` > 0"):
        Ranges(sigma_ps_deg=(0.0, 5.0))
    with pytest.raises(ValueError, match="draws"):
        draw_weights(0)


# ------------------------------------------------------------------------------- the tables


def test_spearman_table_matches_scipy_and_finds_a_monotone_output():
    rng = np.random.default_rng(0)
    rows = []
    for w in draw_weights(40, seed=1):
        r = dict(zip(WEIGHTS, w))
        r.update({o: float(rng.normal()) for o in OUTPUTS})
        r["d_mm"] = float(np.exp(w[1]))  # monotone in mu_d only
        rows.append(r)
    table = {t["output"]: t for t in spearman_table(rows)}
    assert table["d_mm"]["rho_mu_d_mm"] == pytest.approx(1.0)
    x = [r["sigma_ps_deg"] for r in rows]
    y = [r["skew_deg"] for r in rows]
    assert table["skew_deg"]["rho_sigma_ps_deg"] == pytest.approx(spearmanr(x, y).statistic)


def test_ordering_breaks_names_each_break():
    base = {"subject": "S", "side": "right", "draw": 0, "sigma_ps_deg": 5.0, "mu_d_mm": 5.0,
            "sigma_d_mm": 5.0, "d_mm": 4.0, "rom_fe_deg": 80.0, "rom_aa_deg": 40.0,
            "rom_ps_deg": 20.0}
    rows = [base, {**base, "draw": 1, "rom_aa_deg": 90.0},
            {**base, "draw": 2, "rom_ps_deg": 45.0, "d_mm": -1.0}]
    out = ordering_breaks(rows)
    assert [(b["draw"], b["breaks"]) for b in out] == [(1, "aa_gt_fe"),
                                                       (2, "ps_gt_aa;d_negative")]


def test_binned_dependence_means_per_equal_count_bin():
    x = np.arange(20.0)
    b = binned_dependence(x, 2 * x, bins=4)
    np.testing.assert_allclose(b[:, 0], [2, 7, 12, 17])
    np.testing.assert_allclose(b[:, 1], [4, 14, 24, 34])
    # two hands per draw: both rows of a draw fall in its bin
    b = binned_dependence(np.repeat(x, 2), np.tile([0.0, 1.0], 20), bins=4)
    np.testing.assert_allclose(b[:, 1], 0.5)


# ------------------------------------------------------------------------------- the refits


@pytest.mark.slow
def test_refits_cover_every_hand_and_draw(one_worker, manifest):
    rows = one_worker.rows
    assert len(rows) == DRAWS * len(manifest.hands) and not one_worker.failures
    assert [(r["subject"], r["side"], r["draw"]) for r in rows] == [
        (h.subject, h.side, i) for h in manifest.hands for i in range(DRAWS)]
    w = draw_weights(DRAWS, seed=3)
    for r in rows:
        assert [r[k] for k in WEIGHTS] == list(w[r["draw"]])
        assert r["verdict"] in ("admissible", "inadmissible")
        assert 0 <= r["fe_from_nominal_deg"] <= 90 and 0 <= r["aa_from_nominal_deg"] <= 90
    out = one_worker.outdir
    assert len(_rows(out / "sensitivity.csv")) == len(rows)
    assert (out / "correlations.md").is_file() and (out / "summary.md").is_file()
    assert sorted(p.name for p in (out / "nominal").iterdir()) == ["S01_left.json",
                                                                   "S01_right.json"]


@pytest.mark.slow
def test_refit_at_the_nominal_weights_is_the_nominal_fit(manifest, tmp_path):
    from cmcfit.io.results import read_json

    r = run_sensitivity(manifest, tmp_path, draws=2, workers=1,
                        ranges=Ranges(sigma_ps_deg=(5.0, 5.0 + 1e-9), mu_d_mm=(5.0, 5.0 + 1e-9),
                                      sigma_d_mm=(5.0, 5.0 + 1e-9)))
    for row in r.rows:
        nominal = read_json(tmp_path / "nominal" / f"{row['subject']}_{row['side']}.json")
        assert row["fe_from_nominal_deg"] < 0.05 and row["aa_from_nominal_deg"] < 0.05
        assert row["d_mm"] == pytest.approx(nominal["d_mm"], abs=1e-3)
        assert row["rom_fe_deg"] == pytest.approx(nominal["rom_deg"]["fe"], abs=0.05)


@pytest.mark.slow
def test_one_and_two_workers_bit_for_bit(one_worker, manifest, tmp_path):
    r = run_sensitivity(manifest, tmp_path, draws=DRAWS, seed=3, workers=2)
    write_outputs(r, Ranges(), 3, "warm", figures=False)
    assert (tmp_path / "sensitivity.csv").read_bytes() == \
        (one_worker.outdir / "sensitivity.csv").read_bytes()
    assert (tmp_path / "correlations.csv").read_bytes() == \
        (one_worker.outdir / "correlations.csv").read_bytes()


@pytest.mark.slow
def test_rerun_resumes_after_one_result_is_deleted(manifest, tmp_path):
    first = run_sensitivity(manifest, tmp_path, draws=DRAWS, seed=3, workers=1)
    assert first.refitted == DRAWS * 2 and first.skipped == 0
    victim = tmp_path / "draws" / "S01_left" / "00001.json"
    victim.unlink()
    again = run_sensitivity(manifest, tmp_path, draws=DRAWS, seed=3, workers=1)
    assert again.refitted == 1 and again.skipped == DRAWS * 2 - 1
    assert victim.is_file() and again.rows == first.rows
    # other draws (a new seed): every refit is redone, the nominal fits are reused
    other = run_sensitivity(manifest, tmp_path, draws=DRAWS, seed=4, workers=1)
    assert other.refitted == DRAWS * 2 and other.rows != first.rows


@pytest.mark.slow
def test_warm_start_gives_the_cold_answer(one_worker, manifest, tmp_path):
    cold = run_sensitivity(manifest, tmp_path, draws=DRAWS, seed=3, workers=2, start="cold")
    for w, c in zip(one_worker.rows, cold.rows):
        for k in ("fe", "aa"):
            a = np.array([w[f"{k}_{x}"] for x in "xyz"])
            b = np.array([c[f"{k}_{x}"] for x in "xyz"])
            assert np.degrees(np.arccos(min(1.0, abs(a @ b)))) < 0.05
        assert w["cost_total"] == pytest.approx(c["cost_total"], abs=1e-4)


@pytest.mark.slow
@pytest.mark.cluster
def test_on_a_dask_cluster_is_the_same(one_worker, manifest, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", scheduler_port=0, dashboard_address=None,
                                  silence_logs=40) as cluster:
        r = run_sensitivity(manifest, tmp_path, draws=DRAWS, seed=3,
                            scheduler=cluster.scheduler_address)
    assert r.rows == one_worker.rows
    write_outputs(r, Ranges(), 3, "warm", figures=False)
    assert (tmp_path / "sensitivity.csv").read_bytes() == \
        (one_worker.outdir / "sensitivity.csv").read_bytes()


# ------------------------------------------------------------------------------- the CLI


@pytest.mark.slow
def test_cli_sensitivity(phantom_dir, tmp_path):
    out, _ = phantom_dir
    r = _run("sensitivity", out / "study.toml", "--draws", "2", "-o", tmp_path / "s",
             "--workers", "1", "--mu-d-mm", "3,7")
    assert r.returncode == 0, r.stderr
    assert "Spearman rank correlation" in r.stdout and "4 refitted" in r.stdout
    rows = _rows(tmp_path / "s" / "sensitivity.csv")
    assert len(rows) == 4 and all(3 <= float(x["mu_d_mm"]) <= 7 for x in rows)
    png = tmp_path / "s" / "report" / "sensitivity_pdp.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_sensitivity_user_errors(phantom_dir, tmp_path):
    out, _ = phantom_dir
    r = _run("sensitivity", out / "study.toml", "--sigma-d-mm", "9,3", "-o", tmp_path / "a")
    assert r.returncode == 2 and "--sigma-d-mm" in r.stderr and "LO < HI" in r.stderr
    r = _run("sensitivity", out / "study.toml", "--mu-d-mm", "x", "-o", tmp_path / "b")
    assert r.returncode == 2 and "LO,HI" in r.stderr
    r = _run("sensitivity", tmp_path / "missing.toml", "-o", tmp_path / "c")
    assert r.returncode == 2 and "missing.toml" in r.stderr and "Traceback" not in r.stderr
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = _run("sensitivity", out / "study.toml", "-o", blocker)
    assert r.returncode == 2 and "not a folder" in r.stderr and "Traceback" not in r.stderr
    assert not any(p.name in ("a", "b", "c") for p in tmp_path.iterdir())


@pytest.mark.slow
def test_hybrid_refit_at_the_nominal_weights_is_the_nominal_fit(manifest, tmp_path):
    """The two-stage estimator refitted jointly from its nominal answer at the nominal weights
    gives the nominal axes back."""
    r = run_sensitivity(manifest, tmp_path, draws=2, workers=1, method="hybrid",
                        ranges=Ranges(sigma_ps_deg=(5.0, 5.0 + 1e-9), mu_d_mm=(5.0, 5.0 + 1e-9),
                                      sigma_d_mm=(5.0, 5.0 + 1e-9)))
    assert r.rows
    for row in r.rows:
        assert row["fe_from_nominal_deg"] < 0.05 and row["aa_from_nominal_deg"] < 0.5


def test_sensitivity_method_must_be_anatomy_or_hybrid(manifest, tmp_path):
    with pytest.raises(ValueError, match="`method` 'anatomy' or 'hybrid'"):
        run_sensitivity(manifest, tmp_path, draws=2, method="recon3")
