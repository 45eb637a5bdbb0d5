"""Files as labs write them: the Heidelberg Qualisys text export, Motive CSV, (0, 0, 0) gaps,
hand marker sets and least-squares segment frames."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from cmcfit.cli import cli
from cmcfit.errors import InputError
from cmcfit.fitting.motion import relative_motion
from cmcfit.frames import fit_rigid, fitted_axis_markers, tcs_from_markers
from cmcfit.io import MarkerMap, Trial, describe, read_trial, resolve_map, write_trial
from cmcfit.io.markersets import propose

DATA = Path(__file__).resolve().parents[1] / "data"
HEIDELBERG = sorted((DATA / "heidelberg").glob("Thumb_*.csv"))
HEIDELBERG_LABELS = [
    "FT1", "FT2", "FT3", "FT4", "FT5", "DP2", "DP3", "DP4", "DP5", "PP2", "PP3", "PP4", "PP5",
    "IP", "MP1", "MP2", "MP3", "MP4", "MP5", "CMC1", "CMC2", "CMC5", "RS", "US", "EM", "EL",
]


def _rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


# -- the Heidelberg Qualisys text export --------------------------------------------------------


@pytest.mark.parametrize("path", HEIDELBERG, ids=[p.name for p in HEIDELBERG])
def test_heidelberg_read_as_it_is(path):
    trial = read_trial(path)
    assert list(trial.labels) == HEIDELBERG_LABELS
    assert trial.rate_hz == pytest.approx(150.0, rel=1e-5)
    assert trial.units == "mm" and trial.format == "csv"
    first = path.read_text().splitlines()[1].split("\t")
    assert trial.time_s[0] == float(first[1])
    np.testing.assert_array_equal(trial.markers[0].ravel(), [float(c) for c in first[2:]])


@pytest.mark.slow
@pytest.mark.parametrize("movement", ["abduction", "flexion"])
def test_heidelberg_fit_native_equals_fit_after_trc_conversion(tmp_path, movement):
    """Same numbers read natively as after converting the trials to TRC."""
    from cmcfit.api import fit_hand

    native = [DATA / "heidelberg" / f"Thumb_{movement}_trial{k}.csv" for k in (0, 1)]
    converted = []
    for path in native:
        out = tmp_path / (path.stem + ".trc")
        write_trial(out, read_trial(path))
        converted.append(out)
        a, b = read_trial(path), read_trial(out)
        np.testing.assert_array_equal(a.markers, b.markers)
        np.testing.assert_array_equal(a.time_s, b.time_s)
        assert a.rate_hz == b.rate_hz
    mm = "preset:qualisys-heidelberg"
    one = fit_hand(native, marker_map=mm).model.to_dict()
    two = fit_hand(converted, marker_map=mm).model.to_dict()
    assert json.dumps(one, sort_keys=True) == json.dumps(two, sort_keys=True)


def test_heidelberg_map_is_proposed_with_the_borrowed_marker_warning():
    info = describe(read_trial(HEIDELBERG[0]))
    (proposal,) = info["proposed_maps"]
    assert proposal["map"] == "preset:qualisys-heidelberg"
    assert proposal["labels"] == {"H1": "CMC2", "H2": "MP2", "H3": "MP3", "T1": "CMC1",
                                  "T2": "MP1", "T3": "IP"}
    (warning,) = proposal["warnings"]
    assert "'IP', which sits on the thumb proximal phalanx, not on the thumb metacarpal" in warning
    result = CliRunner().invoke(cli, ["markers", str(HEIDELBERG[0])])
    assert result.exit_code == 0, result.output
    assert "proposed map: --map preset:qualisys-heidelberg" in result.output


def test_applying_the_heidelberg_map_says_so(caplog):
    caplog.set_level(logging.INFO, logger="cmcfit.io.markermap")  # info: the verdict says it
    trial = read_trial(HEIDELBERG[0])
    markers = MarkerMap.preset("qualisys-heidelberg").apply(trial)
    assert markers.shape == (trial.n_samples, 6, 3)
    assert "the thumb segment uses marker 'IP'" in caplog.text


# -- exact (0, 0, 0) triples ----------------------------------------------------------------------


def _heidelberg_like_with_zeros(tmp_path: Path) -> Path:
    lines = HEIDELBERG[2].read_text().splitlines()[:6]
    cells = lines[3].split("\t")
    at = 2 + 3 * HEIDELBERG_LABELS.index("IP")
    cells[at : at + 3] = ["0", "0", "0"]
    lines[3] = "\t".join(cells)
    path = tmp_path / "zeros.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_zero_triples_are_gaps_and_counted(tmp_path):
    path = _heidelberg_like_with_zeros(tmp_path)
    k = HEIDELBERG_LABELS.index("IP")
    trial = read_trial(path)
    assert np.isnan(trial.markers[2, k]).all()
    assert trial.meta["zero_gaps"] == 1
    kept = read_trial(path, zero_is_gap=False)
    np.testing.assert_array_equal(kept.markers[2, k], [0.0, 0.0, 0.0])
    assert kept.meta["zero_gaps"] == 0
    result = CliRunner().invoke(cli, ["markers", str(path), "--json"])
    assert json.loads(result.output)["zero_gaps"] == 1
    result = CliRunner().invoke(cli, ["markers", str(path)])
    assert "1 marker samples at exactly (0, 0, 0) read as gaps" in result.output
    result = CliRunner().invoke(cli, ["markers", str(path), "--json", "--no-zero-gaps"])
    assert json.loads(result.output)["zero_gaps"] == 0


@pytest.mark.parametrize("suffix", [".trc", ".csv", ".tsv", ".c3d"])
def test_zero_triples_are_gaps_in_every_format(tmp_path, suffix):
    markers = np.arange(4 * 2 * 3, dtype=float).reshape(4, 2, 3) + 1.0
    markers[1, 0] = 0.0
    markers[2, 1, 0] = 0.0  # one zero coordinate is data
    path = tmp_path / f"t{suffix}"
    write_trial(path, Trial(markers=markers, labels=("A", "B"), rate_hz=100.0))
    trial = read_trial(path)
    assert np.isnan(trial.markers[1, 0]).all() and trial.meta["zero_gaps"] == 1
    assert trial.markers[2, 1, 0] == 0.0
    np.testing.assert_array_equal(read_trial(path, zero_is_gap=False).markers, markers)


# -- OptiTrack Motive CSV ---------------------------------------------------------------------------


def test_motive_csv_multi_row_header():
    trial = read_trial(DATA / "csv" / "motive.csv")
    assert trial.labels == ("Hand:CMC2", "Hand:MP2", "Hand:MP3", "Hand:CMC1", "Hand:MP1",
                            "Hand:IP", "Unlabeled 1001")
    assert trial.rate_hz == 120.0 and trial.units == "Centimeters"
    np.testing.assert_allclose(trial.markers[:, 0, 0], 10.0 + np.arange(5), atol=1e-9)
    np.testing.assert_allclose(trial.markers[0, 0], [10.0, 20.0, 30.0])
    assert np.isnan(trial.markers[2, 5]).all()  # blank cells
    assert np.isnan(trial.markers[3, 6]).all()  # 0,0,0
    assert trial.meta["zero_gaps"] == 1 and trial.meta["layout"] == "motive"
    np.testing.assert_allclose(trial.time_s, np.arange(5) / 120, atol=1e-6)
    # the asset prefix resolves through the usual map rule
    (proposal,) = propose(trial)
    assert proposal.option.startswith("H1=Hand:CMC2,")
    assert resolve_map(proposal.option).apply(trial).shape == (5, 6, 3)


def test_motive_csv_without_measured_markers_is_refused(tmp_path):
    text = (DATA / "csv" / "motive.csv").read_text().replace(",Marker", ",Rigid Body Marker")
    path = tmp_path / "rb.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=r"rb\.csv: Motive CSV holds no measured markers "
                                         r"\(type 'Marker'; found Rigid Body, Rigid Body Marker\)"):
        read_trial(path)


def test_motive_csv_without_frame_row_is_refused(tmp_path):
    lines = (DATA / "csv" / "motive.csv").read_text().splitlines()
    path = tmp_path / "cut.csv"
    path.write_text("\n".join(lines[:5]) + "\n")
    with pytest.raises(InputError, match=r"cut\.csv: Motive CSV without a 'Frame,Time,\.\.\.'"):
        read_trial(path)


# -- least-squares segment frames -------------------------------------------------------------------


def test_fit_rigid_recovers_a_rigid_motion_and_handles_gaps():
    rng = np.random.default_rng(3)
    ref = rng.normal(scale=20.0, size=(5, 3))
    R = np.stack([_rotation(rng) for _ in range(50)])
    t = rng.normal(scale=100.0, size=(50, 3))
    pts = np.einsum("nij,mj->nmi", R, ref) + t[:, None, :]
    pts[7, [0, 3]] = np.nan  # three left: still a pose
    pts[8, [0, 1, 2]] = np.nan  # two left: none
    R_fit, t_fit, ok, rms = fit_rigid(ref, pts)
    assert ok.sum() == 49 and not ok[8]
    np.testing.assert_allclose(R_fit[ok], R[ok], atol=1e-9)
    np.testing.assert_allclose(t_fit[ok], t[ok], atol=1e-7)
    assert np.nanmax(rms) < 1e-9
    assert np.linalg.det(R_fit[ok]) == pytest.approx(np.ones(49))


def test_fit_rigid_is_a_rotation_for_a_mirrored_cloud():
    """The determinant fix: a reflected cloud gets a proper rotation and a residual."""
    ref = np.array([[0.0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 10]])
    R, _, ok, rms = fit_rigid(ref, (ref * [1, 1, -1])[None])
    assert ok[0] and np.linalg.det(R[0]) == pytest.approx(1.0) and rms[0] > 1.0


def _cluster_trial(rng, noise_mm: float) -> tuple[Trial, np.ndarray]:
    """Six protocol markers plus a fourth thumb marker T4 on the same rigid body."""
    from cmcfit.simulate import PhantomOptions, random_hand, simulate_repetition

    trial, _ = simulate_repetition(random_hand(rng), rng, PhantomOptions(n_samples=400, noise_mm=0.0, sta_mm=0.0),
                                   side="right")
    m = trial.markers
    R, o, _ = tcs_from_markers(m[:, 3], m[:, 4], m[:, 5])
    t4 = o + np.einsum("nij,j->ni", R, [5.0, 8.0, 6.0])
    clean = np.concatenate([m, t4[:, None, :]], axis=1)
    noisy = clean + rng.normal(scale=noise_mm, size=clean.shape)
    return Trial(markers=noisy, labels=(*trial.labels, "T4"), rate_hz=trial.rate_hz), clean


def test_three_marker_segments_stay_bit_for_bit():
    rng = np.random.default_rng(5)
    trial, _ = _cluster_trial(rng, 0.2)
    labels = trial.labels
    plain = MarkerMap(dict(zip(("H1", "H2", "H3", "T1", "T2", "T3"), labels[:6])))
    listed = MarkerMap(segments={"hand": labels[:3], "thumb": labels[3:6]})
    a, b = plain.apply(trial), listed.apply(trial)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, trial.markers[:, :6])
    ma, mb = relative_motion(a), relative_motion(b)
    np.testing.assert_array_equal(ma.R, mb.R)
    np.testing.assert_array_equal(ma.p, mb.p)


def test_cluster_frame_is_the_three_marker_frame_without_noise_and_better_with_it():
    rng = np.random.default_rng(11)
    trial, clean = _cluster_trial(rng, 0.0)
    labels = trial.labels
    mm = MarkerMap(segments={"hand": labels[:3], "thumb": (*labels[3:6], "T4")})
    assert mm.clusters
    seen = np.isfinite(clean[:, :6]).all(axis=(1, 2))
    assert seen.mean() > 0.5
    np.testing.assert_allclose(mm.apply(trial)[seen], clean[seen, :6], atol=1e-9)
    noisy, clean = _cluster_trial(np.random.default_rng(12), 0.5)
    keep = np.isfinite(clean).all(axis=(1, 2))
    truth = relative_motion(clean[keep, :6])
    three = relative_motion(noisy.markers[keep, :6])
    four = relative_motion(mm.apply(noisy)[keep])

    def error(motion):
        d = np.einsum("nji,njk->nik", motion.R, truth.R)
        return np.degrees(np.arccos(np.clip((np.trace(d, axis1=1, axis2=2) - 1) / 2, -1, 1)))

    assert error(four).mean() < 0.9 * error(three).mean()


def test_cluster_keeps_samples_where_an_axis_marker_is_missing():
    trial, _ = _cluster_trial(np.random.default_rng(2), 0.1)
    m = np.array(trial.markers)
    m[:, -1] = np.where(np.isfinite(m[:, -1]), m[:, -1], 0.0)
    m[10:20, 3:5] = np.where(np.isfinite(m[10:20, 3:5]), m[10:20, 3:5], 1.0)
    m[10:20, 5] = np.nan  # T3 lost; T1, T2, T4 remain
    gappy = Trial(markers=m, labels=trial.labels, rate_hz=trial.rate_hz)
    mm = MarkerMap(segments={"hand": trial.labels[:3], "thumb": (*trial.labels[3:6], "T4")})
    out = mm.apply(gappy)
    assert np.isfinite(out[10:20, 3:]).all()
    plain = MarkerMap(dict(zip(("H1", "H2", "H3", "T1", "T2", "T3"), trial.labels[:6])))
    assert np.isnan(plain.apply(gappy)[10:20, 5]).all()


def test_protocol_file_with_segments_and_bones(tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="cmcfit.io.markermap")  # info: the verdict says it
    path = tmp_path / "hand.toml"
    path.write_text(
        'side = "right"\n'
        '[segments.hand]\nmarkers = ["CMC2", "MP2", "MP3", "CMC5"]\n'
        'bone = ["second metacarpal", "third metacarpal"]\n'
        '[segments.thumb]\nmarkers = ["IP", "CMC1", "MP1"]\naxes = ["CMC1", "MP1", "IP"]\n'
        'bone = "thumb metacarpal"\n'
        '[bones]\nCMC5 = "fifth metacarpal"\nIP = "thumb proximal phalanx"\n'
    )
    mm = resolve_map(path)
    assert mm.file_labels == ("CMC2", "MP2", "MP3", "CMC1", "MP1", "IP")
    assert mm.segments["thumb"] == ("CMC1", "MP1", "IP")
    assert mm.segments["hand"] == ("CMC2", "MP2", "MP3", "CMC5")
    messages = mm.borrowed()
    assert len(messages) == 2
    assert "hand segment uses marker 'CMC5', which sits on the fifth metacarpal" in messages[0]
    trial = read_trial(HEIDELBERG[0])
    out = mm.apply(trial)
    assert np.isfinite(out).all()
    assert "thumb segment uses marker 'IP'" in caplog.text


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ('[segments.thumb]\nmarkers = ["A", "B"]\n', r"markers must list at least three"),
        ('[segments.wrist]\nmarkers = ["A", "B", "C"]\n', r"unknown segment \[segments\.wrist\]"),
        ('[segments.thumb]\nmarkers = ["A", "B", "C"]\naxes = ["A", "B", "D"]\n',
         r"axes must name three of its markers"),
        ('[segments.thumb]\nmarkers = ["A", "B", "C"]\nframe = "lsq"\n', r"unknown key 'frame'"),
        ('[markers]\nT1 = "X"\n[segments.thumb]\nmarkers = ["A", "B", "C"]\n',
         r"\[markers\] gives T1 = 'X' but \[segments\.thumb\] makes 'A' its axis marker 1"),
        ('[segments.thumb]\nmarkers = ["A", "B", "A"]\n', r"names a marker twice"),
        ("[bones]\nA = 3\n", r"\[bones\] must map file labels to bone names"),
    ],
)
def test_protocol_segment_errors(tmp_path, body, match):
    path = tmp_path / "p.toml"
    path.write_text(body if "[markers]" in body or "[segments" in body else
                    '[markers]\nH1 = "A"\n' + body)
    with pytest.raises(InputError, match=rf"^{path}: .*{match}"):
        resolve_map(path)


def test_cluster_without_a_complete_sample_is_refused():
    trial, _ = _cluster_trial(np.random.default_rng(4), 0.1)
    m = np.array(trial.markers)
    m[::2, -1] = np.nan
    m[1::2, 3] = np.nan
    gappy = Trial(markers=m, labels=trial.labels, rate_hz=trial.rate_hz, source="g.trc")
    mm = MarkerMap(segments={"hand": trial.labels[:3], "thumb": (*trial.labels[3:6], "T4")})
    with pytest.raises(InputError, match=r"^g\.trc: segment thumb: no sample has all 4 of its"):
        mm.apply(gappy)


def test_fitted_axis_markers_follow_the_three_marker_convention():
    rng = np.random.default_rng(8)
    ref = np.array([[0.0, 0, 0], [30, 0, 0], [10, 15, 0], [12, 5, 9]])
    R = np.stack([_rotation(rng) for _ in range(20)])
    pts = np.einsum("nij,mj->nmi", R, ref) + 50.0
    out = fitted_axis_markers(pts)
    np.testing.assert_allclose(out, pts[:, :3], atol=1e-9)


def test_vicon_preset_proposed_through_subject_prefix():
    labels = ("Sub01:RMC3B", "Sub01:RMC3H", "Sub01:RMC2H", "Sub01:RTMCB", "Sub01:RTMCH",
              "Sub01:RTMCU", "Sub01:RFIN")
    trial = Trial(markers=np.ones((3, 7, 3)), labels=labels, rate_hz=100.0)
    (proposal,) = propose(trial)
    assert proposal.preset == "vicon-right" and not proposal.warnings
    assert proposal.option == ("H1=Sub01:RMC3B,H2=Sub01:RMC3H,H3=Sub01:RMC2H,T1=Sub01:RTMCB,"
                               "T2=Sub01:RTMCH,T3=Sub01:RTMCU")
