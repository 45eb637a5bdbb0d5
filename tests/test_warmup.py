"""Compiling the kernels once: the cache directory, the first-run line, ``cmcfit warmup``."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest

import cmcfit
from cmcfit.fitting import kernel_cache as warmup


def test_the_cache_directory_is_keyed_by_version_and_source(monkeypatch, tmp_path):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("CMCFIT_CACHE_DIR", str(tmp_path))
    d = warmup.kernel_cache_dir()
    assert d.parent == tmp_path / cmcfit.__version__
    assert d.name.startswith("numba-") and d.name.endswith(warmup._source_key())
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "nb"))
    assert warmup.kernel_cache_dir().parent == tmp_path / "nb"


def test_the_user_cache_directory(monkeypatch, tmp_path):
    monkeypatch.delenv("CMCFIT_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    if sys.platform.startswith("linux"):
        assert warmup._user_cache_root() == tmp_path / "cmcfit"


def test_a_cold_cache_says_so_once_and_warms_up(monkeypatch, caplog):
    calls = []
    monkeypatch.setattr(warmup, "_checked", False)
    monkeypatch.setattr(warmup, "is_warm", lambda: False)
    with caplog.at_level(logging.INFO, logger="cmcfit.fitting.kernel_cache"):
        warmup.ensure_compiled(lambda: calls.append(1))
        warmup.ensure_compiled(lambda: calls.append(1))
    lines = [r for r in caplog.records if "compiling the kernels" in r.getMessage()]
    assert len(lines) == 1 and calls == [1]
    assert "first run only, about" in lines[0].getMessage()
    assert getattr(lines[0], "cmcfit_now", False)  # shown at once by the CLI
    assert lines[0].levelno < logging.WARNING  # a progress line, not a warning


def test_the_first_run_line_quotes_the_last_compile_of_this_machine(monkeypatch, tmp_path):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("CMCFIT_CACHE_DIR", str(tmp_path))
    before = warmup.compile_notice()
    assert warmup.last_compile_seconds() is None
    assert f"first run only, about {warmup.COMPILE_ESTIMATE_S} s" in before
    assert "an estimate, no compile timed on this machine yet" in before
    warmup.mark_warm(31.6, {"batch_costs": 20.0}, compiled=True)  # a warm-up that compiled
    assert warmup.is_warm()
    records = list(tmp_path.glob("compile-*.json"))  # in the root: outlives a version's cache
    assert len(records) == 1 and warmup.last_compile_seconds() == 31.6
    assert warmup.compile_notice() == ("compiling the kernels (first run only, about 32 s, as "
                                       "last measured on this machine)")
    warmup.mark_warm(0.4, {}, compiled=False)  # a warm-up that only loaded: not a compile time
    assert warmup.last_compile_seconds() == 31.6
    monkeypatch.setattr(warmup, "VERSION", "99.0")  # the next version: cold, but measured here
    assert not warmup.is_warm() and "about 32 s, as last measured" in warmup.compile_notice()
    records[0].write_text("{not json")
    assert warmup.last_compile_seconds() is None and "an estimate" in warmup.compile_notice()
    records[0].write_text('{"seconds": -1}')
    assert warmup.last_compile_seconds() is None


def test_a_compile_time_is_recorded_only_for_a_compile(monkeypatch, tmp_path):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("CMCFIT_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(warmup, "compiled_here", lambda: False)
    warmup.mark_warm(0.5, {})  # this process loaded every kernel
    assert warmup.is_warm() and warmup.last_compile_seconds() is None
    monkeypatch.setattr(warmup, "compiled_here", lambda: True)
    warmup.mark_warm(28.0, {})
    assert warmup.last_compile_seconds() == 28.0


def test_a_cache_root_that_cannot_be_written_is_not_an_error(monkeypatch, tmp_path):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    root = tmp_path / "a-file"
    root.write_text("")  # no folder can be made below it (even for root)
    monkeypatch.setenv("CMCFIT_CACHE_DIR", str(root))
    warmup.mark_warm(30.0, {}, compiled=True)
    assert not warmup.is_warm() and warmup.last_compile_seconds() is None


def test_a_warm_cache_says_nothing(monkeypatch, caplog):
    monkeypatch.setattr(warmup, "_checked", False)
    monkeypatch.setattr(warmup, "is_warm", lambda: True)
    with caplog.at_level(logging.DEBUG):
        warmup.ensure_compiled(lambda: pytest.fail("warmed up on a warm cache"))
    assert not caplog.records


_BITS = """
import hashlib, logging, sys
logging.basicConfig(level=logging.INFO, format="%(message)s")  # the compile notice: progress
import numpy as np
from cmcfit import simulate
from cmcfit.fitting.costs import Admissible
from cmcfit.options import Weights
from cmcfit.fitting.kernels import RobustTiltKernel, costs_of
from cmcfit.fitting.motion import relative_motion
rng = np.random.default_rng(3)
trial, _ = simulate.simulate_repetition(simulate.random_hand(rng), rng,
                                        simulate.PhantomOptions(n_samples=1500))
