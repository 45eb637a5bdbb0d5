"""Studies that lose nothing: content fingerprints, the output-folder lock, pool workers that
end with the study, manifest keys and trial files checked up front (issue 11, item 10).

Each test's docstring says what used to happen.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

import cmcfit
from cmcfit.errors import InputError
from cmcfit.io.manifest import read_manifest
from cmcfit.options import Weights
from cmcfit.simulate import PhantomOptions, simulate_cohort
from cmcfit.study import LOCK_NAME, run_study, tasks_of


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """Two subjects, both hands, 1200 samples per repetition (TRC)."""
    base = tmp_path_factory.mktemp("safety") / "data"
    simulate_cohort(base, n_subjects=2, options=PhantomOptions(n_samples=1200), seed=5)
    return base


def _one_hand_manifest(folder: Path, data: Path, *, methods='["constant"]') -> Path:
    for name in ("S01_right_rep1.trc", "S01_right_rep2.trc"):
        shutil.copy(data / name, folder / name)
    path = folder / "study.toml"
    path.write_text(f"""[defaults]
methods = {methods}
map = {{ H1 = "RMC3B", H2 = "RMC3H", H3 = "RMC2H", T1 = "RTMCB", T2 = "RTMCH", T3 = "RTMCU" }}

[[hands]]
subject = "S01"
side = "right"
trials = ["S01_right_rep1.trc", "S01_right_rep2.trc"]
""")
    return path


def _same_size_edit(path: Path) -> None:
    """Change one digit of a coordinate: same size, other content."""
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    i = len(lines) // 2
    while not any(c.isdigit() for c in lines[i].split("\t")[3]):  # a gap: the next sample
        i += 1
    cells = lines[i].split("\t")
    cell = cells[3]
    digit = next(k for k in range(len(cell) - 1, -1, -1) if cell[k].isdigit())
    cells[3] = cell[:digit] + str((int(cell[digit]) + 1) % 10) + cell[digit + 1:]
    lines[i] = "\t".join(cells)
    new = "".join(lines)
    assert len(new) == len(text) and new != text
    path.write_text(new)


def test_fingerprint_follows_content_version_and_search(tmp_path, data, monkeypatch):
    """The fingerprint used to hash file names and sizes only: an edited trial of the same size
    or a new cmcfit version kept it."""
    task = tasks_of(read_manifest(_one_hand_manifest(tmp_path, data)))[0]
    before = task.fingerprint()
    _same_size_edit(tmp_path / "S01_right_rep1.trc")
    edited = task.fingerprint()
    assert edited != before
    monkeypatch.setattr(cmcfit, "__version__", "999.0")
    assert task.fingerprint() != edited
    monkeypatch.undo()
    assert task.fingerprint() == edited
    assert replace(task, search="paper").fingerprint() != edited
    assert replace(task, weights=Weights(mu_d_mm=4.0)).fingerprint() != edited


def test_an_edited_trial_is_refitted(tmp_path, data):
    """A study rerun after a same-size edit of a trial used to keep the stale model."""
    manifest = read_manifest(_one_hand_manifest(tmp_path, data))
    out = tmp_path / "out"
    first = run_study(manifest, out, workers=1)
    assert first.fitted == ["S01_right_constant"]
    model = json.loads((out / "models" / "S01_right_constant.json").read_text())
    assert model["study"]["cmcfit_version"] == cmcfit.__version__
    assert model["study"]["search_options"]["search"] == "global"
    assert model["weights"] == {"sigma_ps_deg": 5.0, "mu_d_mm": 5.0, "sigma_d_mm": 5.0}
    assert json.loads((out / "study.json").read_text())["cmcfit_version"] == cmcfit.__version__
    assert run_study(manifest, out, workers=1).skipped == ["S01_right_constant"]
    _same_size_edit(tmp_path / "S01_right_rep2.trc")
    again = run_study(manifest, out, workers=1)
    assert again.fitted == ["S01_right_constant"] and not again.skipped
    assert not (out / LOCK_NAME).exists()


def test_a_live_lock_is_refused_and_a_dead_one_taken_over(tmp_path, data, caplog):
    """Two studies on one folder used to both run every fit (the last one won)."""
    manifest = read_manifest(_one_hand_manifest(tmp_path, data))
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        (out / LOCK_NAME).write_text(f"{holder.pid}\n")
        with pytest.raises(InputError, match=rf"another cmcfit study \(pid {holder.pid}\) is "
                                             "running on this folder"):
            run_study(manifest, out, workers=1)
        assert not (out / "models").exists() or not list((out / "models").iterdir())
    finally:
        holder.kill()
        holder.wait()
    result = run_study(manifest, out, workers=1)  # the holder is dead: its lock is stale
    assert result.fitted == ["S01_right_constant"]
    assert "taking over the lock" in caplog.text
    assert not (out / LOCK_NAME).exists()


def _children(pid: int) -> list[int]:
    kids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                kids.append(int(entry.name))
    return kids


def _running(pid: int) -> bool:
    try:
        stat = (Path("/proc") / str(pid) / "stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_second_study_refused_and_workers_end_with_a_killed_parent(data, tmp_path):
    """A second `cmcfit study` on a running study's folder used to run too; after `kill -9` of
    the study's process, two pool workers used to stay alive."""
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "cmcfit", "study", str(data / "study.toml"), "-o", str(out),
           "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        workers: list[int] = []
        while time.monotonic() < deadline and len(workers) < 2:
            assert proc.poll() is None, proc.communicate()
            workers = _children(proc.pid)
            time.sleep(0.05)
        assert len(workers) >= 2 and (out / LOCK_NAME).read_text().split()[0] == str(proc.pid)
        second = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
        assert second.returncode == 2
        assert f"another cmcfit study (pid {proc.pid}) is running" in second.stderr
        assert len(second.stderr.strip().splitlines()) == 1
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and any(_running(w) for w in workers):
            time.sleep(0.1)
        assert not [w for w in workers if _running(w)], "pool workers outlived the study"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for w in _children(proc.pid):
            os.kill(w, signal.SIGKILL)
    # the lock of the killed study is stale: the next run takes it over and finishes
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=False)
    assert r.returncode == 0, r.stderr
    assert not (out / LOCK_NAME).exists()


