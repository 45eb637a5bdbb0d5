"""The report: page data, static figures, the commands, and the page rendered in headless Chromium.

The browser test drives Debian's Chromium (``/usr/bin/chromium``) through the DevTools protocol
(a websocket to ``--remote-debugging-port``) with the network off: the page is opened from a
``file://`` URL and every other request goes to a dead proxy. It fails on any console error,
uncaught exception or failed load; checks that the 3-D view and every plot drew and that the
tables are there; and saves a screenshot under ``tmp_path`` (copied to ``$CMCFIT_ARTIFACTS`` when
set).
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cmcfit.errors import InputError
from cmcfit.io import MarkerMap, resolve_map
from cmcfit.io.manifest import read_manifest
from cmcfit.report import write_hand_report, write_study_report
from cmcfit.report.data import hand_data, stride_for, study_data, study_inputs
from cmcfit.simulate import PhantomOptions, simulate_cohort
from cmcfit.study import run_study

CHROMIUM = Path("/usr/bin/chromium")
ARTIFACTS_ENV = "CMCFIT_ARTIFACTS"


# ----------------------------------------------------------------------------- the browser


class Browser:
    """Headless Chromium driven over the DevTools protocol (one page, events collected)."""

    FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--proxy-server=127.0.0.1:9", "--proxy-bypass-list=<-loopback>",
             "--hide-scrollbars", "--mute-audio", "--remote-debugging-port=0")

    def __init__(self, profile: Path, width: int = 1400, height: int = 1000) -> None:
        import websocket  # test extra: websocket-client

        profile.mkdir(parents=True, exist_ok=True)
        self.log = profile / "chromium.log"
        with open(self.log, "wb") as log:  # the child keeps its own copy of the descriptor
            self.proc = subprocess.Popen(
                [str(CHROMIUM), *self.FLAGS, f"--user-data-dir={profile}",
                 f"--window-size={width},{height}", "about:blank"],
                stdout=subprocess.DEVNULL, stderr=log, stdin=subprocess.DEVNULL)
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not (port_file.is_file() and len(port_file.read_text().split()) >= 2):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise RuntimeError(f"chromium did not start: {self.log.read_text()[-2000:]}")
            time.sleep(0.05)
        port, path = port_file.read_text().split()[:2]
        self.ws = websocket.create_connection(f"ws://127.0.0.1:{port}{path}", timeout=60,
                                              suppress_origin=True)
        self.next_id = 0
        self.events: list[dict] = []
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target,
                                 flatten=True)["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            self.call(f"{domain}.enable", session=True)
        self.call("Emulation.setDeviceMetricsOverride", session=True, width=width,
                  height=height, deviceScaleFactor=1, mobile=False)

    def call(self, method: str, *, session: bool = False, timeout: float = 120, **params):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params}
        if session:
            msg["sessionId"] = self.session
        self.ws.send(json.dumps(msg))
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            reply = json.loads(self.ws.recv())
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            if "method" in reply:
                self.events.append(reply)
        raise TimeoutError(method)

    def evaluate(self, expression: str, *, await_promise: bool = False):
        r = self.call("Runtime.evaluate", session=True, expression=expression,
                      returnByValue=True, awaitPromise=await_promise)
        if "exceptionDetails" in r:
            raise RuntimeError(f"{expression[:60]}...: {r['exceptionDetails']}")
        return r["result"].get("value")

    def open(self, url: str, timeout: float = 60) -> None:
        """Navigate and wait for the new page's load event."""
        seen = len(self.events)
        self.call("Page.navigate", session=True, url=url)
        deadline = time.monotonic() + timeout
        while not any(e["method"] == "Page.loadEventFired" for e in self.events[seen:]):
            if time.monotonic() > deadline:
                raise TimeoutError(f"load of {url}")
            self.ws.settimeout(max(0.1, deadline - time.monotonic()))
            try:
                msg = json.loads(self.ws.recv())
            finally:
                self.ws.settimeout(60)
            if "method" in msg:
                self.events.append(msg)

    def wait_for(self, expression: str, timeout: float = 90) -> None:
        deadline = time.monotonic() + timeout
        while not self.evaluate(f"!!({expression})"):
            if time.monotonic() > deadline:
                raise TimeoutError(expression)
            time.sleep(0.1)

    def errors(self) -> list[str]:
        """Console errors, uncaught exceptions and failed loads seen so far."""
        out = []
        for e in self.events:
            m, p = e["method"], e.get("params", {})
            if m == "Runtime.exceptionThrown":
                d = p["exceptionDetails"]
                out.append(f"exception: {d.get('exception', {}).get('description') or d['text']}")
            elif m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append("console: " + " ".join(str(a.get("value", a.get("description")))
                                                  for a in p.get("args", [])))
            elif m == "Log.entryAdded" and p["entry"]["level"] == "error":
                out.append(f"log: {p['entry']['text']} {p['entry'].get('url', '')}")
        return out

    def screenshot(self, path: Path, clip: dict | None = None) -> bytes:
        params: dict = {"format": "png", "captureBeyondViewport": True}
        if clip:
            params["clip"] = {**clip, "scale": 1}
        png = base64.b64decode(self.call("Page.captureScreenshot", session=True,
                                         **params)["data"])
        path.write_bytes(png)
        return png

    def close(self) -> None:
        try:
            if getattr(self, "ws", None) is not None:
                self.ws.close()
        finally:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