motion = relative_motion(trial.markers[:, :6])
axes = rng.normal(size=(500, 6))
axes[:, :3] /= np.linalg.norm(axes[:, :3], axis=1, keepdims=True)
axes[:, 3:] /= np.linalg.norm(axes[:, 3:], axis=1, keepdims=True)
for method in ("anatomy", "recon3", "recon2", "anatomy-robust"):
    print(method, hashlib.sha256(costs_of(motion, axes, Weights(), method).tobytes()).hexdigest())
tilts = rng.uniform(-1.5, 1.5, (300, 4))
for m in (motion, motion.subsample(750)):
    c = RobustTiltKernel(m, np.eye(3), np.eye(3), Weights(), Admissible()).batch(tilts)
    print("robust-batch", hashlib.sha256(c.tobytes()).hexdigest())
import json
from cmcfit.fitting import kernel_cache
stats = {name: f.stats for name, f in kernel_cache.kernel_dispatchers().items()}
print(json.dumps([sorted(k for k, s in stats.items() if sum(s.cache_misses.values())),
                  sorted(k for k, s in stats.items() if sum(s.cache_hits.values())
                         and not sum(s.cache_misses.values()))]))
"""

_MISSES = """
from cmcfit import simulate_cohort, fit_hand
from cmcfit.simulate import PhantomOptions
from cmcfit.fitting import kernel_cache
import sys, pathlib
out = pathlib.Path(sys.argv[1])
cohort = simulate_cohort(out, n_subjects=1, seed=2, options=PhantomOptions(n_samples=900))
hand = cohort["hands"][0]
for method in ("anatomy", "recon2", "anatomy-robust", "hybrid"):
    fit_hand([out / t for t in hand["trials"]], marker_map=out / f"protocol_{hand['side']}.toml",
             method=method)
misses = {name: sum(f.stats.cache_misses.values())
          for name, f in kernel_cache.kernel_dispatchers().items()}
