"""The user errors survive a process boundary: raised in a worker, they reach the caller as the
same error with the same one-line message (src/cmcfit/errors.py)."""

from __future__ import annotations

import pickle

import pytest

from cmcfit.errors import FitError, InputError, UnreliableError
from cmcfit.executors import map_jobs


@pytest.mark.parametrize("cls", [InputError, FitError, UnreliableError])
@pytest.mark.parametrize("source", ["trial 1.c3d", None])
def test_an_error_pickles_to_the_same_error(cls, source):
    err = cls(source, "no marker named T1\nin the header")
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is cls
    assert (back.source, back.reason, str(back)) == (err.source, err.reason, str(err))
    assert back.exit_code == err.exit_code


def _fails(k: int) -> int:
    if k == 1:
        raise FitError(f"hand{k}.trc", "the thumb barely moves")
    return k


def test_an_error_raised_in_a_worker_process_reaches_the_caller():
    with pytest.raises(FitError, match=r"^hand1\.trc: the thumb barely moves$") as info:
        map_jobs(_fails, [0, 1, 2], workers=2)
    assert info.value.source == "hand1.trc"
