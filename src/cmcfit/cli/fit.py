"""`cmcfit fit`."""

from __future__ import annotations

import sys
from functools import partial
from pathlib import Path

import click

from cmcfit.cli.params import (
    DIRECTION,
    FINITE,
    NON_NEGATIVE,
    POSITIVE,
    build,
    field_option,
    force_option,
    map_option,
    mb,
    seed_option,
    workers_option,
)
from cmcfit.cli.progress import progress
from cmcfit.names import DEFAULT_METHOD, METHODS, REPETITIONS, SEARCHES, SIDES

__all__ = ["fit"]


@click.command()
@click.argument("trials", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--side", type=click.Choice(SIDES), default=None,
              help="Hand side (default: the protocol file's, else right). Left hands are "
                   "mirrored into the right-hand frame.")
@map_option
@click.option("-o", "--output", type=click.Path(path_type=Path), default=None,
              help="Model file to write (JSON); - for standard output (the summary then goes "
                   "to standard error).")
@click.option("--method", type=click.Choice(METHODS), default=DEFAULT_METHOD, show_default=True,
              help=f"The default is {DEFAULT_METHOD}; --method anatomy is the published "
                   "estimator. hybrid: the FE axis of the anatomy cost, the AA axis of the 2-DOF "
                   "reconstruction at it (docs/hybrid.md); anatomy: the anatomy-based cost of "
                   "the paper; constant: fixed in vitro axes (Cooney 1981, or --constant-fe/--constant-aa); "
                   "recon3/recon2: minimise the marker reconstruction RMS of the 3-DOF / 2-DOF "
                   "model; anatomy-robust: the anatomy cost with trimmed ranges, MAD scale of "
                   "θ2, Huber locations (docs/robust.md).")
@click.option("--repetitions", type=click.Choice(REPETITIONS), default=None,
              help="cross-validate: fit each repetition alone, keep the one that "
                   "cross-validates better (the published procedure; default of every method "
                   "but hybrid); joint: one search over both repetitions' samples, each "
                   "repetition's own fit kept as a diagnostic (default of hybrid).")
@click.option("--constant-fe", type=DIRECTION, default=None,
              help="FE axis (hand TCS) of --method constant.")
@click.option("--constant-aa", type=DIRECTION, default=None,
              help="AA axis (thumb TCS) of --method constant.")
@field_option("--search", type=click.Choice(SEARCHES), field=("SearchOptions", "kind"),
               help="global: cover all axis pairs, then polish the best cells (reliable); "
                    "paper: random Nelder-Mead restarts as published.")
@field_option("--restarts", type=click.IntRange(min=1), field=("SearchOptions", "restarts"),
               help="Restarts of the paper search.")
@seed_option
@field_option("--sigma-ps-deg", type=POSITIVE, field=("Weights", "sigma_ps_deg"),
               help="σ2 of the anatomy cost, degrees.")
@field_option("--mu-d-mm", type=FINITE, field=("Weights", "mu_d_mm"),
               help="µd of the anatomy cost, mm.")
@field_option("--sigma-d-mm", type=POSITIVE, field=("Weights", "sigma_d_mm"),
               help="σd of the anatomy cost, mm.")
@click.option("--fe-reference", type=DIRECTION, default=None,
              help="Reference FE direction in the hand TCS (search hemisphere and sign).")
@click.option("--aa-reference", type=DIRECTION, default=None,
              help="Reference AA direction in the thumb TCS (search hemisphere and sign).")
@field_option("--clip-static/--no-clip-static", field=("ConditioningOptions", "clip_static"),
               help="Clip static segments at the start and the end of each repetition.")
@field_option("--static-speed-mm-s", type=POSITIVE,
               field=("ConditioningOptions", "static_speed_mm_s"),
               help="Thumb-marker speed in the hand frame under which a sample is static, "
                    "mm/s.")
@field_option("--static-min-s", type=NON_NEGATIVE, field=("ConditioningOptions", "static_min_s"),
               help="Shortest static segment that is clipped, s.")
@click.option("--report", "report_path", type=click.Path(path_type=Path), default=None,
              metavar="PAGE.html",
              help="Also write an HTML report of the hand (plotly.min.js beside it, works "
                   "offline) and its figures (PNG, SVG) in PAGE_figures/.")
@click.option("--report-figures/--no-report-figures", default=True, show_default=True,
              help="With --report: also write the static figures.")
@field_option("--admissible", type=click.Choice(["on", "off"]),
               field=("Admissible", "enabled"), shown=lambda v: "on" if v else "off",
               help="on: search the admissible set (shortest-arc ranges, FE and AA ranges at "
                    "most --max-range-deg, θ2 at least --singularity-margin-deg from 0° and "
                    "180°); off: the literal published problem (docs/admissible.md).")
@field_option("--max-range-deg", type=float, field=("Admissible", "max_range_deg"),
               help="Largest admissible FE or AA range, degrees.")
@field_option("--singularity-margin-deg", type=float,
               field=("Admissible", "singularity_margin_deg"),
               help="Smallest admissible distance of θ2 from 0° and 180°, degrees.")
