"""The HTML report: one self-contained page, with plotly.js written once beside it.

The page holds its data as JSON (:mod:`cmcfit.report.data`), its tables as plain HTML (readable
without scripts, sortable with them), and a small script (``report.js``) that draws the plots
with plotly.js from ``plotly.min.js`` in the same folder: no network, no CDN. The plots of a hand
card are drawn when the card is opened. Errors of the page's scripts are recorded in
``window.cmcfitReport.errors`` (and logged to the console), which the browser test reads.
"""

from __future__ import annotations

import html
import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from cmcfit.errors import InputError
from cmcfit.io import MarkerMap, Trial, atomic_write_bytes
from cmcfit.outputs import GENERATOR_META
from cmcfit.report import data as rdata
from cmcfit.results import PUBLISHED_RMS_MM

__all__ = ["PLOTLY_JS", "ReportFiles", "render_page", "write_hand_report", "write_study_report"]

log = logging.getLogger(__name__)

#: File name of plotly.js beside a report (copied from the installed plotly package).
PLOTLY_JS = "plotly.min.js"


@dataclass(frozen=True)
class ReportFiles:
    """What a report wrote.

    Attributes
    ----------
    page : Path
        The HTML page.
    plotly_js : Path
        plotly.js beside it.
    figures : list of Path
        Static figures (PNG and SVG).
    page_bytes, total_bytes : int
        Size of the page, and of the page with plotly.js and the figures.
    elapsed_s : float
    """

    page: Path
    plotly_js: Path
    figures: list[Path] = field(default_factory=list)
    page_bytes: int = 0
    total_bytes: int = 0
    elapsed_s: float = 0.0


def _asset(name: str) -> str:
    return resources.files("cmcfit.report").joinpath(name).read_text(encoding="utf-8")


def _plotly_source() -> Path:
    """The plotly.min.js shipped by the installed plotly package."""
    try:
        spec = resources.files("plotly").joinpath("package_data", PLOTLY_JS)
    except ModuleNotFoundError:
        raise InputError(None, "the report needs plotly: pip install cmcfit (it is a "
                               "dependency) or pip install plotly") from None
    path = Path(str(spec))
    if not path.is_file():  # pragma: no cover - a broken plotly install
        raise InputError(path, "plotly is installed without its plotly.min.js")
    return path


def write_plotly_js(folder: Path) -> Path:
    """Copy plotly.min.js into ``folder`` (with :data:`cmcfit.outputs.PLOTLY_MARK` at its
    end) unless the same file is there already."""
    from cmcfit.outputs import PLOTLY_MARK

    src = _plotly_source()
    dst = folder / PLOTLY_JS
    data = src.read_bytes() + PLOTLY_MARK  # the mark that says cmcfit wrote it
    if not (dst.is_file() and dst.stat().st_size == len(data) and dst.read_bytes() == data):
        atomic_write_bytes(dst, data)
    return dst


# ------------------------------------------------------------------------------------- tables


def _fmt(value: Any, fmt: int | None) -> str:
    if value is None:
        return "–"
    if isinstance(value, list):
        return "(" + ", ".join(_fmt(v, fmt if fmt is not None else 3) for v in value) + ")"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        if fmt is None:
            return f"{value:g}"
        return f"{value:.{fmt}f}"
    return str(value)


