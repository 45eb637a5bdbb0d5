"""`cmcfit markers`."""

from __future__ import annotations

from pathlib import Path

import click

__all__ = ["markers"]


@click.command()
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
        if proposal.get("frame"):
            click.echo(f"  frame: {proposal['frame']}")
        for warning in proposal["warnings"]:
            click.echo(f"  warning: {warning}")
