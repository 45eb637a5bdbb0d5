"""Nothing lost, nothing overwritten: output paths, standard output, no partial output on error.

Each test's docstring says what used to happen before the rule it checks (issue 11, items 5–9
and 11).
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cmcfit.errors import InputError
from cmcfit.io import atomic_write_bytes
from cmcfit.outputs import Output, check_outputs, move_into_place, staged_folder


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "cmcfit", *map(str, args)],
                          capture_output=True, check=False, text=True, cwd=cwd, timeout=600)


@pytest.fixture(scope="module")
def hand(phantom_dir):
    """Trials of the right hand, its protocol file, and a model fitted with constant axes."""
    data, truth = phantom_dir
    h = next(h for h in truth["hands"] if h["side"] == "right")
    trials = [data / t for t in h["trials"]]
    return trials, data / "protocol_right.toml", data


@pytest.fixture(scope="module")
def model_file(hand, tmp_path_factory):
    trials, protocol, _ = hand
    path = tmp_path_factory.mktemp("model") / "m.json"
    r = run("fit", *trials, "--map", protocol, "--method", "constant", "-o", path)
    assert r.returncode == 0, r.stderr
    return path


def _copy(src: Path, dst: Path) -> Path:
    dst.write_bytes(src.read_bytes())
    return dst


# ---------------------------------------------------------------- 5: inputs and other outputs


def test_fit_refuses_an_output_that_is_an_input(hand, tmp_path):
    """`fit a.trc b.trc -o b.trc` used to replace the second repetition with the model."""
    trials, protocol, _ = hand
    a, b = _copy(trials[0], tmp_path / "a.trc"), _copy(trials[1], tmp_path / "b.trc")
    before = b.read_bytes()
    r = run("fit", a, b, "--map", protocol, "-o", b)
    assert r.returncode == 2
    assert "b.trc" in r.stderr and "is an input" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert b.read_bytes() == before


@pytest.mark.slow
def test_angles_refuses_an_output_that_is_its_trial(hand, model_file, tmp_path):
    """`angles m.json a.trc -o a.trc` used to replace the trial with its angles."""
    trials, protocol, _ = hand
    a = _copy(trials[0], tmp_path / "a.trc")
    before = a.read_bytes()
    r = run("angles", model_file, a, "--map", protocol, "-o", a)
    assert r.returncode == 2 and "is an input" in r.stderr
    assert a.read_bytes() == before
    r = run("angles", model_file, a, "--map", protocol, "-o", model_file)
    assert r.returncode == 2 and "is an input" in r.stderr


@pytest.mark.slow
def test_an_output_through_a_symlink_or_another_spelling_is_still_the_input(hand, tmp_path):
    """A symlink to the input, or ``dir/../a.trc``, used to pass as a different file."""
    trials, protocol, _ = hand
    a = _copy(trials[0], tmp_path / "a.trc")
    before = a.read_bytes()
    link = tmp_path / "link.trc"
    link.symlink_to(a)
    (tmp_path / "sub").mkdir()
    for out in (link, tmp_path / "sub" / ".." / "a.trc"):
        r = run("fit", a, "--map", protocol, "-o", out)
        assert r.returncode == 2 and "is an input" in r.stderr, (out, r.stderr)
    r = run("fit", link, "--map", protocol, "-o", a)  # the input through the link
    assert r.returncode == 2 and "is an input" in r.stderr
    assert a.read_bytes() == before


def test_two_outputs_at_one_path_are_refused(hand, tmp_path):
    """`-o m.json --report m.json` used to write the model and then the page over it."""
    trials, protocol, _ = hand
    r = run("fit", trials[0], "--map", protocol, "-o", tmp_path / "m.json", "--report",
            tmp_path / "m.json")
    assert r.returncode == 2
    assert "--report is also -o" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_read_only_output_is_refused_not_replaced(hand, tmp_path):
    """A read-only model file used to be replaced (os.replace ignores the file's mode)."""
    trials, protocol, _ = hand
    out = tmp_path / "m.json"
    out.write_text("keep me\n")
    out.chmod(0o444)
    r = run("fit", trials[0], "--map", protocol, "--method", "constant", "-o", out)
    assert r.returncode == 2 and "read-only" in r.stderr
    assert out.read_text() == "keep me\n"
    with pytest.raises(InputError, match="read-only: refusing to replace it"):
        atomic_write_bytes(out, b"new")
    assert out.read_text() == "keep me\n"


def test_check_outputs_rules(tmp_path):
    """The checks one by one (they used not to exist)."""
    src = tmp_path / "in.trc"
    src.write_text("x")
    with pytest.raises(InputError, match="is an input"):
        check_outputs([Output(src, "-o")], [src])
    with pytest.raises(InputError, match="folder .* does not exist"):
        check_outputs([Output(tmp_path / "nodir" / "m.json", "-o")], [src])
    with pytest.raises(InputError, match="is a folder"):
        check_outputs([Output(tmp_path, "-o")], [])
    with pytest.raises(InputError, match="cannot be standard output"):
        check_outputs([Output(Path("-"), "--report")], [])
    with pytest.raises(InputError, match="only one output"):
        check_outputs([Output(Path("-"), "-o", stdout_ok=True),
                       Output(Path("-"), "-p", stdout_ok=True)], [])
    with pytest.raises(InputError, match="is a file, not a folder"):
        check_outputs([Output(src, "-o", folder=True)], [])
    check_outputs([Output(tmp_path / "new" / "deeper", "-o", folder=True),
                   Output(tmp_path / "a" / "page.html", "--report", make_parent=True),
                   Output(Path("-"), "-o", stdout_ok=True)], [src])


@pytest.mark.slow
def test_export_and_report_refuse_their_inputs(model_file, tmp_path):
    """`export m.json -o m.json` used to write the OpenSim model over the model file."""
    m = _copy(model_file, tmp_path / "m.json")
    before = m.read_bytes()
    r = run("export", m, "--format", "osim", "-o", m)
    assert r.returncode == 2 and "is an input" in r.stderr
    assert m.read_bytes() == before
    study = tmp_path / "study"
    (study / "models").mkdir(parents=True)
    (study / "study.json").write_text("{}")
    r = run("report", study, "-o", study / "study.json")
    assert r.returncode == 2 and "is an input" in r.stderr
    assert (study / "study.json").read_text() == "{}"


# ---------------------------------------------------------------------- 6: standard output


@pytest.mark.slow
def test_fit_to_standard_output_writes_only_the_model_there(hand, tmp_path):
    """`-o -` used to write a file named "-" in the working folder."""
    trials, protocol, _ = hand
    r = run("fit", *trials, "--map", protocol, "--method", "constant", "-o", "-", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)  # nothing but the model
    assert data["schema"] == "cmcfit.model/1" and data["side"] == "right"
    assert "FE axis" in r.stderr
    assert not (tmp_path / "-").exists()


@pytest.mark.slow
def test_angles_to_standard_output_csv_and_mot(hand, model_file, tmp_path):
    """`angles ... -o -` used to write a file named "-"; now CSV (or .mot) on stdout."""
    trials, protocol, _ = hand
    r = run("angles", model_file, trials[0], "--map", protocol, "-o", "-", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "time_s,fe_deg,ps_deg,aa_deg,flags" and len(lines) > 100
    assert "samples" in r.stderr
    r = run("angles", model_file, trials[0], "--map", protocol, "-o", "-", "--format", "mot",
            cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "endheader" in r.stdout and "cmc_flexion" in r.stdout
    assert not (tmp_path / "-").exists()


# ------------------------------------------------------------------ 7: nothing on error


def test_outputs_are_checked_before_the_fit(hand, tmp_path):
    """`fit ... -o nodir/m.json --report r.html` used to fit, write r.html, plotly.min.js and
    the figures, and only then fail on the model file."""
    trials, protocol, _ = hand
    r = run("fit", *trials, "--map", protocol, "-o", tmp_path / "nodir" / "m.json",
            "--report", tmp_path / "r.html")
    assert r.returncode == 2
    assert "does not exist" in r.stderr and "nodir" in r.stderr
    assert "FE axis" not in r.stdout + r.stderr  # no fit ran
    assert list(tmp_path.iterdir()) == []


def test_a_failing_report_leaves_nothing_and_keeps_the_old_one(hand, tmp_path, monkeypatch):
    """A report cut short in its figures used to leave the new page, plotly.min.js and the
    figures drawn so far (over the old report)."""
    from cmcfit.api import fit_hand
    from cmcfit.report import figures as rfigures
    from cmcfit.report import html, write_hand_report

    trials, protocol, _ = hand
    result = fit_hand(trials[:1], marker_map=protocol, method="constant")
    page = tmp_path / "r.html"
    files = write_hand_report(result, trials[:1], page, figures=False)
    assert files.page == page and (tmp_path / html.PLOTLY_JS).is_file()
    old = page.read_bytes()

    def broken(data, folder, **kwargs):  # one figure drawn, then Ctrl-C
        Path(folder).mkdir(parents=True, exist_ok=True)
        (Path(folder) / "axes_3d.png").write_bytes(b"partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(rfigures, "write_figures", broken)
    other = fit_hand(trials, marker_map=protocol, method="constant")  # another page
    with pytest.raises(KeyboardInterrupt):
        write_hand_report(other, trials, page, figures=True)
    assert page.read_bytes() == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plotly.min.js", "r.html"]


def test_staged_folder_moves_folders_whole(tmp_path):
    target = tmp_path / "figs"
    target.mkdir()
    (target / "old.png").write_text("old")
    with staged_folder(tmp_path / "page.html") as stage:
        (stage / "figs").mkdir()
        (stage / "figs" / "new.png").write_text("new")
        (stage / "page.html").write_text("page")
        move_into_place(stage, [("figs", target), ("page.html", tmp_path / "page.html")])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figs", "page.html"]
    assert [p.name for p in target.iterdir()] == ["new.png"]


def _sigint_as_a_terminal_sends_it() -> None:
    """In the child before exec: SIGINT at its default and not blocked, as in a shell, whatever
    the test process inherited or set (an ignored or blocked SIGINT is passed on to a child)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _fit_with_report_interrupted(trials, protocol, folder: Path) -> tuple[int, str]:
    """Start ``cmcfit fit ... --report`` into ``folder`` and send SIGINT once the report's
    staging folder is seen being filled; returns the exit status and the standard error."""
    model, page = folder / "m.json", folder / "r.html"
    proc = subprocess.Popen([sys.executable, "-m", "cmcfit", "fit", *map(str, trials),
                             "--map", str(protocol), "--method", "constant", "-o", str(model),
                             "--report", str(page)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_sigint_as_a_terminal_sends_it)  # noqa: PLW1509 (signal calls only)
    deadline = time.monotonic() + 120
    stage = None
    while time.monotonic() < deadline and proc.poll() is None:
        stage = next(folder.glob(".r.html.*.tmp"), None)
        if stage is not None and (stage / "plotly.min.js").exists():
            break
        time.sleep(0.01)
    assert stage is not None and proc.poll() is None, "the report was not caught being written"
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=120)[1]
    return proc.returncode, err


@pytest.mark.slow
def test_sigint_during_the_report_leaves_the_model_and_no_partial_report(hand, tmp_path):
    """Ctrl-C while the report was written used to leave a partial report and no model.

    On a loaded machine the signal can land after the report is done (the process then exits
    0 with a whole report): such a try says nothing and is repeated, up to three times.
    """
    trials, protocol, _ = hand
    for attempt in range(3):
        folder = tmp_path / f"try{attempt}"
        folder.mkdir()
        code, err = _fit_with_report_interrupted(trials, protocol, folder)
        if code == 0:  # too late: the report was already in place
            assert (folder / "r.html").exists() and (folder / "m.json").exists()
            continue
        assert code == 130, err
        assert "Interrupted" in err or "Aborted" in err
        assert json.loads((folder / "m.json").read_text())["schema"] == "cmcfit.model/1"
        assert sorted(p.name for p in folder.iterdir()) == ["m.json"]
        return
    pytest.fail("the signal never arrived while the report was being written")


# ------------------------------------------------------------------------ 8: side of angles


def test_angles_refuses_a_model_of_the_other_side(hand, model_file, tmp_path):
    """A right-hand model on a trial read with the left protocol used to give angles."""
    trials, _, data = hand
    out = tmp_path / "a.csv"
    r = run("angles", model_file, trials[0], "--map", data / "protocol_left.toml", "-o", out)
    assert r.returncode == 2
    assert "protocol_left.toml" in r.stderr and "'left'" in r.stderr \
        and "right hand" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()


# ------------------------------------------------------------------- 9: partial references


@pytest.mark.slow
def test_one_reference_flag_keeps_the_protocol_files_other_axis(hand, tmp_path):
    """`--fe-reference` alone used to replace the protocol file's aa_axis by the default."""
    trials, protocol, _ = hand
    text = protocol.read_text() + "\n[reference]\nfe_axis = [0.0, 0.0, 1.0]\n" \
                                  "aa_axis = [0.0, 0.6, 0.8]\n"
    proto = tmp_path / "protocol.toml"
    proto.write_text(text)
    out = tmp_path / "m.json"
    r = run("fit", trials[0], "--map", proto, "--method", "constant", "-o", out,
            "--fe-reference", "1,0,0")
    assert r.returncode == 0, r.stderr
    ref = json.loads(out.read_text())["reference"]
    assert ref["fe_axis"] == pytest.approx([1.0, 0.0, 0.0])
    assert ref["aa_axis"] == pytest.approx([0.0, 0.6, 0.8])
    r = run("fit", trials[0], "--map", proto, "--method", "constant", "-o", out,
            "--aa-reference", "0,0,1")
    assert r.returncode == 0, r.stderr
    ref = json.loads(out.read_text())["reference"]
    assert ref["fe_axis"] == pytest.approx([0.0, 0.0, 1.0])
    assert ref["aa_axis"] == pytest.approx([0.0, 0.0, 1.0])


# --------------------------------------------------------------------------- 11: messages


@pytest.mark.parametrize(("flag", "value", "allowed"), [
    ("--static-min-s", "inf", "a finite number >= 0"),
    ("--static-min-s", "-1", "a finite number >= 0"),
    ("--static-speed-mm-s", "0", "a finite number > 0"),
    ("--sigma-ps-deg", "nan", "a finite number > 0"),
    ("--mu-d-mm", "inf", "a finite number"),
])
def test_a_bad_number_names_the_flag_and_what_is_allowed(hand, flag, value, allowed):
    """`--static-min-s inf` used to say "Expected `static_min_s` >= 0, got inf"."""
    trials, protocol, _ = hand
    r = run("fit", trials[0], "--map", protocol, flag, value)
    assert r.returncode == 2
    assert flag in r.stderr and allowed in r.stderr and value in r.stderr
    assert flag.lstrip("-").replace("-", "_") not in r.stderr  # not the Python name


@pytest.mark.slow
def test_simulate_range_and_plural(tmp_path):
    """`simulate --subjects 1` used to print "(1 subjects)"; --gap-fraction 0.7 named the
    Python parameter `gap_fraction`."""
    r = run("simulate", tmp_path / "p", "--gap-fraction", "0.7")
    assert r.returncode == 2 and "--gap-fraction" in r.stderr and "[0, 0.5)" in r.stderr
    assert "gap_fraction" not in r.stderr
    r = run("simulate", tmp_path / "p", "--subjects", "1", "--samples", "200")
    assert r.returncode == 0, r.stderr
    assert "4 trials of 2 hands (1 subject)" in r.stdout


def test_markers_json_rounds_the_duration(tmp_path):
    """`markers --json` used to print duration_s as 0.9399999999999995."""
    import numpy as np

    from cmcfit.io import Trial, write_trial

    n, rate = 95, 100.0
    markers = np.random.default_rng(0).normal(size=(n, 6, 3)) * 10
    path = tmp_path / "t.trc"
    write_trial(path, Trial(markers=markers, labels=("H1", "H2", "H3", "T1", "T2", "T3"),
                            rate_hz=rate, time_s=10.01 + np.arange(n) / rate))
    r = run("markers", path, "--json")
    assert r.returncode == 0, r.stderr
    assert '"duration_s": 0.94,' in r.stdout
