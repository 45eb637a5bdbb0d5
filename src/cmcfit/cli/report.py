"""`cmcfit report`."""

from __future__ import annotations

from pathlib import Path

import click

from cmcfit.cli.params import echo_report, figures_option, force_option, workers_option

__all__ = ["report"]


@click.command()
@click.argument("outdir", type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), default=None,
              metavar="PAGE.html", help="The page to write (default OUTDIR/report.html).")
@figures_option
@workers_option
@force_option
def report(outdir, output, figures, workers, force) -> None:
    """Write the HTML report of a study OUTDIR (the output folder of `cmcfit study`)."""
    from cmcfit.cli.progress import progress
    from cmcfit.outputs import check_outputs, report_outputs
    from cmcfit.report import write_study_report

    page = output if output is not None else outdir / "report.html"
    inputs = [p for pattern in ("*.json", "*.csv", "*.md", "models/*.json")
              for p in outdir.glob(pattern)] if outdir.is_dir() else []
    check_outputs(report_outputs(page, figures="figures" if figures else None, what="-o"),
                  inputs, force=force)
    files = write_study_report(outdir, output=output, figures=figures, workers=workers,
                               on_progress=progress("report", "hand"))
    echo_report(files)
