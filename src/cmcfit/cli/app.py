"""Command-line interface: parse, call the library, write. Nothing else lives here.

User errors (bad files, bad options, data that cannot be fitted) end with a one-line message on
stderr and exit code 2; no output file is left behind. Log warnings (a unit assumed, a file read
as Windows-1252, a small range of motion) are printed to stderr when the command succeeds and
dropped when it fails, so that a failure is one line; ``-v`` shows them (and info) at once.
"""

from __future__ import annotations

import logging
import sys

import click

from cmcfit.cli.angles import angles
from cmcfit.cli.check import check
from cmcfit.cli.demo import demo
from cmcfit.cli.export import export_command
from cmcfit.cli.fit import fit
from cmcfit.cli.markers import markers
from cmcfit.cli.report import report
from cmcfit.cli.sensitivity import sensitivity
from cmcfit.cli.simulate import simulate
from cmcfit.cli.study import study
from cmcfit.cli.validate import validate
from cmcfit.cli.warmup import warmup
from cmcfit.errors import CmcfitError

__all__ = ["cli", "main"]

log = logging.getLogger("cmcfit")
_FORMAT = "%(levelname)s %(name)s: %(message)s"
#: A progress line (the kernel compile): plain, not a warning.
_PROGRESS = "cmcfit: %(message)s"
#: Loggers whose progress records (``extra={"cmcfit_now": True}``, level INFO) are shown.
_PROGRESS_LOGGERS = ("cmcfit.fitting.kernel_cache",)


class _DeferredHandler(logging.Handler):
    """Holds log records until the command ends: shown if it succeeds, dropped if it fails with
    a user error (whose one-line message says what matters)."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        if getattr(record, "cmcfit_now", False):  # progress that cannot wait (kernel compile)
            target = logging.StreamHandler(sys.stderr)
            target.setFormatter(logging.Formatter(_PROGRESS))
            target.handle(record)
            return
        if record.levelno >= logging.WARNING:
            self.records.append(record)

    def finish(self, show: bool) -> None:
        records, self.records = self.records, []
        if show and records:
            target = logging.StreamHandler(sys.stderr)
            target.setFormatter(logging.Formatter(_FORMAT))
            seen: set[tuple[str, str]] = set()
            for record in records:  # each warning once, however often the library logged it
                key = (record.name, record.getMessage())
                if key not in seen:
                    seen.add(key)
                    target.handle(record)


_deferred = _DeferredHandler()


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
        for name in _PROGRESS_LOGGERS:
            logging.getLogger(name).setLevel(logging.INFO)


for _command in (fit, check, angles, export_command, markers, simulate, study, report, demo, validate,
                 sensitivity, warmup):
    cli.add_command(_command)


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
        sys.exit(exc.exit_code)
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
