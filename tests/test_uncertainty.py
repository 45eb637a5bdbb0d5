"""The moving-block bootstrap: blocks, cones and intervals against independent formulas, the model
file round trip, determinism across executors, the CLI options."""

from __future__ import annotations

import concurrent.futures as cf
import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from cmcfit.api import prepare
from cmcfit.fitting.fit import fit_hand
from cmcfit.io import MarkerMap
from cmcfit.model import FitResult
from cmcfit.simulate import PhantomOptions, marker_map_for, random_hand, simulate_repetition
from cmcfit.uncertainty import (
    AxisCone,
    Uncertainty,
    axis_cone,
    block_indices,
    bootstrap,
    percentile_interval,
)


def _rotation_to(z: np.ndarray) -> np.ndarray:
    """A rotation whose third column is the unit vector z (Gram–Schmidt, independent of
    cmcfit.joint)."""
    z = z / np.linalg.norm(z)
    a = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = a - (a @ z) * z
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def test_block_indices_are_runs_of_consecutive_samples():
    rng = np.random.default_rng(3)
    idx = block_indices(1003, 100, rng)
    assert idx.shape == (1003,) and idx.min() >= 0 and idx.max() < 1003
    runs = idx[:1000].reshape(10, 100)
    assert np.all(np.diff(runs, axis=1) == 1)
    assert len(np.unique(runs[:, 0])) > 1  # blocks start at different samples
    again = block_indices(1003, 100, np.random.default_rng(3))
    assert np.array_equal(idx, again)
    # a block of one sample is the i.i.d. bootstrap, a block of n the series itself
    assert np.array_equal(block_indices(50, 50, rng), np.arange(50))
    assert block_indices(50, 1, rng).shape == (50,)


def test_cone_of_a_symmetric_set_of_axes():
    # axes at 1..20 deg from a centre, in opposite pairs of azimuth (so the mean is the centre),
    # half of them with the sign flipped (lines): the cone is the quantile of 1..20 deg
    centre = np.array([0.3, -0.5, 0.8])
    R = _rotation_to(centre)
    angles = np.repeat(np.arange(1.0, 21.0), 2)
    phi = np.tile([0.4, 0.4 + np.pi], 20)
    a = np.deg2rad(angles)
    local = np.column_stack([np.sin(a) * np.cos(phi), np.sin(a) * np.sin(phi), np.cos(a)])
    axes = local @ R.T
    axes[::3] *= -1
    cone = axis_cone(axes * 2.5, -centre)  # any length; signed to the estimate's hemisphere
    c = centre / np.linalg.norm(centre)
    assert np.allclose(cone.mean, -c, atol=1e-12)
    assert cone.half_angle_deg == pytest.approx(np.quantile(angles, 0.95), abs=1e-9)
    assert cone.from_estimate_deg == pytest.approx(0.0, abs=1e-6)
    assert cone.contains(c) and cone.contains(axes[5])
    assert not cone.contains(R @ np.array([np.sin(np.deg2rad(25)), 0, np.cos(np.deg2rad(25))]))


def test_cone_mean_is_the_normalised_resultant():
    rng = np.random.default_rng(5)
    axes = rng.normal([0, 0, 5], 1.0, size=(200, 3))
    est = np.array([0.1, 0.0, 1.0])
    cone = axis_cone(axes, est, level=0.9)
    u = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    mean = u.sum(axis=0) / np.linalg.norm(u.sum(axis=0))
    ang = np.degrees(np.arccos(np.clip(u @ mean, -1, 1)))
    assert np.allclose(cone.mean, mean, atol=1e-12)
    assert cone.half_angle_deg == pytest.approx(np.quantile(ang, 0.9), rel=1e-12)
    assert np.mean(ang <= cone.half_angle_deg) == pytest.approx(0.9, abs=0.01)


def test_percentile_interval():
    v = np.r_[np.arange(1001.0), np.nan]
    assert percentile_interval(v) == pytest.approx((25.0, 975.0), abs=1e-9)
    assert np.isnan(percentile_interval(np.array([np.nan]))[0])