def table_html(table: dict, *, css: str = "sortable", caption: str | None = None) -> str:
    """A table dict (``columns``: name and decimals ``fmt``; ``rows``) as an HTML table.

    Numeric cells carry their value in ``data-v`` for sorting; ``–`` is a missing value.
    """
    cols = table["columns"]
    ident = f' id="table-{table["id"]}"' if "id" in table else ""
    out = [f'<div class="table-wrap"><table class="{css}"{ident}>']
    if caption:
        out.append(f"<caption>{html.escape(caption)}</caption>")
    out.append("<thead><tr>")
    for c in cols:
        out.append(f"<th>{html.escape(str(c['name']))}</th>")
    out.append("</tr></thead><tbody>")
    for row in table["rows"]:
        out.append("<tr>")
        for c, v in zip(cols, row):
            text = html.escape(_fmt(v, c.get("fmt")))
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                out.append(f'<td class="num" data-v="{v!r}">{text}</td>')
            else:
                out.append(f"<td>{text}</td>")
        out.append("</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


def _cv_html(method: str, cv: dict) -> str:
    cost = cv.get("cost")
    if not cost:
        return ""
    choice = cv.get("choice")
    rows = []
    for i, r in enumerate(cost):
        cells = "".join(f'<td class="num">{_fmt(v, 4)}</td>' for v in r)
        cls = ' class="kept"' if i == choice else ""
        rows.append(f"<tr{cls}><th>solution of rep {i + 1}</th>{cells}</tr>")
    head = "".join(f"<th>on rep {j + 1}</th>" for j in range(len(cost[0])))
    return (f'<table class="cv"><caption>{html.escape(method)}: cross-validation cost '
            f'({html.escape(str(cv.get("function", method)))}); kept: rep '
            f'{(choice or 0) + 1}</caption><thead><tr><th></th>{head}</tr></thead><tbody>'
            + "".join(rows) + "</tbody></table>")


# --------------------------------------------------------------------------------------- page


def _verdict_badge(v: dict) -> str:
    verdict = str(v.get("verdict", "none"))
    return (f'<span class="verdict verdict-{html.escape(verdict)}">'
            f"{html.escape(verdict.upper() if verdict != 'ok' else verdict)}</span>")


def _verdicts_html(verdicts: dict) -> str:
    """Every approach's verdict and its reasons (a list; nothing for an ``ok``)."""
    items = []
    for method, v in verdicts.items():
        reasons = "".join(
            f'<li class="reason-{html.escape(r["severity"])}"><code>{html.escape(r["code"])}'
            f"</code> ({html.escape(r['severity'])}): {html.escape(r['message'])}"
            + (f'<br><span class="advice"><i>What to do:</i> {html.escape(r["advice"])}</span>'
               if r.get("advice") else "") + "</li>"
            for r in v.get("reasons", []))
        items.append(f'<li data-method="{html.escape(method)}"><b>{html.escape(method)}</b>: '
                     f"{_verdict_badge(v)}" + (f"<ul>{reasons}</ul>" if reasons else "")
                     + "</li>")
    return f'<ul class="verdicts">{"".join(items)}</ul>'


def _verdict_section(data: dict) -> str:
    """The first section of a report: the verdict of each hand's primary approach with its
    reasons and advice (a study: the hands whose verdict is not ``ok``, and the counts)."""
    hands = data.get("hands", [])
    out = ['<section id="verdict"><h2>Verdict</h2>']
    if data["kind"] == "hand" and hands:
        hand = hands[0]
        out.append(_verdicts_html({hand["primary"]: hand.get("verdicts", {}).get(
            hand["primary"], {})}))
    else:
        doubted = [h for h in hands
                   if h.get("verdicts", {}).get(h["primary"], {}).get("verdict") != "ok"]
        out.append(f'<p class="note">{len(hands) - len(doubted)} of {len(hands)} hands get '
                   f"<b>ok</b> with their primary approach"
                   + ("; the others, with their reasons and what to do:" if doubted else ".")
                   + "</p>")
        for h in doubted:
            out.append(f"<h4>{html.escape(h['label'])}</h4>"
                       + _verdicts_html({h["primary"]: h["verdicts"][h["primary"]]}))
    out.append("</section>")
    return "".join(out)


def _verdict_counts_html(counts: dict, note: str) -> str:
    cells = "".join(
        f"<tr><th>{html.escape(m)}</th><td class=\"num\">{c.get('ok', 0)}</td>"
        f"<td class=\"num\">{c.get('warning', 0)}</td>"
        f"<td class=\"num\">{c.get('unreliable', 0)}</td></tr>" for m, c in counts.items())
    return ('<table class="plain verdict-counts"><caption>Verdicts: hands per approach'
            "</caption><thead><tr><th>approach</th><th>ok</th><th>warning</th>"
            f"<th>unreliable</th></tr></thead><tbody>{cells}</tbody></table>"
            f'<p class="note">{html.escape(note)}</p>')


def _card(i: int, hand: dict, *, open_: bool) -> str:
    s = hand["summary"]
    rom = s.get("rom_deg") or {}
    line = (f"d {_fmt(s.get('d_mm'), 2)} mm, skew "
            f"{_fmt(s.get('skew_deg'), 1)}°, RoM FE {_fmt(rom.get('fe'), 0)}° / AA "
            f"{_fmt(rom.get('aa'), 0)}° / PS {_fmt(rom.get('ps'), 0)}°, rms "
            f"{_fmt(s.get('rms_mm'), 2)} mm")
    notes = "".join(f'<p class="note">{html.escape(n)}</p>' for n in hand["notes"])
    verdicts = hand.get("verdicts", {})
    mirrored = " (mirrored into the right-hand frame)" if hand.get("mirrored") else ""
    has_reps = bool(hand["reps"])
    reps = ", ".join(f"{html.escape(r['name'])}: {r['usable']} of {r['n']} samples usable"
                     for r in hand["reps"])
    plots = ""
    if has_reps:
        plots = (
            '<div class="grid2">'
            f'<div class="plot wide" data-plot="angles" data-hand="{i}"></div>'
            f'<div class="plot" data-plot="envelope" data-hand="{i}"></div>'
            f'<div class="plot" data-plot="psby" data-hand="{i}"></div>'
            f'<div class="plot" data-plot="radial" data-hand="{i}"></div>'
            f'<div class="plot" data-plot="palmar" data-hand="{i}"></div>'
            "</div>")
    restarts = any(any(len(c) for c in v) for v in hand["restarts"].values())
    diag_plot = (f'<div class="plot wide" data-plot="restarts" data-hand="{i}"></div>'
                 if restarts else "")
    cvs = "".join(_cv_html(m, cv) for m, cv in hand["cv"].items())
    agreement = (table_html(hand["agreement"], css="plain",
                            caption="The two repetitions fitted alone")
                 if hand["agreement"]["rows"] else
                 '<p class="note">One repetition: no agreement to show.</p>')
    return (
        f'<details class="card" id="hand-{html.escape(hand["key"])}" data-hand="{i}"'
        + (" open" if open_ else "") + ">"
        f"<summary><b>{html.escape(hand['label'])}</b>{mirrored} — "
        f"{html.escape(hand['primary'])} " + _verdict_badge(verdicts.get(hand["primary"], {}))
        + f": {html.escape(line)}</summary>"
        f'<p class="meta">{reps}</p>{notes}'
        + "<h4>Verdict</h4>" + _verdicts_html(verdicts)
        + "<h4>Model</h4>"
        + table_html(hand["numbers"], css="plain",
                     caption="Axes: FE in the hand TCS, AA in the thumb TCS; d > 0: AA axis "
                             "distal to the FE axis")
        + "<h4>Repetitions</h4>" + agreement
        + (f"<h4>Angles and marker paths ({html.escape(hand['primary'])})</h4>" + plots
           if has_reps else "")
        + "<h4>Fitting diagnostics</h4>"
        + table_html(hand["diagnostics"], css="plain")
        + diag_plot + f'<div class="cvs">{cvs}</div>'
        + "</details>")


_DIST_HELP = ("Each point is a hand; boxes show the quartiles. The dashed line is the value "
              "published by Chang &amp; Pollard (2008) for 48 hands (anatomy cost); "
              "<i>truth</i> is the phantom's true model, when the study is of a phantom.")


def render_page(data: dict, *, plotly_src: str = PLOTLY_JS) -> str:
    """The HTML page for gathered report data (:func:`cmcfit.report.data.study_data`)."""
    title = html.escape(data["title"])
    meta = data["meta"]
    tables = {t["id"]: t for t in data["tables"]}
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        GENERATOR_META,
        f"<title>{title}</title>",
        f"<style>{_asset('report.css')}</style>",
        # error hooks first, so that a failure to load plotly.js is recorded too
        f"<script>{_asset('errors.js')}</script>",
        f'<script src="{html.escape(plotly_src)}"></script>',
        "</head><body>",
        f"<header><h1>{title}</h1>",
    ]
    facts = []
    if data["kind"] == "study":
        facts.append(f"Output: <code>{html.escape(meta['outdir'])}</code>")
        facts.append(f"manifest <code>{html.escape(meta['manifest'])}</code>")
        facts.append(f"search {html.escape(str(meta.get('search')))}, seed "
                     f"{html.escape(str(meta.get('seed')))}")
    else:
        facts.append("Trials: " + ", ".join(f"<code>{html.escape(t)}</code>"
                                            for t in meta["trials"]))
    facts.append(f"cmcfit {html.escape(meta['version'])}, written "
                 f"{time.strftime('%Y-%m-%d %H:%M')}")
    parts.append(f'<p class="meta">{"; ".join(facts)}</p>')
    nav = [("verdict", "Verdict"), ("summary", "Summary"), ("axes", "3-D axes")]
    if data["kind"] == "study":
        nav += [("distributions", "Distributions"), ("tables", "Tables II–IV"),
                ("repeatability", "Repeatability"), ("hands", "Hands")]
    else:
        nav += [("hands", "The hand")]
    parts.append("<nav>" + " · ".join(f'<a href="#{k}">{v}</a>' for k, v in nav) + "</nav>")
    parts.append("</header><main>")

    parts.append(_verdict_section(data))  # first, above any table or plot
    parts.append('<section id="summary"><h2>Summary</h2>')
    if "summary" in tables:
        t = tables["summary"]
        parts.append(table_html(t, caption=t["title"]))
        parts.append('<p class="note">fe_distal_share: share of hands whose FE axis is distal '
                     "to the AA axis (d &lt; 0). Published (Chang &amp; Pollard 2008, 48 hands, "
                     "anatomy cost): d 4.6 ± 1.2 mm, skew 87 ± 17°, rms "
                     f"{PUBLISHED_RMS_MM['anatomy']:.1f} mm; FE distal in 0 "
                     "% of hands (10 %, 35 %, 67 % with constant, recon3, recon2).</p>")
    if data.get("verdict_counts"):
        parts.append(_verdict_counts_html(data["verdict_counts"], data.get("verdict_note", "")))
    if "truth" in tables:
        parts.append(table_html(tables["truth"], caption=tables["truth"]["title"]))
    if data["kind"] == "hand":
        parts.append(table_html(data["hands"][0]["numbers"], css="plain",
                                caption="The fitted model"))
        if "uncertainty" in tables:  # cmcfit fit --bootstrap (cmcfit.uncertainty)
            parts.append(table_html(tables["uncertainty"], css="plain",
                                    caption=tables["uncertainty"]["title"]))
    parts.append("</section>")

    parts.append('<section id="axes"><h2>Axes on the hand</h2>'
                 '<p class="note">Hand TCS (x distal along the 3rd metacarpal, y radial, z '
                 "dorsal; mm). Solid: FE axis; dashed: AA axis, shown at the reference pose "
                 "(θ1 = θ3 = 0, θ2 = skew). Cones: the mean deviation of the hands from the "
                 "mean axis (for one hand: its calibrated 95 % cones, docs/validation.md, widened "
                 "by the bootstrap when one was run). Markers: H1–H3 and T1–T3 at the "
                 "reference pose. Click the legend "
                 "to show or hide"
                 + ("; pick a hand to see its own axes, markers and T2 path."
                    if data["kind"] == "study" else ".") + "</p>")
    if data["kind"] == "study":
        opts = "".join(f'<option value="{i}">{html.escape(h["label"])}</option>'
                       for i, h in enumerate(data["hands"]))
        parts.append('<label>Hand: <select id="hand-select"><option value="">none</option>'
                     f"{opts}</select></label>")
    parts.append('<div class="plot view3d" id="view3d" data-plot="view3d"></div></section>')

    if data["kind"] == "study":
        parts.append('<section id="distributions"><h2>Distributions per approach</h2>'
                     f'<p class="note">{_DIST_HELP}</p><div class="grid3">')
        for key, *_ in rdata.DISTRIBUTIONS:
            parts.append(f'<div class="plot" data-plot="dist" data-key="{key}"></div>')
        parts.append("</div></section>")
        parts.append('<section id="tables"><h2>Tables II–IV</h2>')
        for key in ("table2_axes", "table3_rom", "table4_repeatability"):
            if key in tables:
                parts.append(table_html(tables[key], caption=tables[key]["title"]))
        parts.append('<p class="note">Table II: spherical means of the axis directions (FE in '
                     "the hand TCS, AA in the thumb TCS, left hands mirrored), their angle to "
                     "the constant (Cooney 1981) axes and the deviations of the hands from the "
                     "mean. Table IV: share of hands whose two repetitions agree within each "
                     "threshold.</p></section>")
        parts.append('<section id="repeatability"><h2>Repeatability</h2><div class="grid4">')
        for key, *_ in rdata.REPEATABILITY:
            parts.append(f'<div class="plot" data-plot="repeat" data-key="{key}"></div>')
        parts.append("</div></section>")
        parts.append('<section id="hands"><h2>Hands</h2>')
        if "hands" in tables:
            parts.append(f'<details><summary>{html.escape(tables["hands"]["title"])} '
                         "(table)</summary>" + table_html(tables["hands"]) + "</details>")
        parts.append('<p class="note">One card per hand; its plots are drawn when it is '
                     'opened. <button type="button" id="open-all">Open all cards</button></p>')
    else:
        parts.append('<section id="hands"><h2>The hand</h2>')
    for i, hand in enumerate(data["hands"]):
        parts.append(_card(i, hand, open_=(i == 0)))
    parts.append("</section></main>")
    parts.append('<footer><p class="meta">cmcfit — Chang &amp; Pollard, IEEE TBME 55(7), 2008. '
                 "Units: mm and degrees. This page works offline; plotly.js is in "
                 f"<code>{html.escape(plotly_src)}</code> beside it.</p></footer>")
    parts.append('<div id="cmcfit-status" hidden></div>')
    parts.append(f'<script type="application/json" id="cmcfit-data">{rdata.to_json(data)}'
                 "</script>")
    parts.append(f"<script>{_asset('report.js')}</script>")
    parts.append("</body></html>")
    return "\n".join(parts)


