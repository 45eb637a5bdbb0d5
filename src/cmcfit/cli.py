"""Command-line interface: parse, call the library, write. Nothing else lives here.

User errors (bad files, bad options, data that cannot be fitted) end with a one-line message on
stderr and exit code 2; no output file is left behind. Log warnings (a unit assumed, a file read
as Windows-1252, a small range of motion) are printed to stderr when the command succeeds and
dropped when it fails, so that a failure is one line; ``-v`` shows them (and info) at once.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path

import click
import numpy as np

from cmcfit.errors import CmcfitError

log = logging.getLogger("cmcfit")
_FORMAT = "%(levelname)s %(name)s: %(message)s"


class _DeferredHandler(logging.Handler):
    """Holds log records until the command ends: shown if it succeeds, dropped if it fails with
    a user error (whose one-line message says what matters)."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)

    def finish(self, show: bool) -> None:
        records, self.records = self.records, []
        if show and records:
            target = logging.StreamHandler(sys.stderr)
            target.setFormatter(logging.Formatter(_FORMAT))
            for record in records:
                target.handle(record)


_deferred = _DeferredHandler()


def _vector(text: str | None, name: str) -> np.ndarray | None:
    if text is None:
        return None
    try:
        v = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise click.BadParameter(f"expected three numbers x,y,z, got {text!r}",
                                 param_hint=name) from None
    if v.shape != (3,) or not np.all(np.isfinite(v)) or not np.linalg.norm(v) > 0:
        raise click.BadParameter(f"expected a non-zero direction x,y,z, got {text!r}",
                                 param_hint=name)
    return v


def _map_spec(text: str | None) -> str | Path | None:
    if text is None:
        return None
    if text.strip().lower().startswith("preset:"):
        return text
    if "=" not in text:
        return Path(text)
    return text


_MAP_HELP = ("File labels of H1, H2, H3, T1, T2, T3 (LABEL#k picks the k-th of a repeated "
             "label), a built-in preset (preset:default, preset:vicon-right, preset:vicon-left) "
             "or a TOML marker-protocol file.")


def _fmt_vec(v: np.ndarray) -> str:
    return "[" + ", ".join(f"{x:+.4f}" for x in v) + "]"


def summary_lines(result, *, label: str = "") -> list[str]:
    """Human summary of a fit (for the terminal)."""
    m = result.model
    rom = result.rom_deg
    c = result.evaluation.terms
    where = "distal to" if m.d_mm >= 0 else "proximal to"
    reps = result.repetitions
    opt = result.optimizer
    agree = ", ".join(f"{r['restarts_agreeing']}/{len(r['restarts'])}" for r in reps)
    basins = ", ".join(str(b) for b in opt["basins_within_1pct"])
    lines = [
        (f"{label}{m.side} hand{' (mirrored)' if m.mirrored else ''}: {result.n_samples} "
         f"samples from {len(reps)} repetition(s), {result.n_dropped} dropped for missing "
         "markers"),
        f"  FE axis (hand TCS):  {_fmt_vec(m.fe_axis)}",
        f"  AA axis (thumb TCS): {_fmt_vec(m.aa_axis)}",
        f"  d = {m.d_mm:.2f} mm (AA axis {where} the FE axis), skew = {result.skew_deg:.1f} deg",
        f"  RoM: FE {rom['fe']:.1f} deg, AA {rom['aa']:.1f} deg, PS {rom['ps']:.1f} deg",
        (f"  rms = {result.rms_mm:.3f} mm; cost = {c['total']:.4f} (ps {c['ps']:.4f}, "
         f"rom {c['rom']:.4f}, d {c['d']:.4f})"),
        f"  search: {opt['search']}, {opt['evaluations']} evaluations; best reached by {agree} "
        f"runs; distinct basins within 1 %: {basins}"
        + (f"; cross-validation kept repetition {result.cross_validation['choice'] + 1}"
           if len(reps) == 2 else ""),
        f"  time: {result.elapsed_s:.1f} s",
    ]
    from cmcfit.fitting.conditioning import describe  # light: numpy and cmcfit.fitting.motion only

    notes: list[str] = []
    for i, rep in enumerate(reps):
        cond = rep.get("conditioning")
        if not cond:
            continue
        lines.append(f"  conditioning, repetition {i + 1}: {describe(cond)}")
        notes.extend(f"  warning: repetition {i + 1}: {w}" for w in cond.get("warnings", ()))
    return lines + notes


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="cmcfit")
@click.option("-v", "--verbose", count=True, help="More log output (-vv for debug).")
def cli(verbose: int) -> None:
    """Subject-specific thumb CMC joint models from surface-marker motion capture."""
    if verbose:
        logging.basicConfig(level=logging.WARNING - 10 * min(verbose, 2), format=_FORMAT)
    else:
        root = logging.getLogger()
        if _deferred not in root.handlers:
            root.addHandler(_deferred)
        root.setLevel(logging.WARNING)


