"""`cmcfit check`."""

from __future__ import annotations

from pathlib import Path

import click

from cmcfit.cli.params import map_option
from cmcfit.names import SIDES

__all__ = ["check"]


@click.command()
@click.argument("trials", nargs=-1, required=True, type=click.Path(path_type=Path))
@map_option
@click.option("--side", type=click.Choice(SIDES), default=None,
              help="Hand side (default: the protocol file's, else right).")
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object: identifies {fe, aa, ps}, marker_set {ok, reasons}, "
                   "movement, samples, next_step and each trial's own.")
@click.option("--quality-thresholds", type=click.Path(path_type=Path), default=None,
              metavar="FILE.toml",
              help="Thresholds of the checks: a TOML file with a [quality] table "
                   "(docs/verdict.md; default: the built-in thresholds).")
def check(trials, map_, side, as_json, quality_thresholds) -> None:
    """What recordings can identify, before (or instead of) a fit: the marker set, the
    movement, the samples, and one next step (docs/protocol.md)."""
    import json

    from cmcfit.check import check_lines, check_trials
    from cmcfit.io.thresholds import read_thresholds

    thresholds = read_thresholds(quality_thresholds) if quality_thresholds is not None else None
    report = check_trials([str(t) for t in trials], marker_map=map_, side=side,
                          thresholds=thresholds)
    if as_json:
        click.echo(json.dumps(report, allow_nan=False, default=float))
        return
    for line in check_lines(report):
        click.echo(line)
