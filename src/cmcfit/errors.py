"""Exceptions raised by cmcfit.

Every error a user can cause (a bad file, a bad option, data that cannot be fitted) is a
:class:`CmcfitError`. The command-line interface turns it into a one-line message and exit code 2;
anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["CmcfitError", "InputError", "FitError"]


class CmcfitError(Exception):
    """Base class of the errors a user can cause."""


class InputError(CmcfitError):
    """A marker file or model file that cannot be used.

    Parameters
    ----------
    source : str or Path or None
        The file (or other source) the problem is in; quoted first in the message.
    message : str
        What is wrong, in one line.
    """

    def __init__(self, source: str | Path | None, message: str) -> None:
        self.source = None if source is None else str(source)
        self.reason = message
        super().__init__(f"{self.source}: {message}" if self.source else message)


class FitError(InputError):
    """Data that reads fine but cannot give a joint model (too few samples, degenerate motion)."""