@cli.command()
@click.argument("trials", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--side", type=click.Choice(["right", "left"]), default=None,
              help="Hand side (default: the protocol file's, else right). Left hands are "
                   "mirrored into the right-hand frame.")
@click.option("--map", "map_", metavar="H1=LABEL,...|preset:NAME|PROTOCOL.toml", default=None,
              help=_MAP_HELP)
@click.option("-o", "--output", type=click.Path(path_type=Path), default=None,
              help="Model file to write (JSON).")
@click.option("--method", type=click.Choice(["anatomy", "constant", "recon3", "recon2"]),
              default="anatomy", show_default=True,
              help="anatomy: the anatomy-based cost; constant: fixed in vitro axes (Cooney 1981, "
                   "or --constant-fe/--constant-aa); recon3/recon2: minimise the marker "
                   "reconstruction RMS of the 3-DOF / 2-DOF model.")
@click.option("--constant-fe", metavar="X,Y,Z", default=None,
              help="FE axis (hand TCS) of --method constant.")
@click.option("--constant-aa", metavar="X,Y,Z", default=None,
              help="AA axis (thumb TCS) of --method constant.")
@click.option("--search", type=click.Choice(["global", "paper"]), default="global",
              show_default=True,
              help="global: cover all axis pairs, then polish the best cells (reliable); "
                   "paper: random Nelder-Mead restarts as published.")
@click.option("--restarts", type=click.IntRange(min=1), default=10, show_default=True,
              help="Restarts of the paper search.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--sigma-ps-deg", type=float, default=5.0, show_default=True,
              help="σ2 of the anatomy cost, degrees.")
@click.option("--mu-d-mm", type=float, default=5.0, show_default=True,
              help="µd of the anatomy cost, mm.")
@click.option("--sigma-d-mm", type=float, default=5.0, show_default=True,
              help="σd of the anatomy cost, mm.")
@click.option("--fe-reference", metavar="X,Y,Z", default=None,
              help="Reference FE direction in the hand TCS (search hemisphere and sign).")
@click.option("--aa-reference", metavar="X,Y,Z", default=None,
              help="Reference AA direction in the thumb TCS (search hemisphere and sign).")
@click.option("--clip-static/--no-clip-static", default=True, show_default=True,
              help="Clip static segments at the start and the end of each repetition.")
@click.option("--static-speed-mm-s", type=float, default=20.0, show_default=True,
              help="Thumb-marker speed in the hand frame under which a sample is static, mm/s.")
@click.option("--static-min-s", type=float, default=0.5, show_default=True,
              help="Shortest static segment that is clipped, s.")
@click.option("--report", "report_path", type=click.Path(path_type=Path), default=None,
              metavar="PAGE.html",
              help="Also write an HTML report of the hand (plotly.min.js beside it, works "
                   "offline) and its figures (PNG, SVG) in PAGE_figures/.")
@click.option("--report-figures/--no-report-figures", default=True, show_default=True,
              help="With --report: also write the static figures.")