needs_chromium = pytest.mark.skipif(
    not CHROMIUM.is_file(),
    reason="needs Debian's chromium at /usr/bin/chromium (apt-get install chromium; .ci/run "
           "installs it)")

#: What the page reports about itself once every plot is drawn.
CHECK = r"""
(function () {
  var R = window.cmcfitReport, out = {errors: R.errors.slice(), drawn: R.drawn, plots: []};
  document.querySelectorAll('.plot[data-plot]').forEach(function (div) {
    var kind = div.getAttribute('data-plot'), svg = div.querySelectorAll('svg.main-svg');
    var paths = 0;
    div.querySelectorAll('g.cartesianlayer g.trace path').forEach(
      function (p) { if ((p.getAttribute('d') || '').length > 4) { paths++; } });
    var canvases = Array.prototype.filter.call(div.querySelectorAll('canvas'), function (c) {
      return c.width > 0 && c.height > 0; }).length;
    var r = div.getBoundingClientRect();
    out.plots.push({kind: kind, hand: div.getAttribute('data-hand'),
                    drawn: div.getAttribute('data-drawn') === '1', svg: svg.length,
                    paths: paths, canvases: canvases, traces: (div.data || []).length,
                    rect: {x: r.left + window.scrollX, y: r.top + window.scrollY,
                           width: r.width, height: r.height}});
  });
  out.tables = {};
  document.querySelectorAll('table[id]').forEach(function (t) {
    out.tables[t.id] = t.tBodies[0] ? t.tBodies[0].rows.length : 0; });
  out.cards = document.querySelectorAll('details.card').length;
  out.height = document.documentElement.scrollHeight;
  return out;
})()
"""


def _distinct_colours(png: bytes) -> int:
    from PIL import Image  # pillow comes with matplotlib

    img = Image.open(io.BytesIO(png)).convert("RGB")
    return len(img.getcolors(maxcolors=1 << 24))


# ------------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def study_out(tmp_path_factory):
    """Two subjects (four hands), 1200 samples per repetition, the manifest's default
    approaches: the published four and the default method (hybrid)."""
    base = tmp_path_factory.mktemp("report")
    simulate_cohort(base / "data", n_subjects=2, options=PhantomOptions(n_samples=1200), seed=3)
    result = run_study(read_manifest(base / "data" / "study.toml"), base / "out", workers=2)
    assert not result.failures
    files = write_study_report(base / "out")
    return base, files


# ----------------------------------------------------------------------------- page data


def test_stride_keeps_at_most_max_points():
    for n in (1, 599, 600, 601, 4500, 9001):
        s = stride_for(n, 600)
        assert len(range(0, n, s)) <= 600 and (s == 1 or len(range(0, n, s - 1)) > 600)


