"""Exceptions raised by cmcfit.

Every error a user can cause (a bad file, a bad option, data that cannot be fitted) is a
:class:`CmcfitError`. The command-line interface turns it into a one-line message and exit code 2;
anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import os

__all__ = ["CmcfitError", "FitError", "InputError", "UnreliableError", "one_line"]

#: Characters that would break a message over lines, and how a message shows them.
_LINE_BREAKS = str.maketrans({
    "\n": "\\n", "\r": "\\r", "\x0b": "\\x0b", "\x0c": "\\x0c", "\x1c": "\\x1c",
    "\x1d": "\\x1d", "\x1e": "\\x1e", "\x85": "\\x85", "\u2028": "\\u2028",
    "\u2029": "\\u2029",
})


def one_line(text: str) -> str:
    """``text`` with every line-breaking character escaped (``\\n`` for a newline, ...)."""
    return text.translate(_LINE_BREAKS)


class CmcfitError(Exception):
    """Base class of the errors a user can cause."""

    #: Exit code of the command line for this error.
    exit_code = 2


class InputError(CmcfitError):
    """A marker file or model file that cannot be used.

    Parameters
    ----------
    source : str or Path or None
        The file (or other source) the problem is in; quoted first in the message.
    message : str
        What is wrong, in one line (line breaks in it, or in the file name, are escaped so
        that the message stays one line whatever a file holds).
    """

    def __init__(self, source: str | os.PathLike | None, message: str) -> None:
        self.source = None if source is None else str(source)
        self.reason = one_line(str(message))
        where = one_line(self.source) if self.source else None
        super().__init__(f"{where}: {self.reason}" if where else self.reason)

    def __reduce__(self):
        # Rebuilt from (source, reason), not from the formatted message in ``args``: an error
        # raised in a worker process reaches the caller as the same error (a process pool
        # pickles it; the default would call ``__init__`` with one argument and break the pool).
        return type(self), (self.source, self.reason)


class FitError(InputError):
    """Data that reads fine but cannot give a joint model (too few samples, degenerate motion)."""


class UnreliableError(InputError):
    """A model whose verdict is ``unreliable`` given where only a trusted one goes (an export
    without ``allow_unreliable``); the command line exits with code 3."""

    exit_code = 3