def _check_targets(page: Path, figures: str | None) -> None:
    """Refuse a read-only page or plotly.js, and a file where the figures folder goes (before
    any work is done)."""
    folder = page.parent
    for target in (page, folder / PLOTLY_JS):
        try:
            read_only = target.is_file() and not target.stat().st_mode & 0o222
        except OSError:
            read_only = False
        if read_only:
            raise InputError(target, "is read-only: refusing to replace it")
    if figures is not None and (folder / figures).exists() and not (folder / figures).is_dir():
        raise InputError(folder / figures, "is a file: the report's figures go in a folder there")


def _write_page(data: dict, page: Path, figures: str | None, t0: float, *,
                figure_files: dict[str, bytes] | None = None) -> ReportFiles:
    """Write the page, plotly.js and the figures (folder ``figures`` beside the page) into a
    temporary folder beside the page, then move them into place: an error or Ctrl-C on the
    way leaves no partial report (:func:`cmcfit.outputs.staged_folder`).

    ``figure_files`` are the figures already drawn (relative path → bytes); otherwise they are
    drawn here.
    """
    from cmcfit.outputs import move_into_place, staged_folder

    folder = page.parent
    _check_targets(page, figures)
    with staged_folder(page) as stage:
        js = write_plotly_js(stage)
        text = render_page(data).encode("utf-8")
        (stage / page.name).write_bytes(text)
        figs: list[Path] = []
        if figures is not None:
            from cmcfit.report import figures as rfigures

            if figure_files is None:
                figs = rfigures.write_figures(data, stage / figures)
            else:
                (stage / figures / "hands").mkdir(parents=True, exist_ok=True)
                figs = rfigures.write_files(figure_files, stage / figures)
        page_bytes = len(text)
        total = page_bytes + js.stat().st_size + sum(p.stat().st_size for p in figs)
        moves = [(figures, folder / figures)] if figures is not None else []
        move_into_place(stage, [*moves, (PLOTLY_JS, folder / PLOTLY_JS), (page.name, page)])
    figs = [folder / p.relative_to(stage) for p in figs]
    files = ReportFiles(page=page, plotly_js=folder / PLOTLY_JS, figures=figs,
                        page_bytes=page_bytes, total_bytes=total,
                        elapsed_s=time.perf_counter() - t0)
    log.info("report %s: %.1f MB page, %.1f MB with plotly.js and %d figures, %.1f s", page,
             page_bytes / 1e6, total / 1e6, len(figs), files.elapsed_s)
    return files