@pytest.mark.slow
def test_study_data_holds_every_hand_and_table(study_out):
    base, _ = study_out
    data = study_data(base / "out")
    assert data["methods"] == ["constant", "anatomy", "recon3", "recon2", "hybrid"]
    assert data["primary"] == "hybrid"
    assert [h["key"] for h in data["hands"]] == ["S01_right", "S01_left", "S02_right",
                                                 "S02_left"]
    ids = {t["id"] for t in data["tables"]}
    assert {"summary", "table2_axes", "table3_rom", "table4_repeatability", "hands",
            "truth"} <= ids
    assert set(data["verdict_counts"]) == set(data["methods"])
    assert sum(data["verdict_counts"]["anatomy"].values()) == 4
    for hand in data["hands"]:
        assert set(hand["verdicts"]) == set(data["methods"])
        assert all(v["verdict"] in ("ok", "warning", "unreliable")
                   for v in hand["verdicts"].values())
    for hand in data["hands"]:
        assert hand["primary"] == "hybrid" and len(hand["reps"]) == 2
        for rep in hand["reps"]:
            assert len(rep["fe"]) <= 600 and len(rep["t2"][0]) == len(rep["fe"])
            assert set(rep["ps_by"]) == set(data["methods"])
        assert len(hand["geometry"]["axes"]) == 5
        assert np.array(hand["geometry"]["hand_markers"]).shape == (3, 3)
    means = {(m["method"], m["axis"]): m for m in data["cohort"]["means"]}
    assert len(means) == 10
    assert means[("constant", "FE")]["half_angle_deg"] == pytest.approx(0.0, abs=1e-6)
    assert means[("anatomy", "AA")]["half_angle_deg"] > 0
    for m in means.values():
        assert np.linalg.norm(m["dir"]) == pytest.approx(1.0, abs=1e-3)


@pytest.mark.slow
def test_reference_pose_puts_the_aa_axis_through_the_thumb_fcs(study_out):
    """At θ = (0, skew, 0) the AA axis of a model is perpendicular to the PS segment, which is
    perpendicular to the FE axis, and the two are d apart."""
    base, _ = study_out
    hand = study_data(base / "out")["hands"][0]
    for a in hand["geometry"]["axes"]:
        fe_p, fe_d = np.array(a["fe_point"]), np.array(a["fe_dir"])
        aa_p, aa_d = np.array(a["aa_point"]), np.array(a["aa_dir"])
        ps = aa_p - fe_p
        assert np.linalg.norm(ps) == pytest.approx(abs(a["d_mm"]), abs=0.02)
        assert abs(ps @ fe_d) < 0.05 and abs(ps @ aa_d) < 0.05


@pytest.mark.slow
def test_the_aa_axis_is_carried_into_the_hand_tcs_by_the_model(study_out):
    """The AA direction shown is the model's thumb-TCS axis rotated by the thumb TCS pose at
    θ = (0, skew, 0) (JointModel.thumb_pose), and the thumb markers sit at that pose."""
    from cmcfit.api import load_model
    from cmcfit.report.data import model_axes, reference_pose

    base, _ = study_out
    path = base / "out" / "models" / "S02_left_recon2.json"
    model, skew = load_model(path), json.loads(path.read_text())["skew_deg"]
    R, p = reference_pose(model, skew)
    ax = model_axes(model, skew)
    np.testing.assert_allclose(ax["aa_dir"], R @ model.aa_axis, atol=1e-12)
    np.testing.assert_allclose(ax["fe_dir"], model.fe_axis, atol=1e-12)
    hand = next(h for h in study_data(base / "out")["hands"] if h["key"] == "S01_right")
    t1 = np.array(hand["geometry"]["thumb_markers"][0])
    ref = np.array(hand["geometry"]["reference_R"])
    # the markers are shown at the primary approach's reference pose
    primary = base / "out" / "models" / f"S01_right_{hand['primary']}.json"
    R, p = reference_pose(load_model(primary), json.loads(primary.read_text())["skew_deg"])
    np.testing.assert_allclose(t1, p, atol=0.01)  # T1 is the thumb TCS origin
    np.testing.assert_allclose(ref, R, atol=1e-5)


@pytest.mark.slow
def test_a_missing_trial_is_a_note_not_a_failure(study_out, tmp_path):
    base, _ = study_out
    model = json.loads((base / "out" / "models" / "S01_right_anatomy.json").read_text())
    hand = hand_data({"anatomy": model}, [tmp_path / "gone.trc"], MarkerMap(), subject="S01",
                     side="right")
    assert hand["reps"] == [] and "gone.trc" in hand["notes"][0]
    assert hand["geometry"]["hand_markers"] is None