def fit(trials, side, map_, output, method, constant_fe, constant_aa, search, restarts, seed, sigma_ps_deg, mu_d_mm, sigma_d_mm,
        fe_reference, aa_reference, clip_static, static_speed_mm_s, static_min_s, report_path,
        report_figures) -> None:
    """Fit the CMC joint model of one hand from one or two calibration repetitions."""
    from cmcfit.api import fit_hand as fit_api
    from cmcfit.api import save_model
    from cmcfit.fitting.conditioning import ConditioningOptions
    from cmcfit.fitting.costs import Weights
    from cmcfit.presets import COONEY, AxisReference, reference_from

    if len(trials) > 2:
        raise click.UsageError(f"expected one or two repetitions, got {len(trials)}")
    try:
        weights = Weights(sigma_ps_deg=sigma_ps_deg, mu_d_mm=mu_d_mm, sigma_d_mm=sigma_d_mm)
        conditioning = ConditioningOptions(clip_static=clip_static,
                                           static_speed_mm_s=static_speed_mm_s,
                                           static_min_s=static_min_s)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None
    fe = _vector(fe_reference, "--fe-reference")
    aa = _vector(aa_reference, "--aa-reference")
    reference = None if fe is None and aa is None else reference_from(fe, aa)
    cfe = _vector(constant_fe, "--constant-fe")
    caa = _vector(constant_aa, "--constant-aa")
    constant = None
    if cfe is not None or caa is not None:
        if method != "constant":
            raise click.UsageError("--constant-fe/--constant-aa go with --method constant")
        constant = AxisReference(cfe if cfe is not None else COONEY.fe_hand,
                                 caa if caa is not None else COONEY.aa_thumb, name="user")
    result = fit_api(list(trials), side=side, marker_map=_map_spec(map_), weights=weights,
                     reference=reference, search=search, restarts=restarts, seed=seed,
                     conditioning=conditioning, method=method, constant_axes=constant)
    files = None
    if report_path is not None:  # before the model file: a report that fails leaves nothing
        from cmcfit.io import resolve_map
        from cmcfit.report import write_hand_report

        files = write_hand_report(result, list(trials), report_path,
                                  marker_map=resolve_map(_map_spec(map_)),
                                  side=result.model.side, figures=report_figures)
    if output is not None:
        save_model(result, output)
    for line in summary_lines(result):
        click.echo(line)
    if output is not None:
        click.echo(f"  wrote {output}")
    if files is not None:
        click.echo(f"  wrote {files.page} ({_mb(files.page_bytes)}; {files.plotly_js.name} "
                   f"beside it{f', {len(files.figures)} figures' if files.figures else ''})")


@cli.command()
@click.argument("model", type=click.Path(path_type=Path))
@click.argument("trial", type=click.Path(path_type=Path))
@click.option("--map", "map_", metavar="H1=LABEL,...|preset:NAME|PROTOCOL.toml", default=None,
              help=_MAP_HELP)
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="Angles file to write: CSV (time_s, fe_deg, ps_deg, aa_deg) or .mot.")
@click.option("--format", "fmt", type=click.Choice(["csv", "mot"]), default=None,
              help="csv, or mot: an OpenSim motion file of cmc_flexion, cmc_pronation, "
                   "cmc_abduction in degrees, for the `cmcfit export` model (default: mot for "
                   "an .mot output, else csv).")
def angles(model, trial, map_, output, fmt) -> None:
    """Joint angles of any trial of a hand under its fitted MODEL."""
    from cmcfit.api import angles as angles_api
    from cmcfit.api import load_model

    jm = load_model(model)
    ja = angles_api(jm, trial, marker_map=_map_spec(map_))
    if (fmt or ("mot" if output.suffix.lower() == ".mot" else "csv")) == "mot":
        from cmcfit.export import write_mot

        write_mot(output, ja.time_s, ja.theta, source=str(trial))
    else:
        ja.to_csv(output)
    n_missing = int(np.sum(~np.isfinite(ja.theta[:, 0])))
    click.echo(f"{trial}: {ja.theta.shape[0]} samples ({n_missing} NaN for missing markers); "
               f"wrote {output}")


@cli.command("export")
@click.argument("model", type=click.Path(path_type=Path))
@click.option("--format", "fmt", type=click.Choice(["osim", "mjcf", "urdf", "all"]),
              required=True,
              help="osim: OpenSim model; mjcf: MuJoCo XML; urdf: URDF; all: the three into the "
                   "folder -o.")
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              metavar="FILE|DIR", help="The file to write (a folder for --format all).")
def export_command(model, fmt, output) -> None:
    """Export a fitted MODEL for OpenSim, MuJoCo or URDF tools (metres; coordinates
    cmc_flexion, cmc_pronation, cmc_abduction = the angles of `cmcfit angles`)."""
    from cmcfit.export import export_model

    for path in export_model(model, fmt, output):
        click.echo(f"wrote {path}")


