"""Marker maps: --map strings, TOML protocol files, and applying a map to a trial."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cmcfit.errors import InputError
from cmcfit.io import SEGMENT_MARKERS, MarkerMap, Trial, resolve_map

LAB = {"H1": "RMC3B", "H2": "RMC3H", "H3": "RMC2H", "T1": "RMC1BR", "T2": "RMC1HR", "T3": "RMC1HU"}
PROTOCOL = """\
name = "lab protocol"
side = "Left"

[markers]
H1 = "RMC3B"
H2 = "RMC3H"
H3 = "RMC2H"
T1 = "RMC1BR"
T2 = "RMC1HR"
T3 = "RMC1HU"

[reference]
fe_axis = [0, 0, 2]
aa_axis = [1.0, 1.0, 0.0]
"""


def _toml(tmp_path: Path, text: str, name: str = "protocol.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _trial(labels, n: int = 4, source: str = "walk.c3d") -> Trial:
    markers = np.arange(n * len(labels) * 3, dtype=float).reshape(n, len(labels), 3)
    return Trial(markers, tuple(labels), rate_hz=100.0, source=source)


def test_default_is_identity():
    mm = MarkerMap.default()
    assert mm.labels == {name: name for name in SEGMENT_MARKERS}
    assert list(mm.labels) == list(SEGMENT_MARKERS)
    assert mm.side is None and mm.fe_reference is None and mm.aa_reference is None
    assert mm.file_labels == SEGMENT_MARKERS


def test_from_string_full_and_partial():
    text = ",".join(f"{k}={v}" for k, v in LAB.items())
    assert MarkerMap.from_string(text).labels == LAB
    mm = MarkerMap.from_string(" t1 = RMC1BR ,H3=RMC2H, ")
    assert mm.labels == {
        "H1": "H1",
        "H2": "H2",
        "H3": "RMC2H",
        "T1": "RMC1BR",
        "T2": "T2",
        "T3": "T3",
    }
    assert list(mm.labels) == list(SEGMENT_MARKERS)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "empty marker map ''"),
        (" , ", r"empty marker map ' , '"),
        ("H1", r"--map: malformed pair 'H1' in 'H1'; expected NAME=LABEL"),
        ("H1=A,T2", r"malformed pair 'T2' in 'H1=A,T2'"),
        ("H1=", r"malformed pair 'H1=' in 'H1='"),
        ("=A", r"malformed pair '=A'"),
        ("H1=A=B", r"malformed pair 'H1=A=B'"),
        ("H4=A", r"--map: unknown protocol marker 'H4' in 'H4=A' \(expected H1, H2, H3, T1"),
        ("H1=A,h1=B", r"H1 is given twice in 'H1=A,h1=B'"),
        ("H1=A,H2=A", r"file label 'A' is given for both H1 and H2 in 'H1=A,H2=A'"),
        ("H1=H2", r"file label 'H2' is given for both H1 and H2 in 'H1=H2'"),
    ],
)
def test_from_string_errors(text, match):
    with pytest.raises(InputError, match=match):
        MarkerMap.from_string(text)


def test_from_toml(tmp_path):
    mm = MarkerMap.from_toml(_toml(tmp_path, PROTOCOL))
    assert mm.labels == LAB
    assert mm.side == "left"
    assert mm.fe_reference == (0.0, 0.0, 1.0)
    np.testing.assert_allclose(mm.aa_reference, [2**-0.5, 2**-0.5, 0.0])
    assert mm.source == str(tmp_path / "protocol.toml")


def test_from_toml_minimal_and_partial(tmp_path):
    mm = MarkerMap.from_toml(_toml(tmp_path, '[markers]\nT3 = "RMC1HU"\n'))
    assert mm.labels["T3"] == "RMC1HU" and mm.labels["H1"] == "H1"
    assert mm.side is None and mm.fe_reference is None


def test_from_toml_unknown_top_level_key_is_logged(tmp_path, caplog):
    MarkerMap.from_toml(_toml(tmp_path, 'sdie = "left"\n[markers]\nH1 = "A"\n'))
    assert "ignoring unknown protocol keys: sdie" in caplog.text


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("side = \n", r"protocol.toml: not valid TOML \("),
        ('side = "left"\n', r"protocol.toml: no \[markers\] table"),
        ("markers = 3\n", r"no \[markers\] table"),
        ('[markers]\nH7 = "A"\n', r"unknown protocol marker 'H7'"),
        ("[markers]\nH1 = 3\n", r"marker H1 needs a non-empty file label, got 3"),
        ('[markers]\nH1 = " "\n', r"marker H1 needs a non-empty file label"),
        ('[markers]\nH1 = "A"\nH2 = "A"\n', r"file label 'A' is given for both H1 and H2"),
        ('side = "both"\n[markers]\nH1 = "A"\n', r"side must be 'right' or 'left', got 'both'"),
        ('side = 1\n[markers]\nH1 = "A"\n', r"side must be 'right' or 'left', got 1"),
        ('reference = 1\n[markers]\nH1 = "A"\n', r"'reference' must be a table"),
        ('[markers]\nH1 = "A"\n[reference]\nfe = [0, 0, 1]\n', r"unknown key 'fe' in \[reference"),
        ('[markers]\nH1 = "A"\n[reference]\nfe_axis = [0, 1]\n', r"fe_axis must be 3 numbers"),
        ('[markers]\nH1 = "A"\n[reference]\naa_axis = "up"\n', r"aa_axis must be 3 numbers"),
        ('[markers]\nH1 = "A"\n[reference]\naa_axis = [0, 0, 0]\n', r"aa_axis must be a finite"),
        ('[markers]\nH1 = "A"\n[reference]\nfe_axis = [0, "a", 0]\n', "fe_axis must be 3 num"),
    ],
)
def test_from_toml_errors(tmp_path, text, match):
    with pytest.raises(InputError, match=match):
        MarkerMap.from_toml(_toml(tmp_path, text))


def test_from_toml_file_errors(tmp_path):
    with pytest.raises(InputError, match="missing.toml: file does not exist"):
        MarkerMap.from_toml(tmp_path / "missing.toml")
    (tmp_path / "empty.toml").write_bytes(b"")
    with pytest.raises(InputError, match="empty.toml: file is empty"):
        MarkerMap.from_toml(tmp_path / "empty.toml")
    (tmp_path / "latin.toml").write_bytes('[markers]\nH1 = "é"\n'.encode("latin-1"))
    with pytest.raises(InputError, match="latin.toml: not UTF-8 text"):
        MarkerMap.from_toml(tmp_path / "latin.toml")


def test_resolve_map(tmp_path):
    assert resolve_map(None) == MarkerMap.default()
    mm = MarkerMap.from_string("H1=A")
    assert resolve_map(mm) is mm
    assert resolve_map("H1=A") == mm
    path = _toml(tmp_path, PROTOCOL, name="lab.TOML")
    assert resolve_map(path).labels == LAB
    assert resolve_map(str(path)).labels == LAB
    with pytest.raises(InputError, match="nothing.toml: file does not exist"):
        resolve_map(str(tmp_path / "nothing.toml"))
    with pytest.raises(InputError, match="'RMC3B' is neither NAME=LABEL pairs"):
        resolve_map("RMC3B")
    with pytest.raises(InputError, match="expected a marker map string or path, got 3"):
        resolve_map(3)


def test_equality_and_hash():
    a = MarkerMap.from_string("H1=A")
    b = MarkerMap({"H1": "A"})
    assert a == b and hash(a) == hash(b)
    assert a != MarkerMap.default()
    assert len({a, b, MarkerMap.default()}) == 2


def test_apply_order_and_extra_markers():
    labels = ["EXTRA", *reversed(list(LAB.values())), "OTHER"]
    trial = _trial(labels)
    out = MarkerMap(LAB).apply(trial)
    assert out.shape == (4, 6, 3)
    for i, name in enumerate(SEGMENT_MARKERS):
        np.testing.assert_array_equal(out[:, i], trial.marker(LAB[name]))
    out[0, 0, 0] = -1.0  # a new array: the trial stays untouched
    assert trial.marker(LAB["H1"])[0, 0] != -1.0


def test_apply_default_map():
    trial = _trial(list(SEGMENT_MARKERS))
    np.testing.assert_array_equal(MarkerMap.default().apply(trial), trial.markers)


def test_apply_missing_label():
    labels = [v for k, v in LAB.items() if k != "T2"]
    with pytest.raises(
        InputError,
        match=r"^walk.c3d: protocol marker T2 is mapped to label 'RMC1HR', which is not in the "
        r"file \(labels: RMC3B, RMC3H",
    ):
        MarkerMap(LAB).apply(_trial(labels))


def test_apply_repeated_label():
    labels = [*LAB.values(), "RMC3H"]
    with pytest.raises(
        InputError,
        match=r"^walk.c3d: protocol marker H2 is mapped to label 'RMC3H', which appears 2 times "
        r"in the file \(markers 2, 7\); pick one in the map, e.g. H2=RMC3H#2 for the last "
        r"\(occurrences count from 1\)$",
    ):
        MarkerMap(LAB).apply(_trial(labels))


@pytest.mark.parametrize(("selector", "column"), [("RMC3H#1", 1), ("RMC3H#2", 6)])
def test_apply_picks_an_occurrence(selector, column):
    trial = _trial([*LAB.values(), "RMC3H"])
    got = MarkerMap({**LAB, "H2": selector}).apply(trial)
    np.testing.assert_array_equal(got[:, 1], trial.markers[:, column])
    assert MarkerMap({**LAB, "H2": selector}).indices(trial) == [0, column, 2, 3, 4, 5]


def test_occurrence_out_of_range():
    trial = _trial([*LAB.values(), "RMC3H"])
    with pytest.raises(
        InputError,
        match=r"^walk.c3d: protocol marker H2: 'RMC3H#3' asks for occurrence 3 of label "
        r"'RMC3H', which appears 2 times \(occurrences count from 1\)$",
    ):
        MarkerMap({**LAB, "H2": "RMC3H#3"}).apply(trial)
    with pytest.raises(InputError, match="asks for occurrence 0 of label 'RMC3H'"):
        MarkerMap({**LAB, "H2": "RMC3H#0"}).apply(trial)


def test_literal_hash_label_wins_and_unknown_base_is_missing():
    trial = _trial([*list(LAB.values())[:5], "M#2"])
    np.testing.assert_array_equal(
        MarkerMap({**LAB, "T3": "M#2"}).apply(trial)[:, 5], trial.markers[:, 5]
    )
    with pytest.raises(InputError, match="mapped to label 'Q#2', which is not in the file"):
        MarkerMap({**LAB, "T3": "Q#2"}).apply(trial)


def test_two_names_resolving_to_one_marker():
    """'RMC3H#1' (the first of one) and 'RMC3H' both find marker 2."""
    trial = _trial(list(LAB.values()))
    with pytest.raises(
        InputError, match=r"protocol markers H2 and H3 both resolve to marker 2 \('RMC3H'\)"
    ):
        MarkerMap({**LAB, "H2": "RMC3H#1", "H3": "RMC3H"}).apply(trial)


def test_trial_selectors_and_find():
    trial = _trial(["A", "B", "A", "C", "A"])
    assert trial.selectors == ("A#1", "B", "A#2", "C", "A#3")
    assert [trial.find(s) for s in trial.selectors] == [0, 1, 2, 3, 4]
    with pytest.raises(
        InputError,
        match=r"walk.c3d: marker label 'A' appears 3 times \(markers 1, 3, 5\); refusing to "
        r"guess which: name one as A#1 to A#3",
    ):
        trial.marker("A")
    with pytest.raises(InputError, match=r"name one as B#1 or B#2"):
        _trial(["B", "B"]).find("B")
    with pytest.raises(InputError, match=r"no marker labelled 'Z' \(labels: A, B, A, C, A\)"):
        trial.find("Z")


def test_long_label_lists_are_shortened():
    trial = _trial([f"M{i}" for i in range(300)], n=1)
    with pytest.raises(InputError, match=r"labels: M0, M1, .*, M23, \.\.\. \(300 in all\); "
                                         r"`cmcfit markers .*` lists them with a proposed map\)$"):
        MarkerMap.default().apply(trial)


# -- presets -----------------------------------------------------------------------------------


def test_presets_match_the_phantom():
    from cmcfit.simulate import VICON_LABELS, marker_map_for

    for side in ("right", "left"):
        mm = MarkerMap.preset(f"vicon-{side}")
        assert mm.labels == marker_map_for(side)
        assert mm.side == side
        assert mm.source == f"preset:vicon-{side}"
        assert all(v[1:] == VICON_LABELS[k] for k, v in mm.labels.items())
    assert MarkerMap.preset("default") == MarkerMap.default()


@pytest.mark.parametrize("spec", ["preset:vicon-right", " PRESET:Vicon-Right "])
def test_preset_spellings(spec):
    for mm in (resolve_map(spec), MarkerMap.preset(spec), MarkerMap.preset("vicon-right")):
        assert mm.labels["H1"] == "RMC3B" and mm.side == "right"


def test_unknown_preset():
    with pytest.raises(
        InputError,
        match=r"^--map: unknown marker preset 'preset:vicon' \(presets: default, vicon-right, "
        r"vicon-left, qualisys-heidelberg\)$",
    ):
        resolve_map("preset:vicon")


def test_direct_construction_is_checked():
    with pytest.raises(InputError, match="unknown protocol marker 'X1'"):
        MarkerMap({"X1": "A"})
    with pytest.raises(InputError, match="side must be"):
        MarkerMap({}, side="up")
    assert MarkerMap({}, side=" RIGHT ").side == "right"
