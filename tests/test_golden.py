"""The numbers of the code before the typed-results restructuring (tests/data/golden/README.md),
within the cross-machine reproducibility contract (docs/reproducibility.md): every reported number
within :class:`cmcfit.reproducibility.Tolerances`, everything else (keys, counts, choices) equal;
and model files read back into the objects that wrote them.

The golden files were written on another machine: compiled floating point differs in its last
bits between CPUs (vector width, FMA contraction, summation order), and the searches' Nelder–Mead,
which compares costs that differ only in those bits near convergence, can take another route
there (other evaluation counts, each restart's end point a little apart). The contract compares
the answer, not the route.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

import pytest

import cmcfit
from cmcfit.fitting.costs import Admissible
from cmcfit.model import FitResult
from cmcfit.reproducibility import compare_models, largest_differences
from cmcfit.simulate import PhantomOptions

GOLDEN = Path(__file__).parent / "data" / "golden"
FILES = sorted(GOLDEN.glob("*.json"))
#: Keys added to the model file since (additive: the exports' marker positions and angle ranges,
#: the admissible set the search ran with, each repetition's feasibility facts and optima, the
#: verdict on the fit, each repetition's segment checks in its conditioning report, the marker
#: map the model was fitted with, the calibrated cone).
ADDED = {"hand_markers_mm", "thumb_markers_mm", "angle_range_deg", "quality", "marker_map",
         "cone"}
ADDED_NESTED = {"admissible", "feasibility", "optima", "segments"}
#: Keys the model file no longer writes: the conditioning's own small-motion thresholds (the
#: verdict's ``min_samples`` and ``min_range_deg`` are the one home of both checks).
REMOVED_NESTED = {"min_rom_deg", "min_samples"}


def _without_added(obj):
    if isinstance(obj, dict):
        return {k: _without_added(v) for k, v in obj.items() if k not in ADDED_NESTED}
    if isinstance(obj, list):
        return [_without_added(v) for v in obj]
    return obj


def _golden(path: Path) -> dict:
    """A golden file without the keys the model file no longer writes (:data:`REMOVED_NESTED`,
    under ``repetitions[i]["conditioning"]``)."""
    data = json.loads(path.read_text())
    for rep in data["repetitions"]:
        cond = rep.get("conditioning") or {}
        for key in REMOVED_NESTED:
            cond.pop(key, None)
    return data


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
    golden = _golden(path)
    new = _without_added(json.loads(json.dumps(result.to_dict())))
    new = {k: v for k, v in new.items() if k not in ADDED}
    assert list(new) == list(golden)  # same keys, same order
    breaches = compare_models(new, golden)
    assert not breaches, [str(b) for b in breaches] + [str(largest_differences(new, golden))]
    assert result.optimizer.options.admissible.enabled is False


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_model_file_reads_back_into_the_same_object(path):
    golden = _golden(path)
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
