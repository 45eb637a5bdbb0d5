"""Nothing of the user's is overwritten: every writing command refuses an existing file or folder
that cmcfit did not write (exit 2, one line, the file left byte for byte), rewrites its own
outputs on a rerun without a flag, and replaces anything with ``--force``.

Before this, `fit abd15.csv ... -o m.json --report Thumb_flexion_trial12.csv` replaced that other
trial with the report, and `-o notes.json`, `--report page.html`, `angles -o victim.csv` the
lab's files, without a word.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from cmcfit.errors import InputError
from cmcfit.io.manifest import read_manifest
from cmcfit.outputs import (
    PLOTLY_MARK,
    Output,
    check_outputs,
    folder_written_by_cmcfit,
    written_by_cmcfit,
)
from cmcfit.simulate import PhantomOptions, simulate_cohort
from cmcfit.study import run_study

REFUSED = "exists and was not written by cmcfit: refusing to replace it (--force to replace)"
FOLDER_REFUSED = ("is a folder that cmcfit did not write and is not empty: refusing to write "
                  "into it (--force to write into it)")
WRITERS = ("fit", "angles", "export", "report", "study", "simulate", "demo", "validate",
           "sensitivity")


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "cmcfit", *map(str, args)],
                          capture_output=True, check=False, text=True, cwd=cwd, timeout=600)


def refused(r, path: Path, before: bytes | None = None, message: str = REFUSED) -> None:
    """Exit 2, one line naming ``path`` and the refusal, no traceback, the file unchanged."""
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith(f"cmcfit: error: {path}: ") and message in lines[0], lines[0]
    if before is not None:
        assert path.read_bytes() == before


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """A small phantom (both hands, two repetitions of 400 samples) and a lab's own files."""
    data = tmp_path_factory.mktemp("lab")
    simulate_cohort(data, n_subjects=1, options=PhantomOptions(n_samples=400), seed=3)
    (data / "notes.json").write_text('{"subject": "S01", "note": "the lab wrote this"}\n')
    (data / "page.html").write_text("<!DOCTYPE html><html><body>the lab's page</body></html>\n")
    shutil.copy(data / "S01_right_rep2.trc", data / "victim.csv")
    return data


@pytest.fixture(scope="module")
def model(lab, tmp_path_factory):
    path = tmp_path_factory.mktemp("model") / "m.json"
    r = run("fit", lab / "S01_right_rep1.trc", "--map", lab / "protocol_right.toml", "--method",
            "constant", "-o", path)
    assert r.returncode == 0, r.stderr
    return path


def _fit(lab, *args):
    return run("fit", lab / "S01_right_rep1.trc", "--map", lab / "protocol_right.toml",
               "--method", "constant", *args)


def _foreign(lab, folder: Path, name: str) -> tuple[Path, bytes]:
    path = folder / name
    shutil.copy(lab / name, path)
    return path, path.read_bytes()


# ------------------------------------------------------------------------------------- fit


@pytest.mark.parametrize("name", ["victim.csv", "notes.json", "page.html"])
def test_fit_refuses_a_foreign_model_file_or_report(lab, tmp_path, name):
    path, before = _foreign(lab, tmp_path, name)
    refused(_fit(lab, "-o", path), path, before)
    refused(_fit(lab, "-o", tmp_path / "m.json", "--report", path), path, before)
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]  # nothing else written


def test_a_report_never_replaces_a_foreign_plotly_js_or_figures_folder(lab, tmp_path):
    js = tmp_path / "plotly.min.js"
    js.write_text("/* the lab's own plotly build */\n")
    r = _fit(lab, "--report", tmp_path / "r.html")
    refused(r, js, b"/* the lab's own plotly build */\n")
    js.unlink()
    figures = tmp_path / "r_figures"
    figures.mkdir()
    (figures / "lab_plot.png").write_bytes(b"\x89PNG the lab's figure")
    refused(_fit(lab, "--report", tmp_path / "r.html"), figures)
    assert [p.name for p in figures.iterdir()] == ["lab_plot.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r_figures"]


