"""Command-line interface: parse, call the library, write. Nothing else lives here.

User errors (bad files, bad options, data that cannot be fitted) end with a one-line message on
stderr and exit code 2; no output file is left behind. Log warnings (a unit assumed, a file read
as Windows-1252, a small range of motion) are printed to stderr when the command succeeds and
dropped when it fails, so that a failure is one line; ``-v`` shows them (and info) at once.
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import click

from cmcfit.errors import CmcfitError
from cmcfit.names import METHODS, SEARCHES, SIDES

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.study import TaskOutcome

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


class _Direction(click.ParamType):
    """A non-zero direction ``x,y,z`` → ndarray (3,)."""

    name = "X,Y,Z"

    def convert(self, value, param, ctx):
        import numpy as np

        if not isinstance(value, str):
            return value
        try:
            v = np.array([float(x) for x in value.split(",")])
        except ValueError:
            self.fail(f"expected three numbers x,y,z, got {value!r}", param, ctx)
        if v.shape != (3,) or not np.all(np.isfinite(v)) or not np.linalg.norm(v) > 0:
            self.fail(f"expected a non-zero direction x,y,z, got {value!r}", param, ctx)
        return v


class _MapSpec(click.ParamType):
    """A ``--map`` value as :func:`cmcfit.io.resolve_map` takes it: ``H1=LABEL,...`` and
    ``preset:NAME`` stay strings, anything else is a protocol file path."""

    name = "H1=LABEL,...|preset:NAME|PROTOCOL.toml"

    def convert(self, value, param, ctx):
        if not isinstance(value, str):
            return value
        if value.strip().lower().startswith("preset:") or "=" in value:
            return value
        return Path(value)


class _Real(click.ParamType):
    """A finite number in a range; the message names the flag (click adds it) and the range."""

    name = "NUMBER"

    def __init__(self, low: float | None = None, *, low_open: bool = False,
                 high: float | None = None, high_open: bool = False) -> None:
        self.low, self.low_open, self.high, self.high_open = low, low_open, high, high_open

    def _range(self) -> str:
        if self.low is not None and self.high is not None:
            return (f" in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}"
                    f"{')' if self.high_open else ']'}")
        if self.low is not None:
            return f" {'>' if self.low_open else '>='} {self.low:g}"
        if self.high is not None:
            return f" {'<' if self.high_open else '<='} {self.high:g}"
        return ""

    def convert(self, value, param, ctx):
        import math

        if isinstance(value, (int, float)) and not isinstance(value, bool):
            v = float(value)
        else:
            try:
                v = float(value)
            except (TypeError, ValueError):
                self.fail(f"expected a finite number{self._range()}, got {value!r}", param, ctx)
        ok = math.isfinite(v)
        if ok and self.low is not None:
            ok = v > self.low if self.low_open else v >= self.low
        if ok and self.high is not None:
            ok = v < self.high if self.high_open else v <= self.high
        if not ok:
            self.fail(f"expected a finite number{self._range()}, got {value!r}", param, ctx)
        return v


DIRECTION = _Direction()
MAP_SPEC = _MapSpec()
POSITIVE = _Real(0, low_open=True)
NON_NEGATIVE = _Real(0)
FINITE = _Real()

_MAP_HELP = ("File labels of H1, H2, H3, T1, T2, T3 (LABEL#k picks the k-th of a repeated "
             "label), a built-in preset (preset:default, preset:vicon-right, preset:vicon-left) "
             "or a TOML marker-protocol file.")

#: Where the options' defaults live: dataclass → its module (imported when a default is needed,
#: so that ``cmcfit --help`` does not load numpy).
_OPTION_CLASSES = {
    "Weights": "cmcfit.fitting.costs",
    "ConditioningOptions": "cmcfit.fitting.conditioning",
    "PhantomOptions": "cmcfit.simulate",
    "SearchOptions": "cmcfit.fitting.search",
    "Admissible": "cmcfit.fitting.costs",
}


def _field_default(cls_name: str, field_name: str):
    import dataclasses
    import importlib

    cls = getattr(importlib.import_module(_OPTION_CLASSES[cls_name]), cls_name)
    return {f.name: f.default for f in dataclasses.fields(cls)}[field_name]


class _FieldOption(click.Option):
    """An option whose default is the default of a dataclass field (one source of truth)."""

    def __init__(self, *args, field: tuple[str, str], shown=None, **kwargs) -> None:
        self._field = field
        self._shown = shown  # the field's default as the option spells it (e.g. True → "on")
        kwargs.setdefault("show_default", True)
        super().__init__(*args, **kwargs)

    def _resolve(self) -> None:
        value = _field_default(*self._field)
        self.default = self._shown(value) if self._shown is not None else value

    def get_default(self, ctx, call=True):
        self._resolve()
        return super().get_default(ctx, call=call)

    def get_help_record(self, ctx):
        self._resolve()
        return super().get_help_record(ctx)


def _field_option(*decls: str, field: tuple[str, str], **kwargs):
    return click.option(*decls, cls=_FieldOption, field=field, **kwargs)


def _build(cls, options: dict[str, str], **values):
    """``cls(**values)``; a ValueError names the option that holds the bad value."""
    try:
        return cls(**values)
    except ValueError as exc:
        message = str(exc)
        hint = next((opt for name, opt in options.items() if f"`{name}`" in message), None)
        for name, opt in options.items():  # the flag, not the Python parameter
            message = message.replace(f"`{name}`", opt)
        raise click.BadParameter(message, param_hint=hint) from None


def _map_option(f):
    return click.option("--map", "map_", type=MAP_SPEC, default=None, help=_MAP_HELP,
                        metavar="H1=LABEL,...|preset:NAME|PROTOCOL.toml")(f)


def _seed_option(f):
    return click.option("--seed", type=int, default=0, show_default=True)(f)


def _workers_option(f):
    return click.option("--workers", type=click.IntRange(min=1), default=None,
                        help="Processes of the local pool (default: all cores).")(f)


def _figures_option(f):
    return click.option("--figures/--no-figures", default=True, show_default=True,
                        help="Also write the static figures (PNG, SVG).")(f)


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
@click.option("--side", type=click.Choice(SIDES), default=None,
              help="Hand side (default: the protocol file's, else right). Left hands are "
                   "mirrored into the right-hand frame.")
@_map_option
@click.option("-o", "--output", type=click.Path(path_type=Path), default=None,
              help="Model file to write (JSON); - for standard output (the summary then goes "
                   "to standard error).")
@click.option("--method", type=click.Choice(METHODS), default=METHODS[0], show_default=True,
              help="anatomy: the anatomy-based cost; constant: fixed in vitro axes (Cooney 1981, "
                   "or --constant-fe/--constant-aa); recon3/recon2: minimise the marker "
                   "reconstruction RMS of the 3-DOF / 2-DOF model; anatomy-robust: the anatomy "
                   "cost with trimmed ranges, MAD scale of θ2, Huber locations "
                   "(docs/robust.md).")
@click.option("--constant-fe", type=DIRECTION, default=None,
              help="FE axis (hand TCS) of --method constant.")
@click.option("--constant-aa", type=DIRECTION, default=None,
              help="AA axis (thumb TCS) of --method constant.")
@_field_option("--search", type=click.Choice(SEARCHES), field=("SearchOptions", "kind"),
               help="global: cover all axis pairs, then polish the best cells (reliable); "
                    "paper: random Nelder-Mead restarts as published.")
@_field_option("--restarts", type=click.IntRange(min=1), field=("SearchOptions", "restarts"),
               help="Restarts of the paper search.")
@_seed_option
@_field_option("--sigma-ps-deg", type=POSITIVE, field=("Weights", "sigma_ps_deg"),
               help="σ2 of the anatomy cost, degrees.")
@_field_option("--mu-d-mm", type=FINITE, field=("Weights", "mu_d_mm"),
               help="µd of the anatomy cost, mm.")
@_field_option("--sigma-d-mm", type=POSITIVE, field=("Weights", "sigma_d_mm"),
               help="σd of the anatomy cost, mm.")
@click.option("--fe-reference", type=DIRECTION, default=None,
              help="Reference FE direction in the hand TCS (search hemisphere and sign).")
@click.option("--aa-reference", type=DIRECTION, default=None,
              help="Reference AA direction in the thumb TCS (search hemisphere and sign).")
@_field_option("--clip-static/--no-clip-static", field=("ConditioningOptions", "clip_static"),
               help="Clip static segments at the start and the end of each repetition.")
@_field_option("--static-speed-mm-s", type=POSITIVE,
               field=("ConditioningOptions", "static_speed_mm_s"),
               help="Thumb-marker speed in the hand frame under which a sample is static, "
                    "mm/s.")
@_field_option("--static-min-s", type=NON_NEGATIVE, field=("ConditioningOptions", "static_min_s"),
               help="Shortest static segment that is clipped, s.")
@click.option("--report", "report_path", type=click.Path(path_type=Path), default=None,
              metavar="PAGE.html",
              help="Also write an HTML report of the hand (plotly.min.js beside it, works "
                   "offline) and its figures (PNG, SVG) in PAGE_figures/.")
@click.option("--report-figures/--no-report-figures", default=True, show_default=True,
              help="With --report: also write the static figures.")
@_field_option("--admissible", type=click.Choice(["on", "off"]),
               field=("Admissible", "enabled"), shown=lambda v: "on" if v else "off",
               help="on: search the admissible set (shortest-arc ranges, FE and AA ranges at "
                    "most --max-range-deg, θ2 at least --singularity-margin-deg from 0° and "
                    "180°); off: the literal published problem (docs/admissible.md).")
@_field_option("--max-range-deg", type=float, field=("Admissible", "max_range_deg"),
               help="Largest admissible FE or AA range, degrees.")
@_field_option("--singularity-margin-deg", type=float,
               field=("Admissible", "singularity_margin_deg"),
               help="Smallest admissible distance of θ2 from 0° and 180°, degrees.")
@click.option("--quality-thresholds", type=click.Path(path_type=Path), default=None,
              metavar="FILE.toml",
              help="Thresholds of the verdict: a TOML file with a [quality] table "
                   "(docs/verdict.md; default: the built-in thresholds).")
@click.option("--strict", is_flag=True,
              help="Exit with code 3 and write nothing (no model, no report) when the verdict "
                   "is unreliable.")
@click.option("--bootstrap", "bootstrap_n", type=click.IntRange(min=2), default=None,
              metavar="N", help="Moving-block bootstrap of the fit with N replicates (200 is "
                                "a sensible value): axis cones, intervals, other-basin share.")
@click.option("--block-s", type=click.FloatRange(min=0, min_open=True), default=1.0,
              show_default=True, help="With --bootstrap: block length, s.")
@_workers_option
def fit(trials, side, map_, output, method, constant_fe, constant_aa, search, restarts, seed,
        sigma_ps_deg, mu_d_mm, sigma_d_mm, fe_reference, aa_reference, clip_static,
        static_speed_mm_s, static_min_s, report_path, report_figures, admissible, max_range_deg,
        singularity_margin_deg, quality_thresholds, strict, bootstrap_n, block_s,
        workers) -> None:
    """Fit the CMC joint model of one hand from one or two calibration repetitions.

    The verdict on the fit (ok, warning or unreliable, with its reasons) is printed first.
    """
    from cmcfit.api import fit_hand as fit_api
    from cmcfit.fitting.conditioning import ConditioningOptions
    from cmcfit.fitting.costs import Admissible, Weights
    from cmcfit.fitting.search import SearchOptions
    from cmcfit.io.thresholds import read_thresholds
    from cmcfit.presets import COONEY, AxisReference, reference_from

    if len(trials) > 2:
        raise click.UsageError(f"expected one or two repetitions, got {len(trials)}")
    if method == "anatomy-robust" and bootstrap_n is not None:
        raise click.UsageError("--bootstrap does not run with --method anatomy-robust (its cost "
                               "has no compiled kernel yet; docs/robust.md)")
    weights = _build(Weights, {"sigma_ps_deg": "--sigma-ps-deg", "mu_d_mm": "--mu-d-mm",
                               "sigma_d_mm": "--sigma-d-mm"},
                     sigma_ps_deg=sigma_ps_deg, mu_d_mm=mu_d_mm, sigma_d_mm=sigma_d_mm)
    conditioning = _build(ConditioningOptions, {"static_speed_mm_s": "--static-speed-mm-s",
                                                "static_min_s": "--static-min-s"},
                          clip_static=clip_static, static_speed_mm_s=static_speed_mm_s,
                          static_min_s=static_min_s)
    adm = _build(Admissible, {"max_range_deg": "--max-range-deg",
                              "singularity_margin_deg": "--singularity-margin-deg"},
                 enabled=(admissible == "on"), max_range_deg=max_range_deg,
                 singularity_margin_deg=singularity_margin_deg)
    options = _build(SearchOptions, {"restarts": "--restarts", "search": "--search"},
                     kind=search, restarts=restarts, admissible=adm)
    thresholds = read_thresholds(quality_thresholds) if quality_thresholds is not None else None
    fe, aa = fe_reference, aa_reference
    reference = None
    if fe is not None or aa is not None:  # the other direction: the protocol file's, if any
        import numpy as np

        from cmcfit.io import resolve_map

        protocol = resolve_map(map_)
        keep = [None if v is None else np.asarray(v, dtype=float)
                for v in (protocol.fe_reference, protocol.aa_reference)]
        reference = reference_from(fe if fe is not None else keep[0],
                                   aa if aa is not None else keep[1])
    constant = None
    if constant_fe is not None or constant_aa is not None:
        if method != "constant":
            raise click.UsageError("--constant-fe/--constant-aa go with --method constant")
        constant = AxisReference(constant_fe if constant_fe is not None else COONEY.fe_hand,
                                 constant_aa if constant_aa is not None else COONEY.aa_thumb,
                                 name="user")
    from cmcfit.outputs import Output, check_outputs, is_stdout, map_inputs, report_outputs

    figures_dir = f"{report_path.stem}_figures" if report_path is not None and \
        report_figures else None
    outs = [Output(output, "-o", stdout_ok=True)] if output is not None else []
    if report_path is not None:
        outs += report_outputs(report_path, figures=figures_dir)
    check_outputs(outs, [*trials, *map_inputs(map_)])  # before the fit: nothing is lost
    to_stdout = is_stdout(output)
    result = fit_api(list(trials), side=side, marker_map=map_, weights=weights,
                     reference=reference, options=options, seed=seed,
                     conditioning=conditioning, method=method, constant_axes=constant,
                     thresholds=thresholds)
    from cmcfit.summary import fit_summary_lines

    if strict and result.quality is not None and result.quality.verdict == "unreliable":
        for line in fit_summary_lines(result):
            click.echo(line, err=to_stdout)
        click.echo("cmcfit: the fit is unreliable and --strict was given: nothing written",
                   err=True)
        sys.exit(3)
    if bootstrap_n is not None:
        from dataclasses import replace

        from cmcfit.uncertainty import bootstrap_trials

        result = replace(result, uncertainty=bootstrap_trials(
            result, list(trials), marker_map=map_, conditioning=conditioning, n=bootstrap_n,
            block_s=block_s, seed=seed, workers=workers))
    if output is not None:  # the model first: a report cut short leaves the model
        from cmcfit.io.results import json_bytes
        from cmcfit.outputs import write_output

        write_output(output, json_bytes(result.to_dict()))
    files = None
    if report_path is not None:
        from cmcfit.io import resolve_map
        from cmcfit.report import write_hand_report

        files = write_hand_report(result, list(trials), report_path,
                                  marker_map=resolve_map(map_),
                                  side=result.model.side, figures=report_figures)
    for line in fit_summary_lines(result):
        click.echo(line, err=to_stdout)
    if result.uncertainty is not None:
        for line in result.uncertainty.summary_lines():
            click.echo(line, err=to_stdout)
    if output is not None and not to_stdout:
        click.echo(f"  wrote {output}")
    if files is not None:
        click.echo(f"  wrote {files.page} ({_mb(files.page_bytes)}; {files.plotly_js.name} "
                   f"beside it{f', {len(files.figures)} figures' if files.figures else ''})",
                   err=to_stdout)


@cli.command()
@click.argument("model", type=click.Path(path_type=Path))
@click.argument("trial", type=click.Path(path_type=Path))
@_map_option
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="Angles file to write: CSV (time_s, fe_deg, ps_deg, aa_deg) or .mot; - for "
                   "standard output.")
@click.option("--format", "fmt", type=click.Choice(["csv", "mot"]), default=None,
              help="csv, or mot: an OpenSim motion file of cmc_flexion, cmc_pronation, "
                   "cmc_abduction in degrees, for the `cmcfit export` model (default: mot for "
                   "an .mot output, else csv).")
def angles(model, trial, map_, output, fmt) -> None:
    """Joint angles of any trial of a hand under its fitted MODEL."""
    from cmcfit.api import angles as angles_api
    from cmcfit.api import load_model
    from cmcfit.outputs import Output, check_outputs, is_stdout, map_inputs, write_output

    check_outputs([Output(output, "-o", stdout_ok=True)], [model, trial, *map_inputs(map_)])
    jm = load_model(model)
    ja = angles_api(jm, trial, marker_map=map_)
    if (fmt or ("mot" if output.suffix.lower() == ".mot" else "csv")) == "mot":
        from cmcfit.export.mot import mot_text

        name = "cmc_angles" if is_stdout(output) else (output.stem or "cmc_angles")
        data = mot_text(ja.time_s, ja.theta, name=name, source=str(trial)).encode("utf-8")
    else:
        from cmcfit.io.results import angles_csv_bytes

        data = angles_csv_bytes(ja.time_s, ja.degrees)
    write_output(output, data)
    import numpy as np

    n_missing = int(np.sum(~np.isfinite(ja.theta[:, 0])))
    where = "to standard output" if is_stdout(output) else f"wrote {output}"
    click.echo(f"{trial}: {_count(ja.theta.shape[0], 'sample')} ({n_missing} NaN for missing "
               f"markers); {where}", err=is_stdout(output))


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
    from cmcfit.outputs import Output, check_outputs

    outs = [Output(output, "-o", folder=(fmt == "all"))]
    if fmt == "all":
        stem = model.stem
        outs += [Output(output / f"{stem}{suffix}", f"{stem}{suffix} in -o", make_parent=True)
                 for suffix in (".osim", ".mjcf.xml", ".urdf")]
    check_outputs(outs, [model])
    for path in export_model(model, fmt, output):
        click.echo(f"wrote {path}")


@cli.command()
@click.argument("file", type=click.Path(path_type=Path))
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object: labels, rate_hz, units, n_samples, "
                   "missing_fraction, format (and processor for C3D).")
@click.option("--zero-gaps/--no-zero-gaps", default=True, show_default=True,
              help="Read markers at exactly (0, 0, 0) as gaps (how Vicon, Qualisys and "
                   "Motive write unseen markers).")
def markers(file, as_json, zero_gaps) -> None:
    """List the markers of a marker FILE (TRC, CSV, C3D, TSV): labels, rate, units, gaps."""
    import json

    from cmcfit.io import describe, read_trial

    info = describe(read_trial(file, zero_is_gap=zero_gaps))
    if info.get("duration_s") is not None:  # 0.94, not 0.9399999999999995
        info["duration_s"] = round(info["duration_s"], 6)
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
    if info["zero_gaps"]:
        click.echo(f"{info['zero_gaps']} marker samples at exactly (0, 0, 0) read as gaps "
                   "(--no-zero-gaps keeps them)")
    for proposal in info["proposed_maps"]:
        click.echo(f"proposed map: --map {proposal['map']}  ({proposal['description']})")
        for warning in proposal["warnings"]:
            click.echo(f"  warning: {warning}")


@cli.command()
@click.argument("outdir", type=click.Path(path_type=Path))
@click.option("--subjects", type=click.IntRange(min=1), default=1, show_default=True)
@_field_option("--samples", type=click.IntRange(min=200), field=("PhantomOptions", "n_samples"),
               help="Samples per repetition.")
@_field_option("--rate-hz", type=POSITIVE, field=("PhantomOptions", "rate_hz"))
@_field_option("--noise-mm", type=NON_NEGATIVE, field=("PhantomOptions", "noise_mm"),
               help="SD of white marker noise, mm.")
@_field_option("--sta-mm", type=NON_NEGATIVE, field=("PhantomOptions", "sta_mm"),
               help="SD of the smooth soft-tissue artifact, mm.")
@_field_option("--gap-fraction", type=_Real(0, high=0.5, high_open=True), field=("PhantomOptions", "gap_fraction"),
               help="Share of samples lost to occlusion gaps.")
@_seed_option
@click.option("--format", "fmt", type=click.Choice(["trc", "c3d", "csv"]), default="trc",
              show_default=True)
def simulate(outdir, subjects, samples, rate_hz, noise_mm, sta_mm, gap_fraction, seed,
             fmt) -> None:
    """Write phantom calibration trials with a known ground truth (truth.json) to OUTDIR."""
    from cmcfit.outputs import Output, check_outputs
    from cmcfit.simulate import PhantomOptions, simulate_cohort

    check_outputs([Output(outdir, "OUTDIR", folder=True)], [])
    opts = _build(PhantomOptions, {"n_samples": "--samples", "rate_hz": "--rate-hz",
                                   "noise_mm": "--noise-mm", "sta_mm": "--sta-mm",
                                   "gap_fraction": "--gap-fraction"},
                  n_samples=samples, rate_hz=rate_hz, noise_mm=noise_mm, sta_mm=sta_mm,
                  gap_fraction=gap_fraction)
    truth = simulate_cohort(outdir, n_subjects=subjects, options=opts, seed=seed, fmt=fmt)
    n = len(truth["hands"])
    n_trials = sum(len(h["trials"]) for h in truth["hands"])
    click.echo(f"wrote {_count(n_trials, 'trial')} of {_count(n, 'hand')} "
               f"({_count(subjects, 'subject')}) and truth.json to {outdir}")


@cli.command()
@click.argument("manifest", type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True,
              help="Output folder: models/, hands.csv, the tables (CSV and Markdown).")
@_workers_option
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

    def on_done(name: str, outcome: TaskOutcome) -> None:
        state["done"] += 1
        status = "ok" if outcome.ok else "FAILED"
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
    if result.tables:
        from cmcfit.summary import study_verdict_lines

        for line in study_verdict_lines(output, m.methods):
            click.echo(line)
    if result.failures:
        click.echo(f"cmcfit: {len(result.failures)} fit(s) failed (also in "
                   f"{output / 'failures.json'}):", err=True)
        for name, err in sorted(result.failures.items()):
            click.echo(f"  {name}: {err}", err=True)
        sys.exit(1)


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB"


def _count(n: int, noun: str) -> str:
    from cmcfit.summary import count

    return count(n, noun)


@cli.command()
@click.argument("outdir", type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), default=None,
              metavar="PAGE.html", help="The page to write (default OUTDIR/report.html).")
@_figures_option
def report(outdir, output, figures) -> None:
    """Write the HTML report of a study OUTDIR (the output folder of `cmcfit study`)."""
    from cmcfit.outputs import check_outputs, report_outputs
    from cmcfit.report import write_study_report

    page = output if output is not None else outdir / "report.html"
    inputs = [p for pattern in ("*.json", "*.csv", "*.md", "models/*.json")
              for p in outdir.glob(pattern)] if outdir.is_dir() else []
    check_outputs(report_outputs(page, figures="figures" if figures else None, what="-o"),
                  inputs)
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


@cli.command()
@click.argument("outdir", type=click.Path(path_type=Path), default=Path("cmcfit-demo"))
@click.option("--hands", type=click.IntRange(min=2), default=12, show_default=True,
              help="Hands to simulate, two per subject (48 is the paper's cohort).")
@click.option("--samples", type=click.IntRange(min=200), default=4500, show_default=True,
              help="Samples per repetition.")
@_seed_option
@_workers_option
@_figures_option
def demo(outdir, hands, samples, seed, workers, figures) -> None:
    """Simulate a phantom cohort, fit it with all four approaches, and write the report.

    The phantom (trials, truth.json, study.toml) goes to OUTDIR/phantom, the study (models,
    tables, report.html, figures) to OUTDIR/study. A second run reuses the fits already done.
    """
    from cmcfit.demo import run_demo
    from cmcfit.outputs import Output, check_outputs

    check_outputs([Output(outdir, "OUTDIR", folder=True),
                   Output(outdir / "phantom", "OUTDIR/phantom", folder=True),
                   Output(outdir / "study", "OUTDIR/study", folder=True)], [])
    if hands % 2:
        raise click.BadParameter(f"each subject has two hands: expected an even number, got "
                                 f"{hands}", param_hint="--hands")

    def say(line: str, progress: bool) -> None:
        click.echo(line, err=progress)

    result = run_demo(outdir, hands=hands, samples=samples, seed=seed, workers=workers,
                      figures=figures, say=say)
    if result.n_failed:
        sys.exit(1)


@cli.command()
@click.option("--quick", is_flag=True,
              help="3 hands per level, 1500 samples per repetition (under 2 minutes).")
@click.option("--hands", type=click.IntRange(min=1), default=None,
              help="Hands per level (default 12, 3 with --quick).")
@click.option("--samples", type=click.IntRange(min=200), default=None,
              help="Samples per repetition (default 4500, 1500 with --quick).")
@click.option("-o", "--output", type=click.Path(path_type=Path), default=Path("cmcfit-validation"),
              show_default=True, help="Output folder: validation.md, the CSV tables, the figure.")
@_seed_option
@_workers_option
@_figures_option
def validate(quick, hands, samples, output, seed, workers, figures) -> None:
    """Every approach on phantom cohorts at several artifact levels, against the truth."""
    from cmcfit.validation import markdown_table, run_validation, write_validation

    if output.exists() and not output.is_dir():
        raise click.BadParameter(f"{output} exists and is not a folder",
                                 param_hint="'-o' / '--output'")
    result = run_validation(hands=hands or (3 if quick else 12),
                            n_samples=samples or (1500 if quick else 4500), seed=seed,
                            workers=workers)
    files = write_validation(result, output, figures=figures)
    click.echo(markdown_table(result.summary), nl=False)
    click.echo(f"  {len(result.rows)} fits in {result.wall_s:.1f} s (CPU {result.cpu_s:.1f} s)")
    for f in files:
        click.echo(f"  wrote {f}")


def _range_pair(ctx, param, value):
    """``LO,HI`` → (float, float) with LO < HI (a sensitivity range)."""
    try:
        lo, hi = (float(v) for v in value.split(","))
    except ValueError:
        raise click.BadParameter(f"expected LO,HI (two numbers), got {value!r}") from None
    if not lo < hi:
        raise click.BadParameter(f"expected LO < HI, got {value!r}")
    return (lo, hi)


@cli.command()
@click.argument("manifest", type=click.Path(path_type=Path))
@click.option("--draws", type=click.IntRange(min=2), default=500, show_default=True,
              help="Latin hypercube draws of the weights.")
@click.option("-o", "--output", type=click.Path(path_type=Path),
              default=Path("cmcfit-sensitivity"), show_default=True,
              help="Output folder: sensitivity.csv, correlations, breaks.csv, summary.md, "
                   "report/; nominal/ and draws/ (what a rerun resumes from).")
@click.option("--sigma-ps-deg", "sigma_ps", default="2,10", show_default=True,
              callback=_range_pair, metavar="LO,HI", help="Range of sigma_2, degrees.")
@click.option("--mu-d-mm", "mu_d", default="2,8", show_default=True, callback=_range_pair,
              metavar="LO,HI", help="Range of mu_d, mm.")
@click.option("--sigma-d-mm", "sigma_d", default="2,10", show_default=True,
              callback=_range_pair, metavar="LO,HI", help="Range of sigma_d, mm.")
@click.option("--start", type=click.Choice(["warm", "cold"]), default="warm",
              show_default=True,
              help="Refit from the nominal fit's optima, or by the whole search.")
@_seed_option
@_workers_option
@click.option("--scheduler", metavar="tcp://HOST:PORT", default=None,
              help="Run on a Dask cluster instead (needs cmcfit[cluster]).")
@_figures_option
def sensitivity(manifest, draws, output, sigma_ps, mu_d, sigma_d, start, seed, workers,
                scheduler, figures) -> None:
    """Refit every hand of a study manifest (anatomy approach) for Latin hypercube draws of
    the weights; rank correlations, partial dependence plots, ordering breaks."""
    from cmcfit.io.manifest import read_manifest
    from cmcfit.sensitivity import Ranges, run_sensitivity, summary_markdown, write_outputs

    try:
        ranges = Ranges(sigma_ps_deg=sigma_ps, mu_d_mm=mu_d, sigma_d_mm=sigma_d)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None
    m = read_manifest(manifest)

    def on_done(n_done: int, n_total: int) -> None:
        click.echo(f"[{n_done}/{n_total}] refits", err=True)

    result = run_sensitivity(m, output, draws=draws, ranges=ranges, seed=seed, start=start,
                             workers=workers, scheduler=scheduler, on_done=on_done)
    files = write_outputs(result, ranges, seed, start, figures=figures)
    click.echo(summary_markdown(result, ranges, seed, start), nl=False)
    click.echo(f"{result.refitted} refitted, {result.skipped} already done, "
               f"{len(result.failures)} failed, in {result.wall_s:.1f} s "
               f"(CPU {result.cpu_s:.1f} s)")
    for f in files:
        click.echo(f"  wrote {f}")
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
