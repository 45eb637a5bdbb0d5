"""Static figures for papers (matplotlib, Agg backend): the plots of the page, as PNG and SVG.

matplotlib is imported only when a figure is drawn, with the non-interactive Agg backend, so
importing cmcfit (or cmcfit.report) never imports a plotting library. The figures are drawn
from the same gathered data as the page (:mod:`cmcfit.report.data`).

Figures (``<name>.png`` and ``<name>.svg``; the PNGs of the cohort at 150 dpi, those of each
hand at 110 dpi):

* ``axes_3d`` — one row per approach: its mean FE and AA axes with their deviation cones (half
  angle = the hands' mean deviation), the constant axes in grey, and the hand and thumb markers
  at the reference pose; hand TCS, mm; a perspective view, the radial view (x–z) and the palmar
  view (x–y). For one hand: its own axes.
* ``distributions`` — per approach (and the phantom's truth): FE, AA, PS range of motion, the
  separation d, the skew and the reconstruction rms, one point per hand, with the published value.
* ``repeatability`` — per approach: the angle between the two repetitions' FE axes and AA axes,
  and the differences of d and of the skew.
* ``hands/<subject>_<side>_motion`` — θ1, θ2, θ3 over time, the θ1–θ3 plane coloured by θ2 with
  its convex hull, and θ2 under each approach.
* ``hands/<subject>_<side>_paths`` — the T2 marker path of the calibration movement in the hand
  TCS, radial and palmar views (the paper's Fig. 2).
* ``hands/<subject>_<side>_diagnostics`` — cost of each restart of the search per approach and
  repetition, and the cross-validation matrices.

Each figure is drawn by a job that returns its files as bytes (:func:`figure_files`: the
cohort's figures one job each, a hand's three in one job, :func:`hand_figure_files`), so that
the jobs can run on any worker — a process pool, a cluster — and the caller writes what they
return; the bytes depend on the data alone (no date in the SVG, fixed SVG ids), whichever
process drew them.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from cmcfit.io import atomic_write_bytes
from cmcfit.names import BASELINE_METHOD
from cmcfit.report.data import AXIS_HALF_LENGTH_MM, DISTRIBUTIONS, METHOD_COLORS, REPEATABILITY

__all__ = ["COHORT_FIGURES", "figure_files", "hand_figure_files", "write_figures"]

log = logging.getLogger(__name__)

_ANGLES = (("fe", "θ1 FE (deg)", "#1f77b4"), ("ps", "θ2 PS (deg)", "#9467bd"),
           ("aa", "θ3 AA (deg)", "#d62728"))
_REP_COLORS = ("#1f77b4", "#ff7f0e")
#: Resolution of the per-hand PNGs (one set per hand: kept light; the SVGs are for print).
HAND_DPI = 110


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    # svg.hashsalt: the SVG's ids from the content, not from a random salt (same bytes in any
    # process)
    plt.rcParams.update({"font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9,
                         "svg.fonttype": "none", "figure.dpi": 100, "svg.hashsalt": "cmcfit"})
    return plt


def _save(fig: Any, stem: str, *, dpi: int = 150) -> dict[str, bytes]:
    """The PNG and SVG of a figure: ``{"<stem>.png": bytes, "<stem>.svg": bytes}`` (the SVG
    without a date, so that the same figure gives the same bytes)."""
    import io

    out = {}
    from cmcfit.outputs import FIGURE_TAG

    # the creator tag marks the figure as cmcfit's (docs/outputs.md)
    for ext, kw in (("png", {"dpi": dpi, "metadata": {"Software": FIGURE_TAG}}),
                    ("svg", {"metadata": {"Date": None, "Creator": FIGURE_TAG}})):
        buf = io.BytesIO()
        fig.savefig(buf, format=ext, bbox_inches="tight", **kw)
        out[f"{stem}.{ext}"] = buf.getvalue()
    return out


def _arr(values: list) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values], dtype=float)


def _time(rep: dict, key: str = "fe", dt: str = "dt") -> np.ndarray:
    return rep["t0"] + rep[dt] * np.arange(len(rep[key]))


def _color(method: str) -> str:
    return METHOD_COLORS.get(method, "#444444")


# -------------------------------------------------------------------------------------- 3-D


def _perp(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    h = np.array([1.0, 0, 0]) if abs(d[0]) < 0.9 else np.array([0, 1.0, 0])
    u = h - (h @ d) * d
    u /= np.linalg.norm(u)
    return u, np.cross(d, u)


def _cone_points(p: np.ndarray, d: np.ndarray, half_deg: float, sign: float) -> np.ndarray:
    """Apex and base circle of one half of a deviation cone, (33, 3), mm."""
    L = AXIS_HALF_LENGTH_MM
    u, v = _perp(d)
    phi = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    r = L * np.tan(np.deg2rad(half_deg))
    ring = p + sign * L * d + r * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
    return np.vstack([p, ring])


def _markers(ax: Any, co: dict, dims: tuple[int, ...]) -> None:
    for pts, labels, col in ((co["hand_markers"], ("H1", "H2", "H3"), "#333333"),
                             (co["thumb_markers"], ("T1", "T2", "T3"), "#8c564b")):
        if not pts:
            continue
        p = np.array(pts)
        loop = p[[0, 1, 2, 0]]
        ax.plot(*(loop[:, k] for k in dims), "-o", color=col, ms=3, lw=1.0)
        for q, lab in zip(p, labels):
            if len(dims) == 3:
                ax.text(q[0], q[1], q[2], lab, fontsize=7, color=col)
            else:
                ax.annotate(lab, (q[dims[0]], q[dims[1]]), fontsize=7, color=col,
                            xytext=(3, 3), textcoords="offset points")


def _axes_3d(plt: Any, data: dict, stem: str) -> dict[str, bytes]:
    from scipy.spatial import ConvexHull, QhullError

    co = data["cohort"]
    L = AXIS_HALF_LENGTH_MM
    methods = [m for m in data["methods"] if any(x["method"] == m for x in co["means"])]
    ref = [x for x in co["means"] if x["method"] == BASELINE_METHOD]
    fig = plt.figure(figsize=(12.5, 3.9 * len(methods) + 0.6))
    views = (("radial view (x–z)", (0, 2), "z dorsal (mm)"),
             ("palmar view (x–y)", (0, 1), "y radial (mm)"))
    for row, method in enumerate(methods):
        means = [x for x in co["means"] if x["method"] == method]
        others = ref if method != BASELINE_METHOD else []
        c = _color(method)
        ax3 = fig.add_subplot(len(methods), 3, 3 * row + 1, projection="3d")
        _markers(ax3, co, (0, 1, 2))
        axes2 = [fig.add_subplot(len(methods), 3, 3 * row + k) for k in (2, 3)]
        for ax, (_, dims, _) in zip(axes2, views):
            _markers(ax, co, dims)
        for m in others + means:
            mine = m["method"] == method
            col = c if mine else "#9a9a9a"
            p, d = np.array(m["point"]), np.array(m["dir"])
            d = d / np.linalg.norm(d)
            seg = np.array([p - L * d, p + L * d])
            ls = "-" if m["axis"] == "FE" else "--"
            lw = 2.2 if mine else 1.0
            label = f"{m['method']} {m['axis']}" + (
                f" (cone {m['half_angle_deg']:.1f}°)"
                if mine and data["kind"] == "study" and (m["half_angle_deg"] or 0) >= 0.05
                else "")
            ax3.plot(seg[:, 0], seg[:, 1], seg[:, 2], color=col, lw=lw, ls=ls, label=label)
            for ax, (_, dims, _) in zip(axes2, views):
                ax.plot(seg[:, dims[0]], seg[:, dims[1]], color=col, lw=lw, ls=ls)
            half = m["half_angle_deg"] or 0.0
            if not mine or half < 0.05:
                continue
            for sign in (1.0, -1.0):
                pts = _cone_points(p, d, half, sign)
                tri = [[0, 1 + i, 1 + (i + 1) % 32] for i in range(32)]
                ax3.plot_trisurf(pts[:, 0], pts[:, 1], pts[:, 2], triangles=tri, color=col,
                                 alpha=0.12, linewidth=0, shade=False, rasterized=True)
                for ax, (_, dims, _) in zip(axes2, views):
                    q = pts[:, dims]
                    try:
                        h = ConvexHull(q)
                    except QhullError:
                        continue
                    ax.fill(q[h.vertices, 0], q[h.vertices, 1], color=col, alpha=0.12, lw=0)
        ax3.set_xlabel("x distal (mm)")
        ax3.set_ylabel("y radial (mm)")
        ax3.set_zlabel("z dorsal (mm)")
        ax3.view_init(elev=22, azim=-120)
        ax3.set_title(f"{method}: perspective")
        ax3.set_aspect("equal")
        ax3.legend(fontsize=7, frameon=False, loc="upper left")
        for ax, (title, dims, ylabel) in zip(axes2, views):
            ax.set_xlabel("x distal (mm)")
            ax.set_ylabel(ylabel)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_title(f"{method}: {title}")
            ax.grid(color="#eeeeee", lw=0.6)
    what = ("Mean FE (solid) and AA (dashed) axes of each approach with cones of the hands' "
            "mean deviation; grey: constant axes" if data["kind"] == "study"
            else "FE (solid) and AA (dashed) axes")
    fig.suptitle(f"{what}\nhand TCS, mm; AA axis at the reference pose (θ1 = θ3 = 0, "
                 "θ2 = skew); markers at the reference pose")
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.5 / fig.get_figheight()))
    out = _save(fig, stem)
    plt.close(fig)
    return out


# ---------------------------------------------------------------------------- distributions


def _box_panels(plt: Any, block: dict, quantities: tuple, methods: list[str], stem: str,
                title: str, ncols: int, *, with_truth: bool) -> dict[str, bytes]:
    names = list(methods) + (["truth"] if with_truth and "truth" in block["series"] else [])
    nrows = -(-len(quantities) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.6 * ncols, 3.0 * nrows), squeeze=False)
    rng = np.random.default_rng(0)
    for ax, q in zip(axes.flat, quantities):
        key, label, unit = q[0], q[1], q[2]
        paper = q[3] if len(q) > 3 else None
        cols, pos, vals = [], [], []
        for j, m in enumerate(names):
            v = _arr(block["series"].get(m, {}).get(key, []))
            v = v[np.isfinite(v)]
            if v.size == 0:
                continue
            vals.append(v)
            pos.append(j)
            cols.append(_color(m))
        if vals:
            bp = ax.boxplot(vals, positions=pos, widths=0.55, showfliers=False,
                            patch_artist=True)
            for patch, c in zip(bp["boxes"], cols):
                patch.set_facecolor("none")
                patch.set_edgecolor(c)
            for v, p, c in zip(vals, pos, cols):
                ax.plot(p + rng.uniform(-0.15, 0.15, v.size), v, "o", ms=3, color=c, alpha=0.8)
        if paper is not None:
            ax.axhline(paper, color="#222222", lw=0.8, ls="--")
            ax.annotate(f"paper {paper:g} {unit}", (0.01, paper),
                        xycoords=("axes fraction", "data"), ha="left", va="bottom", fontsize=7)
        ax.set_xticks(pos)
        ax.set_xticklabels([names[j] for j in pos], rotation=20)
        ax.set_ylabel(f"{label} ({unit})")
        ax.set_title(label)
        ax.grid(axis="y", color="#e6e6e6", lw=0.6)
    for ax in list(axes.flat)[len(quantities):]:
        ax.set_visible(False)
    fig.suptitle(title)
    fig.tight_layout()
    out = _save(fig, stem)
    plt.close(fig)
    return out


# ------------------------------------------------------------------------------------ hands


def _hand_motion(plt: Any, hand: dict, stem: str) -> dict[str, bytes]:
    fig = plt.figure(figsize=(11, 7.5))
    gs = fig.add_gridspec(5, 2, height_ratios=[1, 1, 1, 0.55, 2.2], hspace=0.15)
    ax0 = None
    for k, (key, label, col) in enumerate(_ANGLES):
        ax = fig.add_subplot(gs[k, :], sharex=ax0)
        ax0 = ax0 or ax
        for rep in hand["reps"]:
            ax.plot(_time(rep, key), _arr(rep[key]), color=col, lw=0.8)
            for a, b in rep["clip"]:
                ax.axvspan(a, b, color="#e9ecef", lw=0)
            ax.axvline(rep["t0"], color="#888888", lw=0.6)
        ax.set_ylabel(label)
        if k < 2:
            ax.tick_params(labelbottom=False)
    ax.set_xlabel("time (s): repetition 1, then 2 (grey: static ends left out of the fit)")
    ax = fig.add_subplot(gs[4, 0])
    fe = np.concatenate([_arr(r["fe"]) for r in hand["reps"]])
    aa = np.concatenate([_arr(r["aa"]) for r in hand["reps"]])
    ps = np.concatenate([_arr(r["ps"]) for r in hand["reps"]])
    sc = ax.scatter(fe, aa, c=ps, s=3, cmap="viridis", rasterized=True)
    if hand["envelope"][0]:
        ax.plot(hand["envelope"][0], hand["envelope"][1], color="#222222", lw=1)
    fig.colorbar(sc, ax=ax, label="θ2 PS (deg)")
    ax.set_xlabel("θ1 FE (deg)")
    ax.set_ylabel("θ3 AA (deg)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("θ1–θ3 plane (range of motion), colour θ2")
    ax = fig.add_subplot(gs[4, 1])
    for m in hand["methods"]:
        for i, rep in enumerate(hand["reps"]):
            ax.plot(_time(rep, "fe", "dt_ps")[: len(rep["ps_by"][m])], _arr(rep["ps_by"][m]),
                    color=_color(m), lw=0.8, label=m if i == 0 else None)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("θ2 PS (deg)")
    ax.set_title("PS angle under each approach")
    ax.legend(fontsize=7, frameon=False)
    fig.suptitle(f"{hand['label']}: joint angles ({hand['primary']})", y=0.93)
    out = _save(fig, stem, dpi=HAND_DPI)
    plt.close(fig)
    return out


def _hand_paths(plt: Any, hand: dict, stem: str) -> dict[str, bytes]:
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.6))
    g = hand["geometry"]["hand_markers"]
    for ax, (j, ylab, title) in zip(axes, ((2, "z dorsal (mm)", "radial view (x–z)"),
                                            (1, "y radial (mm)", "palmar view (x–y)"))):
        for i, rep in enumerate(hand["reps"]):
            ax.plot(_arr(rep["t2"][0]), _arr(rep["t2"][j]), color=_REP_COLORS[i % 2], lw=0.6,
                    label=f"T2, repetition {i + 1}")
        if g:
            p = np.array(g)
            ax.plot(p[:, 0], p[:, j], "s", color="#333333", ms=4)
            for q, lab in zip(p, ("H1", "H2", "H3")):
                ax.annotate(lab, (q[0], q[j]), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
        ax.set_xlabel("x distal (mm)")
        ax.set_ylabel(ylab)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(title)
        ax.legend(fontsize=7, frameon=False, loc="best")
    fig.suptitle(f"{hand['label']}: T2 marker path of the calibration movement, hand TCS")
    fig.tight_layout()
    out = _save(fig, stem, dpi=HAND_DPI)
    plt.close(fig)
    return out


def _hand_diagnostics(plt: Any, hand: dict, stem: str) -> dict[str, bytes]:
    methods = [m for m in hand["methods"] if any(len(c) for c in hand["restarts"].get(m, []))]
    cvs = [m for m in hand["methods"] if hand["cv"].get(m, {}).get("cost")]
    n = max(len(methods), len(cvs), 1)
    fig, axes = plt.subplots(2, n, figsize=(3.2 * n, 5.4), squeeze=False)
    for k in range(n):
        ax = axes[0, k]
        if k < len(methods):
            m = methods[k]
            for i, costs in enumerate(hand["restarts"][m]):
                c = np.sort(_arr(costs))
                ax.plot(np.arange(1, c.size + 1), c, "o-", color=_REP_COLORS[i % 2], ms=3,
                        lw=0.8, label=f"repetition {i + 1}")
            ax.set_title(m)
            ax.set_xlabel("restart (by cost)")
            ax.set_ylabel("cost")
            ax.legend(fontsize=7, frameon=False)
        else:
            ax.set_visible(False)
        ax = axes[1, k]
        if k < len(cvs):
            m = cvs[k]
            cv = np.array(hand["cv"][m]["cost"], dtype=float)
            ax.imshow(cv, cmap="Blues")
            mid = (np.nanmin(cv) + np.nanmax(cv)) / 2
            for (i, j), v in np.ndenumerate(cv):
                ax.text(j, i, f"{v:.3g}", ha="center", va="center", fontsize=8,
                        color="white" if v > mid else "black",
                        fontweight="bold" if i == hand["cv"][m]["choice"] else "normal")
            ax.set_xticks(range(cv.shape[1]), [f"on rep {j + 1}" for j in range(cv.shape[1])])
            ax.set_yticks(range(cv.shape[0]), [f"sol. rep {i + 1}" for i in range(cv.shape[0])])
            ax.set_title(f"{m}: cross-validation (kept rep {hand['cv'][m]['choice'] + 1})")
        else:
            ax.set_visible(False)
    fig.suptitle(f"{hand['label']}: fitting diagnostics")
    fig.tight_layout()
    out = _save(fig, stem, dpi=HAND_DPI)
    plt.close(fig)
    return out


def hand_figure_files(hand: dict) -> dict[str, bytes]:
    """The figures of one hand (its motion, marker paths and diagnostics): path relative to
    the figures folder (``hands/<key>_motion.png``, ...) → bytes.

    Parameters
    ----------
    hand : dict
        One hand of gathered report data (:func:`cmcfit.report.data.hand_data`).
    """
    plt = _plt()
    stem = f"hands/{hand['key']}"
    out = {}
    if hand["reps"]:
        out.update(_hand_motion(plt, hand, f"{stem}_motion"))
        out.update(_hand_paths(plt, hand, f"{stem}_paths"))
    out.update(_hand_diagnostics(plt, hand, f"{stem}_diagnostics"))
    return out


#: The cohort's figures (one job each), in the order they are written.
COHORT_FIGURES = ("axes_3d", "distributions", "repeatability")


def cohort_part(data: dict, name: str) -> dict | None:
    """What the cohort figure ``name`` is drawn from (the part of the report data it needs,
    to send to a worker), or None when the data have nothing to draw for it."""
    if name == "axes_3d":
        return {"kind": data["kind"], "methods": data["methods"], "cohort": data["cohort"]}
    if not data.get(name):
        return None
    return {"kind": data["kind"], "methods": data["methods"], name: data[name]}


def figure_files(part: dict, name: str) -> dict[str, bytes]:
    """One cohort figure (``name`` in :data:`COHORT_FIGURES`) drawn from ``part``
    (:func:`cohort_part`): file name → bytes."""
    plt = _plt()
    if name == "axes_3d":
        return _axes_3d(plt, part, "axes_3d")
    if name == "distributions":
        return _box_panels(plt, part["distributions"], DISTRIBUTIONS, part["methods"],
                           "distributions", "Distributions per approach (one point per hand; "
                           "dashed: Chang & Pollard 2008)", 3, with_truth=True)
    if name == "repeatability":
        return _box_panels(plt, part["repeatability"], REPEATABILITY, part["methods"],
                           "repeatability", "Repeatability: repetition 1 against repetition 2, "
                           "per hand", 4, with_truth=False)
    raise ValueError(f"Expected `name` in {COHORT_FIGURES}, got {name!r}")


def _figure_job(job: tuple[str, Any]) -> dict[str, bytes]:
    kind, arg = job
    return hand_figure_files(arg) if kind == "hand" else figure_files(*arg)


def figure_jobs(data: dict) -> list[tuple[str, Any]]:
    """Every figure job of gathered report data: the cohort's, then one per hand."""
    jobs: list[tuple[str, Any]] = []
    for name in COHORT_FIGURES:
        part = cohort_part(data, name)
        if part is not None:
            jobs.append(("cohort", (part, name)))
    return jobs + [("hand", h) for h in data["hands"]]