@pytest.mark.slow
def test_fit_rewrites_its_own_outputs_and_force_replaces_a_foreign_one(lab, tmp_path):
    model, page = tmp_path / "m.json", tmp_path / "r.html"
    r = _fit(lab, "-o", model, "--report", page)
    assert r.returncode == 0, r.stderr
    inodes = {p: p.stat().st_ino for p in (model, page, tmp_path / "plotly.min.js")}
    assert (tmp_path / "plotly.min.js").read_bytes().endswith(PLOTLY_MARK)
    figures = sorted(p.name for p in (tmp_path / "r_figures").rglob("*"))
    r = _fit(lab, "-o", model, "--report", page)  # the everyday loop: no flag
    assert r.returncode == 0, r.stderr
    for p, ino in inodes.items():
        assert p.stat().st_ino != ino, f"{p.name} was not rewritten"
    assert sorted(p.name for p in (tmp_path / "r_figures").rglob("*")) == figures
    notes, _ = _foreign(lab, tmp_path, "notes.json")
    r = _fit(lab, "-o", notes, "--force")
    assert r.returncode == 0, r.stderr
    assert json.loads(notes.read_text())["schema"] == "cmcfit.model/1"


# ---------------------------------------------------------------------------------- angles


def test_angles_refuses_a_foreign_file_rewrites_its_own_and_force_replaces(lab, model,
                                                                          tmp_path):
    victim, before = _foreign(lab, tmp_path, "victim.csv")
    args = ("angles", model, lab / "S01_right_rep1.trc", "--map", lab / "protocol_right.toml")
    refused(run(*args, "-o", victim), victim, before)
    for own in (tmp_path / "a.csv", tmp_path / "a.mot"):
        assert run(*args, "-o", own).returncode == 0
        ino = own.stat().st_ino
        r = run(*args, "-o", own)
        assert r.returncode == 0, r.stderr
        assert own.stat().st_ino != ino
    r = run(*args, "-o", victim, "--force")
    assert r.returncode == 0, r.stderr
    assert victim.read_text().startswith("time_s,fe_deg,ps_deg,aa_deg")


# ---------------------------------------------------------------------------------- export


def test_export_refuses_a_foreign_file_rewrites_its_own_and_force_replaces(lab, model,
                                                                          tmp_path):
    lab_model = tmp_path / "hand.osim"
    lab_model.write_text("<OpenSimDocument>the lab's model</OpenSimDocument>\n")
    before = lab_model.read_bytes()
    refused(run("export", model, "--format", "osim", "-o", lab_model), lab_model, before)
    own = tmp_path / "own.osim"
    assert run("export", model, "--format", "osim", "-o", own).returncode == 0
    ino = own.stat().st_ino
    assert run("export", model, "--format", "osim", "-o", own).returncode == 0
    assert own.stat().st_ino != ino
    r = run("export", model, "--format", "osim", "-o", lab_model, "--force")
    assert r.returncode == 0, r.stderr
    assert lab_model.read_bytes() != before and written_by_cmcfit(lab_model)


def test_export_all_checks_each_file_of_its_folder(lab, model, tmp_path):
    out = tmp_path / "models"
    out.mkdir()
    (out / "readme.txt").write_text("the lab's folder\n")  # other files do not matter
    foreign = out / "m.urdf"
    foreign.write_text("<robot name='lab'/>\n")
    refused(run("export", model, "--format", "all", "-o", out), foreign, b"<robot name='lab'/>\n")
    assert sorted(p.name for p in out.iterdir()) == ["m.urdf", "readme.txt"]
    foreign.unlink()
    assert run("export", model, "--format", "all", "-o", out).returncode == 0
    r = run("export", model, "--format", "all", "-o", out)  # its own three files
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["m.mjcf.xml", "m.osim", "m.urdf",
                                                     "readme.txt"]


# ------------------------------------------------------------------------- study and report