@cli.command()
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object: labels, rate_hz, units, n_samples, "
                   "missing_fraction, format (and processor for C3D).")
def markers(file, as_json) -> None:
    """List the markers of a marker FILE (TRC, CSV, C3D, TSV): labels, rate, units, gaps."""
    import json

    from cmcfit.io import describe, read_trial

    info = describe(read_trial(file))
    if as_json:
        click.echo(json.dumps(info, allow_nan=False))
        return
    kind = info["format"]
    if kind == "c3d":
        kind += f" ({info['processor']}, {info['storage']})"
    click.echo(f"{file}: {kind}, {len(info['labels'])} markers, {info['n_samples']} samples at "
               f"{info['rate_hz']:g} Hz ({info['duration_s'] or 0:.2f} s), stored in "
               f"{info['units']}")
    width = max(len(s) for s in info["missing_fraction"])
    click.echo(f"  {'#':>4}  {'label':<{width}}  missing")
    for i, (sel, frac) in enumerate(info["missing_fraction"].items(), start=1):
        click.echo(f"  {i:>4}  {sel:<{width}}  {100 * frac:5.1f} %")
    if info["repeated"]:
        reps = ", ".join(f"{k!r} ({v} times)" for k, v in info["repeated"].items())
        click.echo(f"repeated labels: {reps}; a marker map must pick one as LABEL#k, "
                   "e.g. --map H1=LABEL#2")
    if info["presets"]:
        click.echo("all six markers of: " + ", ".join(f"--map preset:{p}"
                                                       for p in info["presets"]))


@cli.command()
@click.argument("outdir", type=click.Path(path_type=Path))
@click.option("--subjects", type=click.IntRange(min=1), default=1, show_default=True)
@click.option("--samples", type=click.IntRange(min=200), default=4500, show_default=True,
              help="Samples per repetition.")
@click.option("--rate-hz", type=float, default=100.0, show_default=True)
@click.option("--noise-mm", type=float, default=0.2, show_default=True,
              help="SD of white marker noise, mm.")
@click.option("--sta-mm", type=float, default=0.5, show_default=True,
              help="SD of the smooth soft-tissue artifact, mm.")
@click.option("--gap-fraction", type=float, default=0.02, show_default=True,
              help="Share of samples lost to occlusion gaps.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--format", "fmt", type=click.Choice(["trc", "c3d", "csv"]), default="trc",
              show_default=True)
def simulate(outdir, subjects, samples, rate_hz, noise_mm, sta_mm, gap_fraction, seed,
             fmt) -> None:
    """Write phantom calibration trials with a known ground truth (truth.json) to OUTDIR."""
    from cmcfit.simulate import PhantomOptions, simulate_cohort

    try:
        opts = PhantomOptions(n_samples=samples, rate_hz=rate_hz, noise_mm=noise_mm,
                              sta_mm=sta_mm, gap_fraction=gap_fraction)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None
    truth = simulate_cohort(outdir, n_subjects=subjects, options=opts, seed=seed, fmt=fmt)
    n = len(truth["hands"])
    click.echo(f"wrote {2 * n} trials of {n} hands ({subjects} subjects) and truth.json "
               f"to {outdir}")


@cli.command()
@click.argument("manifest", type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="Output folder: models/, hands.csv, the tables (CSV and Markdown).")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Processes of the local pool (default: all cores).")
@click.option("--scheduler", metavar="tcp://HOST:PORT", default=None,
              help="Run on a Dask cluster instead (needs cmcfit[cluster]).")
