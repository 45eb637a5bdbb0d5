"""The cross-machine reproducibility contract (docs/reproducibility.md).

Every search method fitted on a small phantom cohort against reference model files written on one
machine (tests/data/reproducibility/make_reference.py): on any other machine, and under
``NUMBA_CPU_NAME=generic`` (``make test-generic``), every reported number within
:class:`cmcfit.reproducibility.Tolerances`, the same verdicts and reason codes. And the
comparison itself: what it lets through and what it catches.
"""

from __future__ import annotations

import copy
import json
import sys
from pathlib import Path

import pytest

from cmcfit.reproducibility import (
    Tolerances,
    compare_models,
    compare_tables,
    largest_differences,
)

DATA = Path(__file__).parent / "data" / "reproducibility"
sys.path.insert(0, str(DATA))
import make_reference

sys.path.pop(0)

CASES = make_reference.CASES


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    folder = tmp_path_factory.mktemp("repro").resolve()
    return folder, make_reference.phantom(folder)


@pytest.mark.parametrize("case", CASES, ids=[make_reference.name(c) for c in CASES])
def test_fit_is_the_reference_within_the_contract(case, cohort):
    folder, data = cohort
    new = make_reference.fit(folder, data, case)
    ref = json.loads((DATA / f"{make_reference.name(case)}.json").read_text())
    assert new["quality"]["verdict"] == ref["quality"]["verdict"]
    assert [r["code"] for r in new["quality"]["reasons"]] == \
        [r["code"] for r in ref["quality"]["reasons"]]
    breaches = compare_models(new, ref)
    assert not breaches, [str(b) for b in breaches] + [str(largest_differences(new, ref))]


# ------------------------------------------------------------------ the comparison itself


def _model() -> dict:
    return json.loads((DATA / "S01_right_anatomy.json").read_text())


def test_a_model_equals_itself_and_the_route_is_not_compared():
    a = _model()
    assert compare_models(a, copy.deepcopy(a)) == []
    b = copy.deepcopy(a)
    b["optimizer"]["evaluations"] += 17
    b["repetitions"][0]["restarts"] = b["repetitions"][0]["restarts"][:1]
    b["repetitions"][0]["search_time_s"] = 99.0
    assert compare_models(b, a) == []
    assert all(d == 0 for d, _, _ in largest_differences(b, a).values())


def _turned(axis, deg):
    import numpy as np
    from scipy.spatial.transform import Rotation

    v = np.asarray(axis, dtype=float)
    perp = np.cross(v, [0.0, 0.0, 1.0] if abs(v[2]) < 0.9 else [1.0, 0.0, 0.0])
    R = Rotation.from_rotvec(np.radians(deg) * perp / np.linalg.norm(perp))
    return R.apply(v).tolist()


def test_axes_within_the_tolerance_pass_and_beyond_it_fail():
    a = _model()
    b = copy.deepcopy(a)
    b["fe_axis"] = _turned(a["fe_axis"], 0.009)
    assert compare_models(b, a) == []
    b["fe_axis"] = _turned(a["fe_axis"], 0.02)
    (breach,) = compare_models(b, a)
    assert breach.path == "/fe_axis" and breach.kind == "axis"
    assert breach.difference == pytest.approx(0.02, rel=1e-6)
    assert "/fe_axis: axis 0.02 °" in str(breach)
    assert compare_models(b, a, Tolerances(axis_deg=0.05)) == []


@pytest.mark.parametrize(("path", "delta", "kind"), [
    (("d_mm",), 0.02, "length"),
    (("skew_deg",), 0.02, "angle"),
    (("rom_deg", "aa"), 0.02, "angle"),
    (("rms_mm",), 0.002, "rms"),
])
def test_each_kind_has_its_tolerance(path, delta, kind):
    a = _model()
    b = copy.deepcopy(a)
    obj = b
    for k in path[:-1]:
        obj = obj[k]
    obj[path[-1]] += 0.4 * delta
    assert compare_models(b, a) == []
    obj[path[-1]] += delta
    (breach,) = compare_models(b, a)
    assert breach.kind == kind and breach.path == "/" + "/".join(path)


def test_costs_are_compared_relative_to_their_total():
    a = _model()
    total = a["cost"]["total"]
    b = copy.deepcopy(a)
    b["cost"]["d"] += 0.5e-6 * total  # a small term moves by a fraction of the total
    assert compare_models(b, a) == []
    b["cost"]["d"] += 2e-6 * total
    (breach,) = compare_models(b, a)
    assert breach.path == "/cost/d" and breach.kind == "cost"
    assert breach.difference == pytest.approx(2.5e-6, rel=1e-6)


def test_verdicts_codes_counts_and_keys_must_be_equal():
    a = _model()
    b = copy.deepcopy(a)
    b["quality"]["verdict"] = "unreliable" if a["quality"]["verdict"] != "unreliable" else "ok"
    assert [x.path for x in compare_models(b, a)] == ["/quality/verdict"]
    b = copy.deepcopy(a)
    b["n_samples"] += 1
    assert [x.path for x in compare_models(b, a)] == ["/n_samples"]
    b = copy.deepcopy(a)
    b["extra"] = 1
    assert [x.path for x in compare_models(b, a)] == [""]
    b = copy.deepcopy(a)
    b["repetitions"] = b["repetitions"][:1]
    assert compare_models(b, a)[0].path == "/repetitions"