print(sum(misses.values()), {k: v for k, v in misses.items() if v})
"""


def _cold_env(tmp_path: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["CMCFIT_CACHE_DIR"] = str(tmp_path / "cache")
    return env


@pytest.mark.slow
def test_a_cold_cache_compiles_once_and_every_later_process_loads_the_same_kernels(tmp_path):
    """One cold compile, then everything that rests on it:

    - the first process on a cold cache says so once (an estimate: nothing was timed in this
      cache root) and compiles every specialization; its compile time is recorded;
    - ``cmcfit warmup`` then loads, and a load is no compile time;
    - the process that compiled and a process that loads give the same costs bit for bit, on
      one machine, for every compiled cost (before the 2-DOF pass dropped ``reassoc``, LLVM fused
      its sums differently in the two, and recon2 fits and ``rms_2dof_mm`` differed between a
      cold and a warm cache);
    - fits of every method then compile nothing, and a ``cmcfit fit`` says nothing of compiling.

    On two cores the first process compiles in two (``CMCFIT_COMPILE_PROCESSES=2``): the anatomy
    and reconstruction costs here, the robust cost in the second process, which this one then
    loads from the cache; a failing second process is tested below.
    """
    env = _cold_env(tmp_path)
    cmd = [sys.executable, "-c", _BITS]
    first = subprocess.run(cmd, env={**env, "CMCFIT_COMPILE_PROCESSES": "2"},
                           capture_output=True, text=True, check=True)
    assert first.stderr.count("compiling the kernels (first run only") == 1, first.stderr
    assert "an estimate" in first.stderr
    record, = Path(env["CMCFIT_CACHE_DIR"]).glob("compile-*.json")  # the compile time, kept
    seconds = json.loads(record.read_text())["seconds"]
    assert any(Path(env["CMCFIT_CACHE_DIR"]).rglob("warm-*.json"))
    again = subprocess.run([sys.executable, "-m", "cmcfit", "warmup"], env=env,
                           capture_output=True, text=True, check=True)
    assert again.stdout.startswith("kernels loaded in ")
    assert json.loads(record.read_text())["seconds"] == seconds  # a load is no compile time
    loaded = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    assert "compiling" not in loaded.stderr
    *bits, here = first.stdout.splitlines()
    assert len(bits) == 6
    assert loaded.stdout.splitlines()[:6] == bits
    compiled, loaded_here = json.loads(here)
    assert "batch_tilt_costs" in compiled
    if (os.cpu_count() or 1) >= 2 and len(os.sched_getaffinity(0)) >= 2:
        assert "batch_robust_tilt_costs" in loaded_here  # compiled by the second process
        assert not [name for name in compiled if "robust" in name]
    r = subprocess.run([sys.executable, "-c", _MISSES, str(tmp_path / "data")], env=env,
                       capture_output=True, text=True, check=True)
    assert r.stdout.split()[0] == "0", r.stdout
    data = tmp_path / "data"
    fit = subprocess.run([sys.executable, "-m", "cmcfit", "fit", data / "S01_right_rep1.trc",
                          "--map", data / "protocol_right.toml", "--search", "paper",
                          "--restarts", "1", "-o", tmp_path / "m.json"], env=env,
                         capture_output=True, text=True, check=True)
    assert "compiling" not in fit.stderr


def test_a_failed_second_compiling_process_leaves_the_compile_to_this_one(monkeypatch, caplog):
    """:func:`kernels.compile_all` on a cold cache: the robust entry points are left to a second
    process; when that process fails, they are compiled (here: called) in this one all the same,
    after the others, and the failure is logged (debug)."""
    from cmcfit.fitting import kernel_cache
    from cmcfit.fitting.kernels import objectives as kernels

    called = []
    monkeypatch.setattr(kernels, "_entry_calls", lambda: {
        name: (lambda name=name: called.append(name)) for name in
        ("batch_tilt_costs", "batch_robust_tilt_costs", "nelder_mead_tilt",
         "robust_cost_terms")})
    monkeypatch.setattr(kernel_cache, "is_warm", lambda: False)
    monkeypatch.setattr(kernels, "_start_second_process", lambda: subprocess.Popen(
        [sys.executable, "-c", "import sys; sys.exit('no compiler here')"],
        stderr=subprocess.PIPE))
    with caplog.at_level(logging.DEBUG, logger="cmcfit.fitting.kernels"):
        entries = kernels.compile_all()
    assert called == ["batch_tilt_costs", "nelder_mead_tilt", "batch_robust_tilt_costs",
                      "robust_cost_terms"]
    assert set(entries) == set(called)
    assert "no compiler here" in caplog.text


def test_no_second_compiling_process_on_one_core_or_when_told(monkeypatch):
    from cmcfit.fitting.kernels import objectives as kernels

    monkeypatch.setenv("CMCFIT_COMPILE_PROCESSES", "1")
    assert kernels._start_second_process() is None
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})
    monkeypatch.setenv("CMCFIT_COMPILE_PROCESSES", "2")
    assert kernels._start_second_process() is None


def test_warmup_says_whether_it_compiled_or_loaded(monkeypatch, tmp_path):
    """``cmcfit warmup`` prints what it did and records a compile time only for a compile (the
    real compile is timed by the slow test above)."""
    from click.testing import CliRunner

    from cmcfit.cli.app import cli
    from cmcfit.fitting import kernels

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("CMCFIT_CACHE_DIR", str(tmp_path))
    import time

    monkeypatch.setattr(kernels, "compile_all", lambda: time.sleep(0.05) or {"batch_costs": 0.05})
    monkeypatch.setattr(warmup, "compiled_here", lambda: True)
    out = CliRunner().invoke(cli, ["warmup"])
    assert out.exit_code == 0 and out.output.startswith("kernels compiled in ")
    assert warmup.is_warm() and warmup.last_compile_seconds() is not None
    recorded = warmup.last_compile_seconds()
    monkeypatch.setattr(warmup, "compiled_here", lambda: False)
    out = CliRunner().invoke(cli, ["warmup"])
    assert out.output.startswith("kernels loaded in ")
    assert warmup.last_compile_seconds() == recorded


@pytest.mark.slow
def test_a_study_on_a_cold_cache_compiles_once_not_once_per_worker(tmp_path):
    """The study's process compiles before its two workers start (one first-run line, before
    the first fit ends; each worker said it too before), and the compile time is recorded."""
    env = _cold_env(tmp_path)
    data = tmp_path / "data"
    subprocess.run([sys.executable, "-m", "cmcfit", "simulate", data, "--subjects", "1",
                    "--samples", "400"], env=env, check=True, capture_output=True)
    r = subprocess.run([sys.executable, "-m", "cmcfit", "study", data / "study.toml", "-o",
                        tmp_path / "out", "--workers", "2"], env=env, capture_output=True,
                       text=True, check=True)
    assert r.stderr.count("compiling the kernels (first run only") == 1, r.stderr
    assert r.stderr.index("compiling the kernels") < r.stderr.index("[1/")
    assert "an estimate" in r.stderr  # nothing was timed in this new cache root before
    # two hands, each with the manifest's default approaches (the published four and hybrid)
    assert len(list((tmp_path / "out" / "models").glob("*.json"))) == 10
    assert list(Path(env["CMCFIT_CACHE_DIR"]).glob("compile-*.json"))