@click.option("--force", is_flag=True, help="Refit hands that are already done.")
def study(manifest, output, workers, scheduler, force) -> None:
    """Fit every hand of a study manifest with every approach; write the tables."""
    from cmcfit.io.manifest import read_manifest
    from cmcfit.study import run_study

    m = read_manifest(manifest)
    bar = None
    t0 = time.perf_counter()
    state = {"done": 0, "total": 0}

    def on_start(n_pending: int, n_skipped: int) -> None:
        nonlocal bar
        state["total"] = n_pending
        if n_skipped:
            click.echo(f"{n_skipped} hand-approach fits already done in {output} "
                       f"(--force redoes them)", err=True)
        if sys.stderr.isatty() and n_pending:
            from tqdm import tqdm

            bar = tqdm(total=n_pending, unit="fit", file=sys.stderr, dynamic_ncols=True)

    def on_done(name: str, outcome: dict) -> None:
        state["done"] += 1
        status = "ok" if outcome["ok"] else "FAILED"
        if bar is not None:
            bar.set_postfix_str(f"{name} {status}")
            bar.update(1)
        else:
            rate = state["done"] / max(time.perf_counter() - t0, 1e-9)
            left = (state["total"] - state["done"]) / rate if rate > 0 else 0.0
            click.echo(f"[{state['done']}/{state['total']}] {name} {status} "
                       f"({rate:.2f} fits/s, {left:.0f} s left)", err=True)

    try:
        result = run_study(m, output, workers=workers, scheduler=scheduler, force=force,
                           on_done=on_done, on_start=on_start)
    finally:
        if bar is not None:
            bar.close()
    click.echo(f"study {manifest}: {len(result.fitted)} fitted, {len(result.skipped)} already "
               f"done, {len(result.failures)} failed, in {result.elapsed_s:.1f} s")
    for name, path in result.tables.items():
        click.echo(f"  {name}: {path}")
    if result.failures:
        click.echo(f"cmcfit: {len(result.failures)} fit(s) failed (also in "
                   f"{output / 'failures.json'}):", err=True)
        for name, err in sorted(result.failures.items()):
            click.echo(f"  {name}: {err}", err=True)
        sys.exit(1)


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB"


@cli.command()
@click.argument("outdir", type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), default=None,
              metavar="PAGE.html", help="The page to write (default OUTDIR/report.html).")
@click.option("--figures/--no-figures", default=True, show_default=True,
              help="Also write the static figures (PNG, SVG) to figures/ beside the page.")
def report(outdir, output, figures) -> None:
    """Write the HTML report of a study OUTDIR (the output folder of `cmcfit study`)."""
    from cmcfit.report import write_study_report

    files = write_study_report(outdir, output=output, figures=figures)
    _echo_report(files)


def _echo_report(files) -> None:
    click.echo(f"wrote {files.page} ({_mb(files.page_bytes)}) and {files.plotly_js.name} "
               f"({_mb(files.plotly_js.stat().st_size)}) beside it; open the page in a browser "
               "(it works offline)")
    if files.figures:
        click.echo(f"  {len(files.figures)} figures (PNG and SVG) in "
                   f"{files.page.parent / 'figures'}")
    click.echo(f"  {_mb(files.total_bytes)} in all, in {files.elapsed_s:.1f} s")


def _truth_lines(out: Path, truth: dict, methods: tuple[str, ...]) -> list[str]:
    """The demo's comparison of every approach with the phantom's truth."""
    from cmcfit.io.results import read_json
    from cmcfit.report.data import truth_comparison

    models: dict[str, dict[str, dict]] = {}
    true = {f"{h['subject']}_{h['side']}": h for h in truth["hands"]}
    for key in true:
        for m in methods:
            p = out / "models" / f"{key}_{m}.json"
            if p.is_file():
                models.setdefault(key, {})[m] = read_json(p)
    table = truth_comparison(models, true)
    ps_true = np.mean([h["rom_deg"]["ps"] for h in truth["hands"]])
    lines = [(f"Against the truth ({len(true)} hands; mean over hands; true PS range "
              f"{ps_true:.1f} deg):"),
             (f"  {'approach':<9} {'FE axis':>8} {'AA axis':>8} {'|d err|':>8} "
              f"{'|skew err|':>10} {'PS RoM':>7}"),
             f"  {'':<9} {'deg':>8} {'deg':>8} {'mm':>8} {'deg':>10} {'deg':>7}"]
    for row in table["rows"]:
        method, _, fe, _, aa, _, d, skew = row[:8]
        ps = np.mean([by[method]["rom_deg"]["ps"] for by in models.values() if method in by])
        lines.append(f"  {method:<9} {fe:8.1f} {aa:8.1f} {d:8.2f} {skew:10.1f} {ps:7.1f}")
    return lines


@cli.command()
@click.argument("outdir", type=click.Path(path_type=Path), default=Path("cmcfit-demo"))
@click.option("--hands", type=click.IntRange(min=2), default=12, show_default=True,
              help="Hands to simulate, two per subject (48 is the paper's cohort).")