def test_a_message_may_differ_in_its_printed_numbers_by_their_last_digit():
    a = {"quality": {"verdict": "warning", "reasons": [
        {"code": "ambiguous", "value": 1.0, "message": "another basin costs 0.9630 (0.88 % more)"}]}}
    b = copy.deepcopy(a)
    b["quality"]["reasons"][0]["message"] = "another basin costs 0.9631 (0.88 % more)"
    assert compare_models(b, a) == []
    b["quality"]["reasons"][0]["message"] = "another basin costs 0.9633 (0.88 % more)"
    assert compare_models(b, a)[0].path == "/quality/reasons[0]/message"
    b["quality"]["reasons"][0]["message"] = "another basin costs 0.963 (0.88 % more)"
    assert compare_models(b, a)  # another precision is another text


def test_tables_equal_to_their_printed_precision():
    old = "subject,side,d_mm,verdict\nS01,right,4.65,ok\nS02,left,3.20,warning\n"
    assert compare_tables(old, old) == []
    assert compare_tables(old.replace("4.65", "4.66"), old) == []  # a rounding boundary
    assert compare_tables(old.replace("4.65", "4.67"), old) == [
        "table row 2 cell 3: '4.67' against '4.65'"]
    assert compare_tables(old.replace("warning", "ok"), old, name="hands.csv") == [
        "hands.csv row 3 cell 4: 'ok' against 'warning'"]
    assert compare_tables(old + "S03,right,1.00,ok\n", old) == ["table: 4 rows against 3"]
    md = "| approach | FE (°) |\n| --- | --- |\n| anatomy | 9.1 |\n"
    assert compare_tables(md.replace("9.1", "9.2"), md) == []
    assert compare_tables(md.replace("9.1", "9.3"), md) == [
        "table row 3 cell 2: '9.3' against '9.1'"]


def test_the_anatomy_cost_of_a_reconstruction_fit_has_the_first_order_tolerance():
    """A fit that minimised the reconstruction error evaluates the anatomy cost away from its
    stationary point: its terms move to first order with the axes."""
    a = json.loads((DATA / "S01_left_recon2.json").read_text())
    b = copy.deepcopy(a)
    b["cost"]["ps"] += 5e-6 * a["cost"]["total"]
    assert compare_models(b, a) == []
    assert [x.path for x in compare_models(b, a, Tolerances(evaluated_cost_rel=1e-6))] == \
        ["/cost/ps"]
    b["objective"]["value"] *= 1 + 5e-6  # what it minimised keeps the tight tolerance
    assert [x.path for x in compare_models(b, a)] == ["/objective/value"]
    anatomy = _model()
    c = copy.deepcopy(anatomy)
    c["cost"]["ps"] += 5e-6 * anatomy["cost"]["total"]
    assert [x.path for x in compare_models(c, anatomy)] == ["/cost/ps"]


def test_full_precision_cells_are_compared_by_their_columns_kind():
    old = ("subject,side,method,fe_x,d_mm,rms_mm,cost_total,cost_ps\n"
           "S01,right,anatomy,-0.46980094799245015,2.9174853133290823,2.316008071846959,"
           "2.807166589961369,0.5598374428205793\n")
    assert compare_tables(old, old) == []
    near = old.replace("-0.46980094799245015", "-0.46980104799245015")  # 1e-7 rad
    near = near.replace("2.9174853133290823", "2.9174953133290823")  # 1e-5 mm
    near = near.replace("0.5598374428205793", "0.5598384428205793")  # 3.6e-7 of the total
    assert compare_tables(near, old) == []
    far = old.replace("2.9174853133290823", "2.9374853133290823")  # 0.02 mm
    assert compare_tables(far, old) == [("table row 2 cell 5: '2.9374853133290823' against "
                                         "'2.9174853133290823'")]
    far = old.replace("0.5598374428205793", "0.5598574428205793")  # 7.1e-6 of the total
    assert len(compare_tables(far, old)) == 1
    assert compare_tables(far.replace("anatomy", "recon2"), old.replace("anatomy", "recon2")) \
        == []  # the anatomy terms of a reconstruction fit: first order


def test_keys_added_since_the_reference_are_tolerated_only_when_it_lacks_them():
    a = {"quality": {"verdict": "ok", "reasons": []}, "d_mm": 1.0}
    b = copy.deepcopy(a)
    b["quality"]["next_step"] = "none"
    b["marker_map"] = {"labels": {}}
    assert compare_models(b, a) == []
    c = copy.deepcopy(b)
    c["quality"]["next_step"] = "record again"
    assert [x.path for x in compare_models(c, b)] == ["/quality/next_step"]
    b["quality"]["extra"] = 1
    assert compare_models(b, a)[0].path == "/quality"
