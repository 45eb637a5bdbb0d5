"""Progress of long work on a terminal: a bar on standard error, nothing when it is piped."""

from __future__ import annotations

import sys
from typing import Any, TextIO

__all__ = ["Progress", "progress"]


class Progress:
    """A ``(n_done, n_total)`` callback that draws a tqdm bar on ``stream``.

    The bar is made at the first call (when the total is known) and closed when the work is
    done; nothing is drawn before that.
    """

    def __init__(self, label: str, unit: str, stream: TextIO) -> None:
        self.label, self.unit, self.stream = label, unit, stream
        self.bar: Any = None

    def __call__(self, n_done: int, n_total: int) -> None:
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=n_total, desc=self.label, unit=self.unit, file=self.stream,
                            dynamic_ncols=True)
        self.bar.update(n_done - self.bar.n)
        if n_done >= n_total:
            self.close()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def progress(label: str, unit: str, stream: TextIO | None = None) -> Progress | None:
    """A :class:`Progress` when ``stream`` (default standard error) is a terminal, else None
    (piped output stays quiet)."""
    stream = sys.stderr if stream is None else stream
    isatty = getattr(stream, "isatty", None)
    return Progress(label, unit, stream) if isatty is not None and isatty() else None