def _cohort_figure(part: dict, name: str) -> dict[str, bytes]:
    from cmcfit.report.figures import figure_files

    return figure_files(part, name)


def _hand_figures(hand: dict) -> dict[str, bytes]:
    from cmcfit.report.figures import hand_figure_files

    return hand_figure_files(hand)


def _gather_study(inputs: rdata.StudyInputs, *, figures: bool, executor: Any,
                  on_progress: Callable[[int, int], None] | None = None,
                  ) -> tuple[dict, dict[str, bytes]]:
    """The page data of a study and its figures (relative path → bytes, in a fixed order:
    the cohort's figures, then each hand's), the per-hand work on ``executor`` (None: here);
    ``on_progress(n_done, n_hands)`` as each hand is done (its data, and its figures if drawn).

    Jobs, in this order: the distributions and repeatability figures (from the models alone);
    each hand's page data (its trials read, its angles and marker paths); as each hand's data
    come back, the hand's figures. The 3-D axes figure needs every hand's markers: it is drawn
    here while the workers draw the hands' figures. The results are taken in a fixed order, so
    the data and the bytes are the same whatever ran them.
    """
    from cmcfit.executors import InlineExecutor
    from cmcfit.report.figures import cohort_part

    ex = executor if executor is not None else InlineExecutor()
    cohort = rdata.cohort_data(inputs)
    futures: list = []
    try:
        boxes = [ex.submit(_cohort_figure, part, name)
                 for name in ("distributions", "repeatability")
                 if figures and (part := cohort_part(cohort, name)) is not None]
        futures += boxes
        gathered = [ex.submit(rdata.hand_job_data, job) for job in inputs.jobs]
        futures += gathered
        hands, drawn = [], []
        n = len(gathered)
        for f in gathered:
            hands.append(f.result())
            if figures:
                drawn.append(ex.submit(_hand_figures, hands[-1]))
                futures.append(drawn[-1])
            elif on_progress is not None:
                on_progress(len(hands), n)
        data = rdata.assemble_study_data(inputs, hands, cohort)
        files: dict[str, bytes] = {}
        if figures:
            axes = cohort_part(data, "axes_3d")
            if axes is not None:
                files.update(_cohort_figure(axes, "axes_3d"))
            for f in boxes:
                files.update(f.result())
            for i, f in enumerate(drawn):
                files.update(f.result())
                if on_progress is not None:
                    on_progress(i + 1, n)
    except BaseException:
        for f in futures:
            f.cancel()
        raise
    return data, files