@click.option("--samples", type=click.IntRange(min=200), default=4500, show_default=True,
              help="Samples per repetition.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Processes (default: all cores).")
@click.option("--figures/--no-figures", default=True, show_default=True,
              help="Also write the static figures (PNG, SVG).")
def demo(outdir, hands, samples, seed, workers, figures) -> None:
    """Simulate a phantom cohort, fit it with all four approaches, and write the report.

    The phantom (trials, truth.json, study.toml) goes to OUTDIR/phantom, the study (models,
    tables, report.html, figures) to OUTDIR/study. A second run reuses the fits already done.
    """
    from cmcfit.io.manifest import read_manifest
    from cmcfit.report import write_study_report
    from cmcfit.simulate import PhantomOptions, simulate_cohort
    from cmcfit.study import run_study

    if hands % 2:
        raise click.BadParameter(f"each subject has two hands: expected an even number, got "
                                 f"{hands}", param_hint="--hands")
    t0 = time.perf_counter()
    phantom, out = outdir / "phantom", outdir / "study"
    n_subjects = hands // 2
    click.echo(f"Simulating {hands} hands ({n_subjects} subjects, two repetitions of the "
               f"calibration movement each, {samples} samples) in {phantom} ...")
    truth = simulate_cohort(phantom, n_subjects=n_subjects,
                            options=PhantomOptions(n_samples=samples), seed=seed)
    manifest = read_manifest(phantom / "study.toml")
    counts: dict[str, int] = {}
    n_methods = len(manifest.methods)

    def on_start(n_pending: int, n_skipped: int) -> None:
        done = f" ({n_skipped} fits already done)" if n_skipped else ""
        click.echo(f"Fitting them with {', '.join(manifest.methods)} on "
                   f"{workers or os.cpu_count() or 1} worker(s){done} ...")

    def on_done(name: str, outcome: dict) -> None:
        key = name.rsplit("_", 1)[0]
        counts[key] = counts.get(key, 0) + 1
        if not outcome["ok"]:
            click.echo(f"  {name} FAILED: {outcome['error']}", err=True)
        if counts[key] == n_methods:
            click.echo(f"  [{len([k for k, v in counts.items() if v == n_methods])}/{hands}] "
                       f"{key} ({time.perf_counter() - t0:.0f} s)", err=True)

    result = run_study(manifest, out, workers=workers, on_start=on_start, on_done=on_done)
    click.echo(f"Study: {len(result.fitted)} fits, {len(result.skipped)} reused, "
               f"{len(result.failures)} failed, in {result.elapsed_s:.1f} s")
    click.echo("Writing the report ...")
    files = write_study_report(out, figures=figures)
    click.echo("")
    for line in _truth_lines(out, truth, manifest.methods):
        click.echo(line)
    click.echo("")
    click.echo(f"Tables (CSV, Markdown) and models are in {out}/; the phantom's trials and "
               f"truth.json in {phantom}/.")
    click.echo(f"Report: {files.page}  ({_mb(files.page_bytes)} + {_mb(files.plotly_js.stat().st_size)} "
               f"plotly.js; {len(files.figures)} figures in {files.page.parent / 'figures'})")
    click.echo(f"Done in {time.perf_counter() - t0:.1f} s. Open the report in a browser "
               "(it works offline).")
    if result.failures:
        sys.exit(1)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``cmcfit`` console script."""
    try:
        cli.main(args=argv, prog_name="cmcfit", standalone_mode=False)
    except click.exceptions.Exit as exc:
        _deferred.finish(show=True)
        sys.exit(exc.exit_code)
    except click.ClickException as exc:
        _deferred.finish(show=False)
        exc.show()
        sys.exit(2)
    except click.exceptions.Abort:
        _deferred.finish(show=True)
        click.echo("Aborted.", err=True)
        sys.exit(130)
    except CmcfitError as exc:
        _deferred.finish(show=False)
        click.echo(f"cmcfit: error: {exc}", err=True)
        sys.exit(2)
    except KeyboardInterrupt:
        _deferred.finish(show=True)
        click.echo("Interrupted.", err=True)
        sys.exit(130)
    except BaseException:
        _deferred.finish(show=True)
        raise
    _deferred.finish(show=True)


if __name__ == "__main__":  # pragma: no cover
    main()
