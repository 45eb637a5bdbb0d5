"""An independent re-computation of a fitted hand from the raw markers.

The reference below uses only numpy and scipy.spatial.transform (nothing from cmcfit.frames, joint,
locate or costs): the technical frames, the relative rotation, the joint angles for the reported
frames, the 9N × 13 location least squares, the physical sign of d, the anatomy cost terms, the
RoM, the skew and the reconstruction rms. They must agree with what ``fit_hand`` reports.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from cmcfit import presets, simulate
from cmcfit.fitting.fit import fit_hand
from cmcfit.fitting.motion import relative_motion
from cmcfit.fitting.search import SearchOptions

REL = 1e-6
PROTOCOL_NAMES = ("H1", "H2", "H3", "T1", "T2", "T3")
SIGMA_PS_DEG, MU_D_MM, SIGMA_D_MM = 5.0, 5.0, 5.0  # the paper's weights


@cache
def _case():
    """Two noisy phantom repetitions (with gaps) of one hand and the fit of cmcfit."""
    rng = np.random.default_rng(2024)
    hand = simulate.random_hand(rng)
    opt = simulate.PhantomOptions(n_samples=1000, gap_fraction=0.03)
    trials = [simulate.simulate_repetition(hand, rng, opt, source=f"rep{i}")[0]
              for i in (1, 2)]
    labels = {k: "R" + v for k, v in simulate.VICON_LABELS.items()}
    raw = []
    for tr in trials:
        idx = [tr.labels.index(labels[name]) for name in PROTOCOL_NAMES]
        raw.append(np.asarray(tr.markers)[:, idx, :])
    result = fit_hand([relative_motion(m, source=f"rep{i}") for i, m in enumerate(raw)],
                      options=SearchOptions(restarts=2), seed=5)
    return raw, result


# --------------------------------------------------------------------------- the reference

def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _frame(p1: np.ndarray, p2: np.ndarray, p3: np.ndarray) -> np.ndarray:
    """Columns x, y, z of the TCS: x = unit(P2 − P1), z = unit(x × (P3 − P1)), y = z × x."""
    x = _unit(p2 - p1)
    z = _unit(np.cross(x, p3 - p1))
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def _relative(raw: list[np.ndarray]):
    """Rm(k) and T1..T3 in the hand TCS, for the samples with all six markers."""
    Rs, ps = [], []
    for m in raw:
        ok = np.all(np.isfinite(m), axis=(1, 2))
        m = m[ok]
        H1, H2, H3, T1, T2, T3 = (m[:, i] for i in range(6))
        R_lab_hand = _frame(H1, H2, H3)
        R_lab_thumb = _frame(T1, T2, T3)
        Rs.append(np.transpose(R_lab_hand, (0, 2, 1)) @ R_lab_thumb)
        rel = m[:, 3:6] - H1[:, None, :]
        ps.append(np.einsum("kji,kmj->kmi", R_lab_hand, rel))
    return np.concatenate(Rs), np.concatenate(ps)


def _angles(Rm: np.ndarray, Rh: np.ndarray, Rt: np.ndarray) -> np.ndarray:
    Rj = np.swapaxes(Rh, 0, 1)[None] @ Rm @ np.swapaxes(Rt, 0, 1)[None]
    theta = Rotation.from_matrix(Rj).as_euler("ZYZ")  # Rz(θ1) Ry(θ2) Rz(θ3), θ2 in [0, π]
    assert np.all(theta[:, 1] > 0)  # positive-θ2 branch, away from the singularity
    theta[:, [0, 2]] = np.where(theta[:, [0, 2]] <= -np.pi, np.pi, theta[:, [0, 2]])
    return theta


def _locations(Rm: np.ndarray, p: np.ndarray, Rh: np.ndarray, theta1: np.ndarray):
    """Dense least squares pmi(k) = ph + d Rh u1(k) + Rm(k) qi over all k and i."""
    n = Rm.shape[0]
    u1 = np.column_stack([-np.sin(theta1), np.cos(theta1), np.zeros(n)])
    b = u1 @ Rh.T
    A = np.zeros((n, 3, 3, 13))
    for i in range(3):
        A[:, i, :, 0:3] = np.eye(3)
        A[:, i, :, 3] = b
        A[:, i, :, 4 + 3 * i: 7 + 3 * i] = Rm
    A = A.reshape(9 * n, 13)
    y = p.reshape(9 * n)
    x = np.linalg.lstsq(A, y, rcond=None)[0]
    res = (A @ x - y).reshape(n, 3, 3)
    ph, d, q = x[:3], float(x[3]), x[4:].reshape(3, 3)
    c = p.mean(axis=1)
    side = np.mean(np.einsum("ki,ki->k", d * b, c - ph))
    d_phys = float(np.sign(side) * abs(d))
    return ph, d, q, d_phys, res


@cache
def _reference():
    raw, result = _case()
    out = result.to_dict()
    A_h, A_t = np.asarray(out["A_h"]), np.asarray(out["A_t"])
    Rh, Rt = A_h[:3, :3], A_t[:3, :3]
    Rm, p = _relative(raw)
    theta = _angles(Rm, Rh, Rt)
    ph, d, q, d_phys, res = _locations(Rm, p, Rh, theta[:, 0])
    n = Rm.shape[0]
    sigma2 = np.deg2rad(SIGMA_PS_DEG)
    t2 = theta[:, 1]
    ps = float(np.sum((t2 - t2.mean()) ** 2) / (2 * n * sigma2**2))
    rom = float(np.ptp(theta[:, 2]) / np.ptp(theta[:, 0]))
    dterm = (d_phys - MU_D_MM) ** 2 / (2 * SIGMA_D_MM**2)
    return {
        "n": n,
        "theta": theta,
        "p_h": ph,
        "dh_d": d,
        "p_t": Rt @ q[0],
        "d_mm": d_phys,
        "cost": {"ps": ps, "rom": rom, "d": dterm, "total": ps + rom + dterm},
        "rom_deg": {"fe": float(np.rad2deg(np.ptp(theta[:, 0]))),
                    "aa": float(np.rad2deg(np.ptp(theta[:, 2]))),
                    "ps": float(np.rad2deg(np.ptp(theta[:, 1])))},
        "skew_deg": float(np.rad2deg(t2.mean())),
        "rms_mm": float(np.sqrt(np.sum(res**2) / (3 * n))),
    }


# --------------------------------------------------------------------------- the comparisons

def test_sample_count_and_weights():
    raw, result = _case()
    ref = _reference()
    out = result.to_dict()
    assert out["n_samples"] == ref["n"]
    assert out["n_dropped"] == sum(m.shape[0] for m in raw) - ref["n"]
    assert out["n_dropped"] > 0  # the phantom had gaps
    assert out["weights"] == {"sigma_ps_deg": SIGMA_PS_DEG, "mu_d_mm": MU_D_MM,
                              "sigma_d_mm": SIGMA_D_MM}


def test_cost_terms_match_reference():
    out = _case()[1].to_dict()
    ref = _reference()
    assert set(out["cost"]) == {"ps", "rom", "d", "total"}
    for key, value in ref["cost"].items():
        assert out["cost"][key] == pytest.approx(value, rel=REL, abs=1e-12), key


def test_rom_skew_separation_rms_match_reference():
    out = _case()[1].to_dict()
    ref = _reference()
    for key in ("fe", "aa", "ps"):
        assert out["rom_deg"][key] == pytest.approx(ref["rom_deg"][key], rel=REL), key
    assert out["skew_deg"] == pytest.approx(ref["skew_deg"], rel=REL)
    assert out["d_mm"] == pytest.approx(ref["d_mm"], rel=REL)
    assert out["dh_d_mm"] == pytest.approx(ref["dh_d"], rel=REL)
    assert out["rms_mm"] == pytest.approx(ref["rms_mm"], rel=REL)
    # plausibility of the numbers themselves (a phantom near the published anatomy)
    assert 0 < out["rms_mm"] < 5
    assert 40 < out["skew_deg"] < 140


def test_locations_and_angles_match_reference():
    _, result = _case()
    out = result.to_dict()
    ref = _reference()
    A_h, A_t = np.asarray(out["A_h"]), np.asarray(out["A_t"])
    np.testing.assert_allclose(A_h[:3, 3], ref["p_h"], rtol=REL, atol=1e-6)
    np.testing.assert_allclose(A_t[:3, 3], ref["p_t"], rtol=REL, atol=1e-6)
    np.testing.assert_allclose(A_h[3], [0, 0, 0, 1])
    np.testing.assert_allclose(A_t[3], [0, 0, 0, 1])
    np.testing.assert_allclose(result.evaluation.theta, ref["theta"], rtol=0, atol=1e-9)


def test_reported_axes_are_frames_columns_and_signed_into_reference_hemispheres():
    _, result = _case()
    out = result.to_dict()
    A_h, A_t = np.asarray(out["A_h"]), np.asarray(out["A_t"])
    fe, aa = np.asarray(out["fe_axis"]), np.asarray(out["aa_axis"])
    np.testing.assert_allclose(fe, A_h[:3, 2], atol=1e-15)
    np.testing.assert_allclose(aa, A_t[2, :3], atol=1e-15)
    for R in (A_h[:3, :3], A_t[:3, :3]):
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
    assert fe @ presets.DEFAULT.fe_hand >= 0
    assert aa @ presets.DEFAULT.aa_thumb >= 0
    for rep in out["repetitions"]:
        assert np.dot(rep["fe_axis"], presets.DEFAULT.fe_hand) >= 0
        assert np.dot(rep["aa_axis"], presets.DEFAULT.aa_thumb) >= 0


def test_protocol_reference_is_the_nominal_hand():
    nominal = simulate.nominal_hand().model
    np.testing.assert_allclose(presets.PROTOCOL.fe_hand, nominal.fe_axis, atol=1e-3)
    np.testing.assert_allclose(presets.PROTOCOL.aa_thumb, nominal.aa_axis, atol=1e-3)
    assert np.linalg.norm(presets.PROTOCOL.fe_hand) == pytest.approx(1.0)
    assert np.linalg.norm(presets.PROTOCOL.aa_thumb) == pytest.approx(1.0)