@click.option("--quality-thresholds", type=click.Path(path_type=Path), default=None,
              metavar="FILE.toml",
              help="Thresholds of the verdict: a TOML file with a [quality] table "
                   "(docs/verdict.md; default: the built-in thresholds).")
@click.option("--verbose", is_flag=True,
              help="Print every reason of the verdict, once per repetition, with its advice "
                   "(default: each reason code once and the one next step).")
@click.option("--strict", is_flag=True,
              help="Exit with code 3 and write nothing (no model, no report) when the verdict "
                   "is unreliable.")
@click.option("--bootstrap", "bootstrap_n", type=click.IntRange(min=2), default=None,
              metavar="N", help="Moving-block bootstrap of the fit with N replicates (200 is "
                                "a sensible value): axis cones, intervals, other-basin share.")
@field_option("--block-s", type=click.FloatRange(min=0, min_open=True),
              field=("BootstrapOptions", "block_s"), help="With --bootstrap: block length, s.")
@workers_option
@force_option
def fit(trials, side, map_, output, method, repetitions, constant_fe, constant_aa, search,
        restarts, seed,
        sigma_ps_deg, mu_d_mm, sigma_d_mm, fe_reference, aa_reference, clip_static,
        static_speed_mm_s, static_min_s, report_path, report_figures, admissible, max_range_deg,
        singularity_margin_deg, quality_thresholds, verbose, strict, bootstrap_n, block_s,
        workers, force) -> None:
    """Fit the CMC joint model of one hand from one or two calibration repetitions.

    The verdict on the fit (ok, warning or unreliable, with its reasons, each code once) is
    printed first, and the one next step last in it (--verbose: every reason and its advice).
    """
    from cmcfit.io.thresholds import read_thresholds
    from cmcfit.outputs import is_stdout
    from cmcfit.workflows import fit_spec, fit_to_files

    if len(trials) > 2:
        raise click.UsageError(f"expected one or two repetitions, got {len(trials)}")
    settings = _settings(sigma_ps_deg, mu_d_mm, sigma_d_mm, clip_static, static_speed_mm_s,
                         static_min_s, admissible, max_range_deg, singularity_margin_deg,
                         search, restarts)
    thresholds = read_thresholds(quality_thresholds) if quality_thresholds is not None else None
    spec = build(partial(fit_spec, **settings),
                 {"repetitions": "--repetitions", "method": "--method",
                  "constant_axes": "--constant-fe/--constant-aa"},
                 method=method, repetitions=repetitions, constant_fe=constant_fe,
                 constant_aa=constant_aa, thresholds=thresholds, seed=seed)
    run = fit_to_files(list(trials), output=output, report=report_path,
                       report_figures=report_figures, strict=strict, bootstrap=bootstrap_n,
                       block_s=block_s, workers=workers, side=side, marker_map=map_, spec=spec,
                       seed=seed, fe_reference=fe_reference, aa_reference=aa_reference,
                       on_progress=progress("bootstrap", "replicate"), force=force)
    to_stdout = is_stdout(output)
    verbose = verbose or bool(click.get_current_context().find_root().params.get("verbose"))
    for line in run.summary_lines(verbose=verbose):
        click.echo(line, err=to_stdout)
    if run.refused:
        click.echo("cmcfit: the fit is unreliable and --strict was given: nothing written",
                   err=True)
        sys.exit(3)
    if output is not None and not to_stdout:
        click.echo(f"  wrote {output}")
    if run.report is not None:
        files = run.report
        click.echo(f"  wrote {files.page} ({mb(files.page_bytes)}; {files.plotly_js.name} "
                   f"beside it{f', {len(files.figures)} figures' if files.figures else ''})",
                   err=to_stdout)


def _settings(sigma_ps_deg, mu_d_mm, sigma_d_mm, clip_static, static_speed_mm_s, static_min_s,
              admissible, max_range_deg, singularity_margin_deg, search, restarts) -> dict:
    """The options' dataclasses (:mod:`cmcfit.options`); a bad value names its flag."""
    from cmcfit.options import Admissible, ConditioningOptions, SearchOptions, Weights

    weights = build(Weights, {"sigma_ps_deg": "--sigma-ps-deg", "mu_d_mm": "--mu-d-mm",
                              "sigma_d_mm": "--sigma-d-mm"},
                    sigma_ps_deg=sigma_ps_deg, mu_d_mm=mu_d_mm, sigma_d_mm=sigma_d_mm)
    conditioning = build(ConditioningOptions, {"static_speed_mm_s": "--static-speed-mm-s",
                                               "static_min_s": "--static-min-s"},
                         clip_static=clip_static, static_speed_mm_s=static_speed_mm_s,
                         static_min_s=static_min_s)
    adm = build(Admissible, {"max_range_deg": "--max-range-deg",
                             "singularity_margin_deg": "--singularity-margin-deg"},
                enabled=(admissible == "on"), max_range_deg=max_range_deg,
                singularity_margin_deg=singularity_margin_deg)
    options = build(SearchOptions, {"restarts": "--restarts", "search": "--search"},
                    kind=search, restarts=restarts, admissible=adm)
    return {"weights": weights, "conditioning": conditioning, "options": options}