def test_the_study_report_counts_its_hands_as_they_are_done(study_out, tmp_path):
    """``on_progress`` (the bar of ``cmcfit report``) is called once per hand, in order, ending
    at the number of hands, with and without the figures."""
    out = study_out[0] / "out"
    n = len(study_inputs(out).jobs)
    assert n > 1
    for figures in (False, True):
        seen: list[tuple[int, int]] = []
        write_study_report(out, output=tmp_path / f"r{figures}.html", figures=figures,
                           workers=1, on_progress=lambda d, t, seen=seen: seen.append((d, t)))
        assert seen == [(i + 1, n) for i in range(n)]


def test_report_of_a_folder_that_is_no_study(tmp_path):
    with pytest.raises(InputError, match=r"no such folder"):
        write_study_report(tmp_path / "nothing")
    with pytest.raises(InputError, match=r"not a study output \(no study.json\)"):
        write_study_report(tmp_path)
    (tmp_path / "study.json").write_text(json.dumps({"schema": "cmcfit.study/1", "methods":
                                                     ["anatomy"], "hands": []}))
    with pytest.raises(InputError, match=r"no fitted hand to report"):
        write_study_report(tmp_path)


def test_hand_data_needs_a_model():
    with pytest.raises(InputError, match=r"no models to report"):
        hand_data({}, [], MarkerMap())


# ----------------------------------------------------------------------------- the files


@pytest.mark.slow
def test_report_files_are_offline_and_small(study_out):
    base, files = study_out
    page = files.page.read_text(encoding="utf-8")
    assert files.page == base / "out" / "report.html"
    assert files.plotly_js == base / "out" / "plotly.min.js"
    assert files.plotly_js.stat().st_size > 1_000_000
    assert '<script src="plotly.min.js"></script>' in page
    assert "http://" not in page.replace("http://www.w3.org", "")
    assert "https://" not in page and "cdn" not in page.lower()
    assert files.page_bytes < 1_500_000  # four hands
    for table in ("table-summary", "table-table2_axes", "table-table3_rom",
                  "table-table4_repeatability", "table-truth", "table-hands"):
        assert f'id="{table}"' in page
    # the verdict is the first section, above every table and plot
    first = page.index('<section id="verdict">')
    assert first < page.index('<section id="summary">') < page.index("data-plot")
    assert "hands get <b>ok</b> with their primary approach" in page[first:]


@pytest.mark.slow
def test_figures_are_written_as_png_and_svg(study_out):
    base, files = study_out
    figs = base / "out" / "figures"
    names = {p.name for p in files.figures}
    for stem in ("axes_3d", "distributions", "repeatability", "hands/S01_right_motion",
                 "hands/S01_right_paths", "hands/S02_left_diagnostics"):
        png, svg = figs / f"{stem}.png", figs / f"{stem}.svg"
        assert png.name in names and svg.name in names
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
        text = svg.read_text(encoding="utf-8")
        assert text.lstrip().startswith("<?xml") and "<svg" in text
        assert svg.stat().st_size > 10_000
    from PIL import Image

    with Image.open(figs / "distributions.png") as img:
        assert img.width > 800 and img.height > 400
    assert _distinct_colours((figs / "axes_3d.png").read_bytes()) > 50
    svg = (figs / "distributions.svg").read_text(encoding="utf-8")
    assert "FE range of motion (deg)" in svg and "paper 76 deg" in svg  # labels and units
    assert "θ1 FE (deg)" in (figs / "hands" / "S01_right_motion.svg").read_text(encoding="utf-8")
    assert "x distal (mm)" in (figs / "hands" / "S01_right_paths.svg").read_text(
        encoding="utf-8")


def _report_files(folder: Path) -> dict[str, bytes]:
    """Every file of a report folder (path relative to it → bytes), the page's time stamp
    blanked."""
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            content = p.read_bytes()
            if p.suffix == ".html":
                content = re.sub(rb"written \d{4}-\d\d-\d\d \d\d:\d\d", b"written -", content)
            out[p.relative_to(folder).as_posix()] = content
    return out