def _manifest(lab: Path, folder: Path) -> Path:
    path = folder / "study.toml"
    path.write_text(f"""[defaults]
methods = ["constant"]
map = {{ H1 = "RMC3B", H2 = "RMC3H", H3 = "RMC2H", T1 = "RTMCB", T2 = "RTMCH", T3 = "RTMCU" }}

[[hands]]
subject = "S01"
side = "right"
trials = ["{lab / 'S01_right_rep1.trc'}", "{lab / 'S01_right_rep2.trc'}"]
""")
    return path


def test_study_refuses_a_foreign_folder_resumes_its_own_and_force_writes(lab, tmp_path):
    manifest = _manifest(lab, tmp_path)
    out = tmp_path / "results"
    out.mkdir()
    (out / "hands.csv").write_text("the lab's table\n")
    refused(run("study", manifest, "-o", out), out, message=FOLDER_REFUSED)
    assert (out / "hands.csv").read_text() == "the lab's table\n"
    own = tmp_path / "own"
    r = run("study", manifest, "-o", own, "--workers", "1")
    assert r.returncode == 0, r.stderr
    r = run("study", manifest, "-o", own, "--workers", "1")  # a rerun over its own folder
    assert r.returncode == 0 and "1 already done" in r.stdout, r.stdout + r.stderr
    r = run("study", manifest, "-o", out, "--workers", "1", "--force")
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "study.json").read_text())["schema"] == "cmcfit.study/1"


@pytest.mark.slow
def test_report_refuses_a_foreign_page_rewrites_its_own_and_force_replaces(lab, tmp_path):
    out = tmp_path / "study"
    run_study(read_manifest(_manifest(lab, tmp_path)), out, workers=1)
    page = out / "report.html"
    r = run("report", out, "--no-figures", "--workers", "1")
    assert r.returncode == 0, r.stderr
    ino = page.stat().st_ino
    r = run("report", out, "--no-figures", "--workers", "1")
    assert r.returncode == 0, r.stderr
    assert page.stat().st_ino != ino
    foreign, before = _foreign(lab, tmp_path, "page.html")
    refused(run("report", out, "-o", foreign, "--no-figures"), foreign, before)
    r = run("report", out, "-o", foreign, "--no-figures", "--workers", "1", "--force")
    assert r.returncode == 0, r.stderr
    assert written_by_cmcfit(foreign)


# ------------------------------------------------------------ simulate, demo, validate, ...


def test_simulate_refuses_a_foreign_folder_rewrites_its_own_and_force_writes(tmp_path):
    out = tmp_path / "trials"
    out.mkdir()
    (out / "S01_right_rep1.trc").write_text("the lab's recording\n")
    refused(run("simulate", out, "--samples", "200"), out, message=FOLDER_REFUSED)
    assert (out / "S01_right_rep1.trc").read_text() == "the lab's recording\n"
    own = tmp_path / "own"
    assert run("simulate", own, "--samples", "200").returncode == 0
    r = run("simulate", own, "--samples", "200", "--seed", "4")
    assert r.returncode == 0, r.stderr
    assert json.loads((own / "truth.json").read_text())["seed"] == 4
    r = run("simulate", out, "--samples", "200", "--force")
    assert r.returncode == 0, r.stderr
    assert (out / "truth.json").is_file()


@pytest.mark.parametrize(("command", "args"), [
    ("demo", ("--hands", "2")),
    ("validate", ("--quick", "-o")),
    ("sensitivity", ("-o",)),
])
def test_folder_commands_refuse_a_foreign_folder_before_any_work(lab, tmp_path, command, args):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.md").write_text("the lab's notes\n")
    if command == "demo":
        argv = [command, out, *args]
    elif command == "validate":
        argv = [command, *args, out]
    else:
        argv = [command, lab / "study.toml", *args, out]
    refused(run(*argv), out, message=FOLDER_REFUSED)
    assert sorted(p.name for p in out.iterdir()) == ["summary.md"]
    assert (out / "summary.md").read_text() == "the lab's notes\n"


@pytest.mark.parametrize("command", WRITERS)
def test_every_writing_command_lists_force(command):
    r = run(command, "--help")
    assert r.returncode == 0 and "--force" in r.stdout, r.stdout


# ----------------------------------------------------------------------- the rules, in-process