def write_study_report(
    outdir: str | os.PathLike,
    *,
    output: str | os.PathLike | None = None,
    figures: bool = True,
    max_points: int = rdata.MAX_POINTS_PER_REP,
    workers: int | None = None,
    executor: Any = None,
    on_progress: Callable[[int, int], None] | None = None,
) -> ReportFiles:
    """Write the report of a study output folder.

    Parameters
    ----------
    outdir : path-like
        The output of ``cmcfit study`` (``study.json``, ``models/``, the tables).
    output : path-like, optional
        The page (default ``outdir/report.html``); ``plotly.min.js`` is written beside it.
    figures : bool
        Also write the static figures to ``figures/`` beside the page (PNG and SVG).
    max_points : int
        Most points per repetition of a time series on the page.
    workers : int, optional
        Processes gathering the hands and drawing the figures (default: all cores; 1: all in
        this process). Ignored with ``executor``.
    executor : concurrent.futures.Executor, optional
        An open executor to run the per-hand work on (the study's,
        :func:`cmcfit.executors.open_executor`); left open.
    on_progress : callable, optional
        Called as ``on_progress(n_done, n_hands)`` as each hand's data and figures are done
        (the CLI's progress bar).

    Returns
    -------
    ReportFiles
        The same files with the same bytes whatever ``workers`` or ``executor`` (but for the
        time the page was written).

    Raises
    ------
    InputError
        If ``outdir`` is not a study output, or holds no model.
    """
    from cmcfit.executors import pool_or_inline

    t0 = time.perf_counter()
    out = Path(outdir)
    if not out.is_dir():
        raise InputError(out, "no such folder (expected the output folder of `cmcfit study`)")
    page = Path(output) if output is not None else out / "report.html"
    inputs = rdata.study_inputs(out, max_points=max_points)
    _check_targets(page, "figures" if figures else None)
    with pool_or_inline(executor, workers, len(inputs.jobs)) as ex:
        data, files = _gather_study(inputs, figures=figures, executor=ex,
                                    on_progress=on_progress)
    return _write_page(data, page, "figures" if figures else None, t0,
                       figure_files=files if figures else None)


def write_hand_report(
    result: Any,
    trials: Sequence[Trial | str | os.PathLike],
    path: str | os.PathLike,
    *,
    marker_map: MarkerMap | None = None,
    side: str | None = None,
    figures: bool = True,
) -> ReportFiles:
    """Write the report of one fitted hand.

    Parameters
    ----------
    result : FitResult or dict
        The fit (or its model-file dictionary).
    trials : sequence of Trial or path
        The repetitions it was fitted from.
    path : path-like
        The page to write; ``plotly.min.js`` goes beside it, the figures (if ``figures``) to
        ``<stem>_figures/``.
    marker_map : MarkerMap, optional
        The labels of the six markers (default: H1..T3).
    side : {"right", "left"}, optional
    figures : bool

    Returns
    -------
    ReportFiles
    """
    t0 = time.perf_counter()
    page = Path(path)
    data = rdata.single_hand_data(result, list(trials), marker_map or MarkerMap.default(),
                                  side=side)
    return _write_page(data, page, f"{page.stem}_figures" if figures else None, t0)