def test_an_unknown_top_level_key_is_refused(tmp_path):
    """`[defualts]` used to be ignored silently (the defaults it held were not applied)."""
    path = tmp_path / "study.toml"
    path.write_text('[defualts]\nmethods = ["anatomy"]\n\n[[hands]]\nsubject = "S01"\n'
                    'side = "right"\ntrials = ["a.trc"]\n')
    with pytest.raises(InputError, match=r"study\.toml: unknown top-level key\(s\): "
                                         r"\[defualts\]"):
        read_manifest(path)


def test_every_trial_is_checked_before_any_fit(tmp_path, data):
    """A missing trial file used to be found only when its fit ran (after the others)."""
    path = _one_hand_manifest(tmp_path, data)
    path.write_text(path.read_text() + '\n[[hands]]\nsubject = "S02"\nside = "right"\n'
                    'trials = ["S02_right_rep1.trc", "gone.trc"]\n')
    shutil.copy(data / "S02_right_rep1.trc", tmp_path)
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "cmcfit", "study", path, "-o", out],
                       capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 2
    assert "gone.trc" in r.stderr and "does not exist" in r.stderr and "S02 right" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_study_outputs_are_checked_against_its_inputs(tmp_path, data):
    """A trial named like a table of the output folder used to be overwritten by it."""
    path = _one_hand_manifest(tmp_path, data)
    shutil.copy(tmp_path / "S01_right_rep1.trc", tmp_path / "hands.csv")
    path.write_text(path.read_text().replace('"S01_right_rep1.trc"', '"hands.csv"'))
    before = (tmp_path / "hands.csv").read_bytes()
    with pytest.raises(InputError, match="hands.csv in the output folder is an input"):
        run_study(read_manifest(path), tmp_path, workers=1)
    assert (tmp_path / "hands.csv").read_bytes() == before