def _example() -> Uncertainty:
    return Uncertainty(n=10, n_failed=1, block_s=1.0, block_samples=(100, 120), seed=4,
                       start="warm", level=0.95,
                       fe=AxisCone((0.0, 0.6, 0.8), 3.5, 0.2), aa=AxisCone((1.0, 0.0, 0.0), 20.0, 4),
                       d_mm=(3.0, 5.5), skew_deg=(80.0, 100.0),
                       rom_deg={"fe": (70.0, 80.0), "aa": (40.0, 45.0), "ps": (10.0, 15.0)},
                       other_basin=0.1, elapsed_s=2.0)


def test_uncertainty_round_trip():
    u = _example()
    back = Uncertainty.from_dict(json.loads(json.dumps(u.to_dict())))
    assert back == u
    assert back.to_dict() == u.to_dict()
    assert any("different basin: 10.0 %" in line for line in u.summary_lines())


@pytest.fixture(scope="module")
def fitted():
    rng = np.random.default_rng(11)
    hand = random_hand(rng)
    mm = MarkerMap(labels=marker_map_for("right"))
    motions = [prepare(simulate_repetition(hand, rng, PhantomOptions(n_samples=1200),
                                           source=f"rep{i}")[0], marker_map=mm).motion
               for i in range(2)]
    return fit_hand(motions, seed=1), motions


@pytest.mark.slow
def test_fit_result_round_trip_with_uncertainty(fitted, tmp_path):
    result, motions = fitted
    u = bootstrap(result, motions, n=4, block_samples=[100, 100], seed=2)
    with_u = replace(result, uncertainty=u)
    data = json.loads(json.dumps(with_u.to_dict()))
    assert "uncertainty" in data and "uncertainty" not in result.to_dict()
    back = FitResult.from_dict(data)
    assert back == with_u and back.uncertainty == u
    assert u.fe_axes is not None and u.fe_axes.shape == (4, 3)
    assert u.n_failed == 0 and 0.0 <= u.other_basin <= 1.0
    lo, hi = u.d_mm
    assert lo <= hi


@pytest.mark.slow
def test_bootstrap_same_for_one_and_two_workers(fitted):
    result, motions = fitted
    one = bootstrap(result, motions, n=10, block_samples=[100, 100], seed=7, workers=1)
    two = bootstrap(result, motions, n=10, block_samples=[100, 100], seed=7, workers=2)
    assert one == two
    assert np.array_equal(one.fe_axes, two.fe_axes) and np.array_equal(one.aa_axes, two.aa_axes)
    other = bootstrap(result, motions, n=10, block_samples=[100, 100], seed=8, workers=1)
    assert not np.array_equal(one.aa_axes, other.aa_axes)


@pytest.mark.slow
def test_bootstrap_on_an_executor_and_cold_start(fitted):
    result, motions = fitted
    with cf.ProcessPoolExecutor(max_workers=2) as ex:
        pooled = bootstrap(result, motions, n=3, block_samples=[100, 100], seed=3, executor=ex)
    here = bootstrap(result, motions, n=3, block_samples=[100, 100], seed=3)
    assert pooled == here
    cold = bootstrap(result, motions, n=3, block_samples=[100, 100], seed=3, start="cold")
    assert cold.start == "cold" and cold.n_failed == 0
    with pytest.raises(ValueError, match="`n` >= 2"):
        bootstrap(result, motions, n=1, block_samples=[100, 100])
    with pytest.raises(ValueError, match="one block length"):
        bootstrap(result, motions, n=3, block_samples=[100])


@pytest.mark.slow
@pytest.mark.cluster
def test_bootstrap_on_a_dask_cluster_is_the_same(fitted):
    distributed = pytest.importorskip("distributed")
    result, motions = fitted
    ref = bootstrap(result, motions, n=10, block_samples=[100, 100], seed=7, workers=1)
    with (distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", scheduler_port=0, dashboard_address=None,
                                   silence_logs=40) as cluster,
          distributed.Client(cluster, set_as_default=False) as client):
        got = bootstrap(result, motions, n=10, block_samples=[100, 100], seed=7,
                        executor=client.get_executor(pure=False))
    assert got == ref
    assert np.array_equal(got.fe_axes, ref.fe_axes) and np.array_equal(got.aa_axes, ref.aa_axes)


def _run(*args):
    return subprocess.run([sys.executable, "-m", "cmcfit", *map(str, args)], capture_output=True,
                          check=False, text=True, timeout=600)


