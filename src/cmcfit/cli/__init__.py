"""The ``cmcfit`` command-line tool: one module per command (:mod:`cmcfit.cli.fit`, ...), each of
which parses its options, calls one library function and prints; :mod:`cmcfit.cli.app` holds the
group, the log handling and :func:`main`, the console script's entry point; what the commands
share is in :mod:`cmcfit.cli.params`."""

from __future__ import annotations

from cmcfit.cli.app import cli, main

__all__ = ["cli", "main"]