def test_what_cmcfit_recognises_as_its_own(lab, model, tmp_path):
    assert written_by_cmcfit(model) and written_by_cmcfit(lab / "truth.json")
    for name in ("victim.csv", "notes.json", "page.html", "study.toml", "S01_right_rep1.trc"):
        assert not written_by_cmcfit(lab / name), name
    assert not written_by_cmcfit(tmp_path)  # a folder is not a file
    assert not written_by_cmcfit(tmp_path / "missing.json")
    (tmp_path / "a.csv").write_text("time_s,fe_deg,ps_deg,aa_deg,flags\n0.0,1,2,3,\n")
    (tmp_path / "b.csv").write_text("time_s,fe_deg,ps_deg\n0.0,1,2\n")
    assert written_by_cmcfit(tmp_path / "a.csv") and not written_by_cmcfit(tmp_path / "b.csv")
    (tmp_path / "x.json").write_text('{"data": {"schema": "cmcfit.model/1"}}')
    assert not written_by_cmcfit(tmp_path / "x.json")  # only the top-level schema counts
    (tmp_path / "plotly.min.js").write_bytes(b"/* plotly.js v2 */" + PLOTLY_MARK)
    assert written_by_cmcfit(tmp_path / "plotly.min.js")


def test_which_folders_are_cmcfits(lab, tmp_path):
    empty = tmp_path / "empty"
    (empty / "models").mkdir(parents=True)  # folders without files hold nothing to lose
    assert all(folder_written_by_cmcfit(empty, kind) for kind in ("study", "simulate", "demo",
                                                                  "validate", "sensitivity",
                                                                  "figures"))
    assert folder_written_by_cmcfit(lab, "simulate")
    assert not folder_written_by_cmcfit(lab, "study")
    demo = tmp_path / "demo"
    (demo / "phantom").mkdir(parents=True)
    shutil.copy(lab / "truth.json", demo / "phantom" / "truth.json")
    assert folder_written_by_cmcfit(demo, "demo")
    val = tmp_path / "val"
    val.mkdir()
    (val / "validation.md").write_text("Validation against ground truth: 3 phantom hands ...\n")
    assert folder_written_by_cmcfit(val, "validate")
    (val / "validation.md").write_text("# my validation\n")
    assert not folder_written_by_cmcfit(val, "validate")
    sens = tmp_path / "sens"
    (sens / "nominal").mkdir(parents=True)
    (sens / "nominal" / "S01_right.json").write_text('{"d_mm": 1.0, "fingerprint": "ab"}\n')
    assert folder_written_by_cmcfit(sens, "sensitivity")
    held = tmp_path / "held"
    held.mkdir()
    (held / ".cmcfit-study.lock").write_text("4242\n")  # a study killed before study.json
    assert folder_written_by_cmcfit(held, "study") and folder_written_by_cmcfit(held,
                                                                              "sensitivity")
    assert not folder_written_by_cmcfit(held, "simulate")
    with pytest.raises(ValueError, match="Expected `kind` one of .*, got 'photos'"):
        folder_written_by_cmcfit(val, "photos")


def test_check_outputs_force_and_the_message(lab, tmp_path):
    notes, before = _foreign(lab, tmp_path, "notes.json")
    with pytest.raises(InputError, match=r"notes.json: -o exists and was not written by cmcfit: "
                                         r"refusing to replace it \(--force to replace\)"):
        check_outputs([Output(notes, "-o")], [])
    check_outputs([Output(notes, "-o")], [], force=True)
    with pytest.raises(InputError, match="is an input"):  # --force does not lift the others
        check_outputs([Output(notes, "-o")], [notes], force=True)
    folder = tmp_path / "f"
    folder.mkdir()
    (folder / "x.txt").write_text("x")
    with pytest.raises(InputError, match="OUT is a folder that cmcfit did not write"):
        check_outputs([Output(folder, "OUT", folder=True, kind="study")], [])
    check_outputs([Output(folder, "OUT", folder=True)], [])  # no kind: any folder
    check_outputs([Output(folder / "x.txt", "t", within=True)], [])  # its folder decides
    assert notes.read_bytes() == before