@pytest.mark.slow
def test_the_report_is_the_same_whatever_the_workers(study_out, tmp_path):
    """The per-hand work (page data and figures) on one process or on a pool of two gives the
    same files, byte for byte (but for the time the page was written), in the same order."""
    base, _ = study_out
    one = write_study_report(base / "out", output=tmp_path / "one" / "report.html", workers=1)
    two = write_study_report(base / "out", output=tmp_path / "two" / "report.html", workers=2)
    a, b = _report_files(tmp_path / "one"), _report_files(tmp_path / "two")
    assert len(a) == len(one.figures) + 2 == 4 * 6 + 3 * 2 + 2  # page, plotly.js, figures
    assert a.keys() == b.keys() and [k for k in a if a[k] != b[k]] == []
    assert ([p.relative_to(tmp_path / "one") for p in one.figures]
            == [p.relative_to(tmp_path / "two") for p in two.figures])
    assert b"<dc:date>" not in a["figures/axes_3d.svg"]  # no date in the SVGs


@pytest.mark.slow
@pytest.mark.cluster
def test_the_report_runs_on_a_dask_cluster(study_out, tmp_path):
    """The report's jobs (per-hand data and figures, returned as bytes) on the workers of a
    Dask cluster give the same files."""
    distributed = pytest.importorskip("distributed")
    base, _ = study_out
    write_study_report(base / "out", output=tmp_path / "one" / "report.html", workers=1)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", scheduler_port=0, dashboard_address=None,
                                  silence_logs=40) as cluster, \
            distributed.Client(cluster) as client:
        write_study_report(base / "out", output=tmp_path / "dask" / "report.html",
                           executor=client.get_executor(pure=False))
        assert len(client.scheduler_info()["workers"]) == 2
    assert _report_files(tmp_path / "dask") == _report_files(tmp_path / "one")


def test_matplotlib_and_plotly_are_imported_lazily():
    code = ("import cmcfit, cmcfit.report, cmcfit.report.data, cmcfit.cli, sys; "
            "print(sorted(m for m in ('matplotlib', 'plotly') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "[]"


# ---------------------------------------------------------------------------- the commands


def _run(*args):
    return subprocess.run([sys.executable, "-m", "cmcfit", *map(str, args)],
                          capture_output=True, text=True, check=False, timeout=600)


@pytest.mark.slow
def test_report_command(study_out, tmp_path):
    base, _ = study_out
    out = tmp_path / "copy"
    shutil.copytree(base / "out", out, ignore=shutil.ignore_patterns("figures", "report.html",
                                                                     "plotly.min.js"))
    r = _run("report", out, "--no-figures", "--workers", "2")
    assert r.returncode == 0, r.stderr
    assert (out / "report.html").is_file() and (out / "plotly.min.js").is_file()
    assert not (out / "figures").exists()
    assert "report.html" in r.stdout and "MB" in r.stdout


def test_report_command_on_a_folder_that_is_no_study(tmp_path):
    r = _run("report", tmp_path)
    assert r.returncode == 2
    assert "not a study output (no study.json)" in r.stderr
    assert not (tmp_path / "report.html").exists()


@pytest.mark.slow
def test_fit_report_option(phantom_dir, tmp_path):
    data, truth = phantom_dir
    hand = truth["hands"][0]
    page = tmp_path / "hand.html"
    r = _run("fit", *(data / t for t in hand["trials"]), "--map", data / "protocol_right.toml",
             "-o", tmp_path / "model.json", "--report", page)
    assert r.returncode == 0, r.stderr
    assert page.is_file() and (tmp_path / "plotly.min.js").is_file()
    text = page.read_text(encoding="utf-8")
    assert '"kind":"hand"' in text and "S01_right_rep1.trc" in text
    figs = tmp_path / "hand_figures"
    assert (figs / "axes_3d.png").is_file() and (figs / "hands" / "right_paths.svg").is_file()
    assert f"wrote {page}" in r.stdout


@pytest.mark.slow
def test_fit_report_to_an_unwritable_place_fails_cleanly(phantom_dir, tmp_path):
    data, truth = phantom_dir
    hand = truth["hands"][0]
    r = _run("fit", *(data / t for t in hand["trials"]), "--map", data / "protocol_right.toml",
             "--report", tmp_path / "missing" / "dir" / "hand.html", "--no-report-figures")
    assert r.returncode == 0, r.stderr  # folders are created
    assert (tmp_path / "missing" / "dir" / "hand.html").is_file()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = _run("fit", *(data / t for t in hand["trials"]), "--map", data / "protocol_right.toml",
             "--report", blocker / "hand.html")
    assert r.returncode == 2 and "cmcfit" in r.stderr and "hand.html" in r.stderr


@pytest.mark.slow
def test_demo_command_writes_the_study_and_the_report(tmp_path):
    out = tmp_path / "demo"
    args = ("demo", out, "--hands", "2", "--samples", "600", "--no-figures")
    r = _run(*args)
    assert r.returncode == 0, r.stderr
    assert "Against the truth (2 hands" in r.stdout
    for method in ("constant", "anatomy", "recon3", "recon2", "hybrid"):
        assert f"\n  {method} " in r.stdout
        assert (out / "study" / "models" / f"S01_left_{method}.json").is_file()
    assert (out / "phantom" / "truth.json").is_file()
    assert (out / "study" / "table2_axes.md").is_file()
    assert (out / "study" / "report.html").is_file() and (out / "study" / "plotly.min.js").is_file()
    assert f"Report: {out / 'study' / 'report.html'}" in r.stdout
    again = _run(*args)  # a second run reuses the fits
    assert again.returncode == 0 and "0 fits, 10 reused" in again.stdout


def test_demo_rejects_an_odd_number_of_hands(tmp_path):
    r = _run("demo", tmp_path / "d", "--hands", "3")
    assert r.returncode == 2 and "even" in r.stderr


# ----------------------------------------------------------------------------- the browser


def _artifact(path: Path) -> None:
    target = os.environ.get(ARTIFACTS_ENV)
    if target:
        Path(target).mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, Path(target) / path.name)