def write_files(files: dict[str, bytes], folder: Path) -> list[Path]:
    """Write figure files (relative path → bytes) into ``folder``, in the given order."""
    out = []
    for rel, content in files.items():
        path = folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, content)
        out.append(path)
    return out


def write_figures(data: dict, folder: str | Path, *, workers: int | None = 1,
                  executor: Any = None) -> list[Path]:
    """Write the static figures of gathered report data.

    Parameters
    ----------
    data : dict
        From :func:`cmcfit.report.data.study_data` or ``single_hand_data``.
    folder : path-like
        Created if needed; per-hand figures go to ``folder/hands/``.
    workers : int, optional
        Processes drawing the figures (1: here; None: all cores). Ignored with ``executor``.
    executor : concurrent.futures.Executor, optional
        Where to draw them (e.g. the pool of a study).

    Returns
    -------
    list of Path
        The PNG and SVG files written, the cohort's first, then each hand's; the same files
        with the same bytes whatever the workers.
    """
    from cmcfit.executors import map_jobs

    folder = Path(folder)
    (folder / "hands").mkdir(parents=True, exist_ok=True)
    jobs = figure_jobs(data)
    out = []
    for files in map_jobs(_figure_job, jobs, executor=executor,
                          workers=min(workers or os.cpu_count() or 1, len(jobs))):
        out += write_files(files, folder)
    log.info("figures: %d files in %s", len(out), folder)
    return out
