"""The numbers of the code before the typed-results restructuring (tests/data/golden/README.md):
every float within 1e-12 relative, everything else equal; and model files read back into the
objects that wrote them.

Floats are compared to 1e-12, not bit for bit: the compiled kernel's arctangent takes two
divisions where it took three (fitting/kernels.py), which moves some angles by an ulp and so the
last bits of the costs built on them (the fits themselves, the axes, the searches' paths and
evaluation counts, are the same).
"""

from __future__ import annotations

import json
import math
from functools import cache
from pathlib import Path

import pytest

import cmcfit
from cmcfit.fitting.costs import Admissible
from cmcfit.model import FitResult
from cmcfit.simulate import PhantomOptions

GOLDEN = Path(__file__).parent / "data" / "golden"
FILES = sorted(GOLDEN.glob("*.json"))
#: Keys that are not results: wall times, the process, where the trials were.
NOT_RESULTS = {"elapsed_s", "search_time_s", "source"}
#: Relative tolerance of a float against the golden file (the kernel's last bits; the 2-DOF RMS
#: is also a sum the kernel reassociates, fastmath).
REL = 1e-12
#: Keys added to the model file since (additive: the exports' marker positions and angle ranges,
#: the admissible set the search ran with, each repetition's feasibility facts and optima, the
#: verdict on the fit, each repetition's segment checks in its conditioning report).
ADDED = {"hand_markers_mm", "thumb_markers_mm", "angle_range_deg", "quality"}
ADDED_NESTED = {"admissible", "feasibility", "optima", "segments"}


def _without_added(obj):
    if isinstance(obj, dict):
        return {k: _without_added(v) for k, v in obj.items() if k not in ADDED_NESTED}
    if isinstance(obj, list):
        return [_without_added(v) for v in obj]
    return obj


def _strip(obj):
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in NOT_RESULTS}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _assert_same(new, old, path="") -> None:
    """``new`` equals ``old`` key for key and item for item, floats within :data:`REL`."""
    if isinstance(old, float) or isinstance(new, float):
        assert isinstance(new, (int, float)) and isinstance(old, (int, float)), path
        assert math.isclose(new, old, rel_tol=REL, abs_tol=0.0), (path, new, old)
    elif isinstance(old, dict):
        assert isinstance(new, dict) and list(new) == list(old), path
        for k in old:
            _assert_same(new[k], old[k], f"{path}/{k}")
    elif isinstance(old, list):
        assert isinstance(new, list) and len(new) == len(old), path
        for i, (a, b) in enumerate(zip(new, old)):
            _assert_same(a, b, f"{path}[{i}]")
    else:
        assert new == old, (path, new, old)


@cache
def _phantom(tmp: Path) -> dict:
    return cmcfit.simulate_cohort(tmp, n_subjects=1, seed=5,
                                  options=PhantomOptions(n_samples=1200))


@pytest.fixture(scope="module")
def phantom(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("golden")
    return tmp, {h["side"]: h for h in _phantom(tmp)["hands"]}


def _case(path: Path) -> tuple[str, str, str]:
    side, method, search = path.stem.split("_")
    return side, method, search


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_fit_equals_the_pre_change_code(path, phantom):
    data, hands = phantom
    side, method, search = _case(path)
    hand = hands[side]
    # the golden files are the literal published problem (before the admissible set existed)
    literal = cmcfit.SearchOptions(kind=search, restarts=3,
                                   admissible=Admissible(enabled=False))
    result = cmcfit.fit_hand([data / t for t in hand["trials"]],
                             marker_map=data / f"protocol_{side}.toml", method=method,
                             options=literal, seed=11)
    golden = json.loads(path.read_text())
    new = _without_added(json.loads(json.dumps(result.to_dict())))
    assert [k for k in new if k not in ADDED] == list(golden)  # same keys, same order
    _assert_same(_strip({k: v for k, v in new.items() if k not in ADDED}), _strip(golden))
    assert result.optimizer.options.admissible.enabled is False


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_model_file_reads_back_into_the_same_object(path):
    golden = json.loads(path.read_text())
    result = FitResult.from_dict(golden, source=str(path))
    # a file from before the admissible set reads as the literal problem, which then is written
    assert result.optimizer.options.admissible == Admissible(enabled=False)
    assert _without_added(result.to_dict()) == golden
    assert FitResult.from_dict(result.to_dict()) == result
    assert result.optimizer.options.kind == golden["optimizer"]["search"]
    assert [r.cost for r in result.repetitions[0].restarts] == \
        [r["cost"] for r in golden["repetitions"][0]["restarts"]]
    assert result.cross_validation.choice == golden["cross_validation"]["choice"]
    assert len(repr(result)) < 1000
    assert result.model.side in repr(result)