def _check_page(page: Path, profile: Path, shot: Path, *, n_cards: int) -> dict:
    browser = Browser(profile)
    try:
        browser.open(page.resolve().as_uri())
        # set to "1" once the page's plots are drawn, or to "error" if plotly.js did not load
        browser.wait_for("document.getElementById('cmcfit-status').getAttribute('data-ready')")
        ready = browser.evaluate("document.getElementById('cmcfit-status')"
                                 ".getAttribute('data-ready')")
        assert ready == "1", (ready, browser.evaluate("window.cmcfitReport.errors"),
                              browser.errors())
        browser.evaluate("window.cmcfitReport.renderAll()", await_promise=True)
        browser.wait_for("window.cmcfitReport.pending === 0")
        time.sleep(0.5)  # let WebGL present a frame
        state = browser.evaluate(CHECK)
        # exercise the interactive parts: a hand's axes in the 3-D view, and a sortable table
        if n_cards > 1:
            browser.evaluate("var s = document.getElementById('hand-select'); s.value = '1'; "
                             "s.dispatchEvent(new Event('change'))")
            browser.wait_for("document.getElementById('view3d').data.length > "
                             f"{state['plots'][0]['traces']}")
            browser.evaluate("document.querySelector('#table-hands thead th:nth-child(4)')"
                             ".click()")
            assert browser.evaluate(
                "document.querySelector('#table-hands thead th:nth-child(4)')"
                ".getAttribute('data-sort')") == "asc"
        view = next(p for p in state["plots"] if p["kind"] == "view3d")
        browser.evaluate("window.scrollTo(0, 0)")
        png3d = browser.screenshot(shot.with_name("view3d.png"), clip=view["rect"])
        browser.screenshot(shot, clip={"x": 0, "y": 0, "width": 1400,
                                       "height": min(state["height"], 7000)})
        state["view3d_colours"] = _distinct_colours(png3d)
        # the verdict is shown, visibly, on every hand card and in the cohort summary
        state["verdict_badges"] = browser.evaluate(
            "Array.from(document.querySelectorAll('details.card > summary .verdict'))"
            ".filter(e => e.getBoundingClientRect().width > 0 && /^(ok|WARNING|UNRELIABLE)$/"
            ".test(e.textContent)).length")
        state["verdict_counts_rows"] = browser.evaluate(
            "document.querySelectorAll('#summary table.verdict-counts tbody tr').length")
        state["browser_errors"] = browser.errors()
        return state
    finally:
        browser.close()


