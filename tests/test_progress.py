"""Progress of long work: ``map_jobs`` reports each result in order without changing it, and
the CLI draws a bar on a terminal and nothing when its output is piped."""

from __future__ import annotations

import io

from cmcfit.cli.progress import Progress, progress
from cmcfit.executors import map_jobs


def _square(x: int) -> int:
    return x * x


def test_map_jobs_reports_every_result_in_order():
    seen = []
    out = map_jobs(_square, range(5), workers=1, on_done=lambda n, t: seen.append((n, t)))
    assert out == [0, 1, 4, 9, 16]
    assert seen == [(1, 5), (2, 5), (3, 5), (4, 5), (5, 5)]


def test_map_jobs_on_a_pool_reports_the_same_and_returns_the_same():
    seen = []
    out = map_jobs(_square, range(4), workers=2, on_done=lambda n, t: seen.append(n))
    assert out == [0, 1, 4, 9] and seen == [1, 2, 3, 4]


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_is_quiet_when_piped():
    assert progress("bootstrap", "chunk", stream=io.StringIO()) is None


def test_progress_draws_a_bar_on_a_terminal_and_closes_it():
    term = _Terminal()
    bar = progress("validate", "hand", stream=term)
    assert isinstance(bar, Progress)
    for k in range(1, 4):
        bar(k, 3)
    text = term.getvalue()
    assert "validate" in text and "3/3" in text
    assert bar.bar is None  # closed at the end