@pytest.mark.slow
def test_cli_fit_bootstrap(phantom_dir, tmp_path):
    out, truth = phantom_dir
    hand = next(h for h in truth["hands"] if h["side"] == "right")
    model = tmp_path / "model.json"
    r = _run("fit", *(out / t for t in hand["trials"]), "--map", out / "protocol_right.toml",
             "--bootstrap", "4", "--block-s", "0.5", "--workers", "1", "-o", model)
    assert r.returncode == 0, r.stderr
    assert "bootstrap: 4 of 4 replicates" in r.stdout and "95 % cone" in r.stdout
    data = json.loads(model.read_text())
    u = data["uncertainty"]
    assert u["n"] == 4 and u["block_s"] == 0.5 and u["block_samples"] == [50, 50]
    assert FitResult.from_dict(data).uncertainty == Uncertainty.from_dict(u)


def test_cli_fit_bad_block_length(phantom_dir, tmp_path):
    out, truth = phantom_dir
    hand = truth["hands"][0]
    r = _run("fit", *(out / t for t in hand["trials"]), "--bootstrap", "4", "--block-s", "0",
             "-o", tmp_path / "m.json")
    assert r.returncode == 2 and "--block-s" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "m.json").exists()


@pytest.mark.slow
def test_one_hand_report_draws_the_calibrated_cones_widened_by_the_bootstrap(phantom_dir):
    from cmcfit.api import fit_hand as fit_files
    from cmcfit.fitting.cone import widened
    from cmcfit.io import resolve_map
    from cmcfit.report.data import single_hand_data
    from cmcfit.report.html import render_page
    from cmcfit.uncertainty import bootstrap_trials

    out, truth = phantom_dir
    hand = next(h for h in truth["hands"] if h["side"] == "right")
    trials = [out / t for t in hand["trials"]]
    mm = resolve_map(out / "protocol_right.toml")
    result = fit_files(trials, marker_map=mm)
    u = bootstrap_trials(result, trials, marker_map=mm, n=3, block_s=0.5)
    assert u.block_samples == (50, 50)
    cone = widened(result.cone, u)
    data = single_hand_data(replace(result, uncertainty=u, cone=cone), trials, mm)
    cones = {m["axis"]: m for m in data["cohort"]["means"]}
    assert cones["FE"]["half_angle_deg"] == pytest.approx(cone.fe_deg, abs=0.01)
    assert cones["AA"]["half_angle_deg"] == pytest.approx(cone.aa_deg, abs=0.01)
    # the bootstrap only widens the calibrated cone
    assert cone.fe_deg >= max(u.fe.half_angle_deg, result.cone.fe_deg)
    assert cone.aa_deg >= max(u.aa.half_angle_deg, result.cone.aa_deg)
    assert cones["AA"]["cone"] == "calibrated 95 % cones"
    assert [t["id"] for t in data["tables"]] == ["cone", "uncertainty"]
    page = render_page(data)
    assert "Bootstrap (3 moving-block replicates" in page and "Calibrated 95 % cones" in page
    plain = single_hand_data(result, trials, mm)  # no bootstrap: the calibrated cones alone
    assert [t["id"] for t in plain["tables"]] == ["cone"]
    assert [m["half_angle_deg"] for m in plain["cohort"]["means"]] == pytest.approx(
        [result.cone.fe_deg, result.cone.aa_deg], abs=0.01)
    with pytest.raises(ValueError, match="block_s"):
        bootstrap_trials(result, trials, marker_map=mm, n=3, block_s=0.0)


@pytest.mark.slow
def test_bootstrap_of_the_constant_axes_moves_only_the_locations(fitted):
    _, motions = fitted
    const = fit_hand(motions, method="constant")
    u = bootstrap(const, motions, n=4, block_samples=[100, 100], seed=1)
    assert u.fe.half_angle_deg == pytest.approx(0.0, abs=1e-6)
    assert u.aa.half_angle_deg == pytest.approx(0.0, abs=1e-6)
    assert u.other_basin == 0.0
    assert u.d_mm[0] < u.d_mm[1] and u.rom_deg["fe"][0] < u.rom_deg["fe"][1]