@pytest.mark.slow
@pytest.mark.browser
@needs_chromium
def test_study_report_renders_in_chromium(study_out, tmp_path):
    _, files = study_out
    shot = tmp_path / "report_screenshot.png"
    state = _check_page(files.page, tmp_path / "profile", shot, n_cards=4)
    _artifact(shot)
    assert state["browser_errors"] == [], state["browser_errors"]
    assert state["errors"] == [], state["errors"]
    plots = state["plots"]
    kinds = [p["kind"] for p in plots]
    assert kinds.count("view3d") == 1 and kinds.count("dist") == 6 and kinds.count("repeat") == 4
    for kind in ("angles", "envelope", "psby", "radial", "palmar", "restarts"):
        assert kinds.count(kind) == 4, kind
    for p in plots:
        assert p["drawn"] and p["svg"] > 0 and p["rect"]["width"] > 100, p
        if p["kind"] == "view3d":
            assert p["canvases"] > 0 and p["traces"] >= 10, p
        else:
            assert p["paths"] > 0, p
    assert state["view3d_colours"] > 200  # the WebGL scene drew, not a blank canvas
    # five approaches (the published four and hybrid), four hands
    assert state["tables"]["table-summary"] == 5 and state["tables"]["table-table2_axes"] == 10
    assert state["tables"]["table-table3_rom"] == 5
    assert state["tables"]["table-table4_repeatability"] == 5
    assert state["tables"]["table-hands"] == 20 and state["tables"]["table-truth"] == 5
    assert state["cards"] == 4
    assert state["verdict_badges"] == 4, state["verdict_badges"]  # one on every card's header
    assert state["verdict_counts_rows"] == 5  # the cohort summary's counts, one per approach
    assert shot.stat().st_size > 50_000


@pytest.mark.slow
@pytest.mark.browser
@needs_chromium
def test_hand_report_renders_in_chromium(phantom_dir, tmp_path):
    from cmcfit.api import fit_hand

    data, truth = phantom_dir
    hand = truth["hands"][1]
    trials = [data / t for t in hand["trials"]]
    result = fit_hand(trials, marker_map=data / "protocol_left.toml")
    files = write_hand_report(result, trials, tmp_path / "hand.html", figures=False,
                              marker_map=resolve_map(data / "protocol_left.toml"))
    shot = tmp_path / "hand_screenshot.png"
    state = _check_page(files.page, tmp_path / "profile", shot, n_cards=1)
    _artifact(shot)
    assert state["browser_errors"] == [] and state["errors"] == []
    assert all(p["drawn"] and p["svg"] > 0 for p in state["plots"]), state["plots"]
    assert state["view3d_colours"] > 200 and state["cards"] == 1
    assert state["verdict_badges"] == 1  # the hand's verdict, beside its name


@pytest.mark.slow
@pytest.mark.browser
@needs_chromium
def test_the_browser_check_catches_a_broken_page(study_out, tmp_path):
    """The harness itself: a page whose script throws, and one without plotly.js, must fail."""
    _, files = study_out
    folder = tmp_path / "broken"
    folder.mkdir()
    text = files.page.read_text(encoding="utf-8")
    (folder / "report.html").write_text(text, encoding="utf-8")  # no plotly.min.js beside it
    (folder / "throws.html").write_text(
        "<!DOCTYPE html><html><body><script>console.error('boom'); undefinedFunction();"
        "</script></body></html>", encoding="utf-8")
    browser = Browser(tmp_path / "profile")
    try:
        browser.open((folder / "report.html").as_uri())
        browser.wait_for("document.getElementById('cmcfit-status').getAttribute('data-ready')")
        page_errors = browser.evaluate("window.cmcfitReport.errors")
        assert any("plotly.min.js" in e for e in page_errors), page_errors
        browser.open((folder / "throws.html").as_uri())
        errors = browser.errors()
        assert any("boom" in e for e in errors) and any("undefinedFunction" in e
                                                        for e in errors), errors
    finally:
        browser.close()
