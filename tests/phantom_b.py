"""A second phantom generator, independent of :mod:`cmcfit.simulate` (tests and benchmarks).

Nothing here comes from cmcfit's simulator, joint model or frames: the anatomy, the movement, the
artifact and the ground truth are built with numpy and scipy.spatial.transform only, so that an
estimator tuned on cmcfit's phantom is measured on hands it has not seen.

Anatomy (a different parameterisation): the FE axis is a line given by spherical angles about the
palmar direction (polar 43 ± 7°, azimuth 225 ± 10° in the hand frame) through a point 3.5 mm SD
around (−4, 26, −17) mm; the common perpendicular leaves it towards the metacarpal (twisted about
the FE axis by 10° SD); the AA axis crosses it 2.5–7 mm further on (uniform) and makes the skew
(90 ± 10°, clipped to 68–112°) with the FE axis about it. The hand markers vary in length and
placement (H2 55–70 mm from H1, H3 17–24 mm radial of it, 1 mm jitter); the metacarpal markers sit
on a triangle along the bone whose axis is tilted 10° SD off the common perpendicular, 34–44 mm
long, with 1.2 mm jitter.

Movement (a different model): the bone is carried by rotations about the three lines of the
neutral pose, FE ∘ PS ∘ AA (a serial chain, so the DH model of the paper describes it exactly).
The FE/AA path is a sequence of minimum-jerk reaches between random targets inside the ellipse
of the half-ranges (FE 28–45°, AA 15–30°, uniform), one elliptic circumduction each way, and a
pure FE and a pure AA oscillation, in random order; PS deviates from the skew by a random mix
(normal coefficients per hand) of couplings to FE, to AA and to their product, plus slow wander,
scaled to an SD of 2°. 0.8 s of static pose at each end; the hand
turns and drifts in the lab (random heading, ±15° tilt, 8° and 20 mm slow wobble).

Artifact (a different model): the thumb-marker triangle moves as a rigid cluster (translation and
a rotation about its centroid, each a linear function of FE and AA plus a smooth random part),
with a small non-rigid part per marker; the hand markers get half the amplitude, non-rigid only.
``sta_mm`` is the SD per coordinate of a thumb marker's displacement. White noise ``noise_mm``;
gaps: dropouts of one marker with exponential lengths (mean 15 samples) until ``gap_fraction`` of
the samples miss a marker.

Ground truth, in cmcfit's conventions computed here from the noiseless markers: the FE axis in the
hand TCS, the AA axis in the thumb TCS (TCS: origin P1, x = unit(P2 − P1), z = unit(x × (P3 −
P1)), y = z × x), d (positive: AA axis distal), the skew (mean of acos(zh · Rm zt) with the axes
signed into the reference hemispheres) and the ranges of the angles driven.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

__all__ = ["LEVELS_B", "CaseB", "OptionsB", "random_case", "trials_of"]

#: Hemisphere references of the reported axis signs (cmcfit.presets.DEFAULT), hand / thumb TCS.
FE_REFERENCE = np.array([-0.46980095, -0.58741143, -0.65896501])
AA_REFERENCE = np.array([0.0, -1.0, 0.0])


@dataclass(frozen=True)
class OptionsB:
    """Artifact level and size of a repetition of the second phantom."""

    n_samples: int = 4500
    rate_hz: float = 100.0
    sta_mm: float = 0.5
    noise_mm: float = 0.2
    gap_fraction: float = 0.02
    static_s: float = 0.8
    ps_sd_deg: float = 2.0


#: The validation levels (cmcfit.validation.LEVELS) in this generator's terms.
LEVELS_B: dict[str, OptionsB] = {
    "exact": OptionsB(sta_mm=0.0, noise_mm=0.0, gap_fraction=0.0),
    "default": OptionsB(sta_mm=0.5, noise_mm=0.2, gap_fraction=0.02),
    "moderate": OptionsB(sta_mm=1.0, noise_mm=0.3, gap_fraction=0.02),
    "hard": OptionsB(sta_mm=2.0, noise_mm=0.5, gap_fraction=0.02),
}


@dataclass(frozen=True)
class CaseB:
    """One hand of the second phantom: its repetitions' markers and the truth.

    Attributes
    ----------
    markers : tuple of ndarray, shape (n_samples, 6, 3)
        H1, H2, H3, T1, T2, T3 in the lab, mm, NaN in gaps; one array per repetition.
    truth : dict
        ``fe_axis`` (hand TCS), ``aa_axis`` (thumb TCS), ``d_mm``, ``skew_deg``, ``rom_deg``
        (``fe``, ``aa``), unit axes signed into the reference hemispheres.
    rate_hz : float
    """

    markers: tuple[np.ndarray, ...]
    truth: dict
    rate_hz: float


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _tcs(p1: np.ndarray, p2: np.ndarray, p3: np.ndarray) -> np.ndarray:
    x = _unit(p2 - p1)
    z = _unit(np.cross(x, p3 - p1))
    return np.stack([x, _unit(np.cross(z, x)), z], axis=-1)


def _about_line(point: np.ndarray, axis: np.ndarray, angle: np.ndarray):
    """Rigid motions (R (n, 3, 3), t (n, 3)) rotating by ``angle`` (n,) about a line."""
    R = Rotation.from_rotvec(np.asarray(angle)[:, None] * _unit(axis)[None]).as_matrix()
    t = point[None] - R @ point
    return R, t


def _smooth(rng: np.random.Generator, n: int, width: float, shape: tuple = ()) -> np.ndarray:
    x = gaussian_filter1d(rng.standard_normal((n, *shape)), width, axis=0, mode="reflect")
    return x / np.maximum(x.std(axis=0), 1e-12)


def _min_jerk(a: np.ndarray, b: np.ndarray, k: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, k, endpoint=False)[:, None]
    return a + (b - a) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def _path(rng: np.random.Generator, m: int, a1: float, a3: float) -> np.ndarray:
    """FE/AA angles (m, 2), radians: reaches, two circumductions, two pure oscillations."""
    n_circ = int(0.14 * m)
    n_osc = int(0.1 * m)
    n_reach = m - 2 * n_circ - 2 * n_osc
    blocks = []
    u = np.linspace(0.0, 1.0, n_circ, endpoint=False)
    for sign in (1.0, -1.0):
        phi = sign * 2 * np.pi * (u + 1.5 * u**2) / 2.5 + rng.uniform(0, 2 * np.pi)
        r = rng.uniform(0.85, 1.0)
        blocks.append(np.column_stack([a1 * r * np.cos(phi), a3 * r * np.sin(phi)]))
    u = np.linspace(0.0, 1.0, n_osc, endpoint=False)
    w = rng.uniform(5, 8)
    blocks.append(np.column_stack([0.9 * a1 * np.sin(2 * np.pi * w * u),
                                   0.15 * a3 * np.sin(2 * np.pi * u)]))
    blocks.append(np.column_stack([0.15 * a1 * np.sin(2 * np.pi * u),
                                   0.9 * a3 * np.sin(2 * np.pi * w * u)]))
    # reaches between random targets inside the ellipse, about one a second
    n_t = max(4, n_reach // 90)
    rad = np.sqrt(rng.uniform(0.35, 1.0, n_t))
    ang = rng.uniform(0, 2 * np.pi, n_t)
    targets = np.column_stack([a1 * rad * np.cos(ang), a3 * rad * np.sin(ang)])
    edges = np.linspace(0, n_reach, n_t + 1).astype(int)
    prev = np.zeros(2)
    reach = []
    for i in range(n_t):
        reach.append(_min_jerk(prev, targets[i], edges[i + 1] - edges[i]))
        prev = targets[i]
    blocks.append(np.concatenate(reach))
    order = rng.permutation(len(blocks))
    path = np.concatenate([blocks[i] for i in order])
    path = gaussian_filter1d(path, 6.0, axis=0, mode="nearest")
    ramp = np.minimum(1.0, np.minimum(np.arange(m), m - 1 - np.arange(m)) / 50.0)[:, None]
    return path * (0.5 - 0.5 * np.cos(np.pi * ramp))


@dataclass(frozen=True)
class _Hand:
    H: np.ndarray  # (3, 3) hand markers, anatomical frame
    T0: np.ndarray  # (3, 3) thumb markers at the neutral pose
    c_fe: np.ndarray
    e_fe: np.ndarray
    n_ps: np.ndarray
    c_aa: np.ndarray
    e_aa: np.ndarray
    d_mm: float
    half_ranges: tuple[float, float]


def _random_hand(rng: np.random.Generator) -> _Hand:
    L3 = rng.uniform(55, 70)
    H = np.array([[0.0, 0.0, 0.0], [L3, 0.0, 0.0],
                  [L3 - rng.uniform(2, 6), rng.uniform(17, 24), rng.uniform(-3, 3)]])
    H = H + rng.normal(0, 1.0, (3, 3))
    tp = np.deg2rad(rng.normal(43, 7))
    ph = np.deg2rad(rng.normal(225, 10))
    e_fe = np.array([np.sin(tp) * np.cos(ph), np.sin(tp) * np.sin(ph), -np.cos(tp)])
    c_fe = np.array([-4.0, 26.0, -17.0]) + rng.normal(0, 3.5, 3)
    b0 = _unit(np.array([0.6, 0.5, -0.6]))
    n_ps = _unit(b0 - (b0 @ e_fe) * e_fe)
    n_ps = Rotation.from_rotvec(np.deg2rad(rng.normal(0, 10)) * e_fe).apply(n_ps)
    d = rng.uniform(2.5, 7.0)
    c_aa = c_fe + d * n_ps
    skew = np.deg2rad(np.clip(rng.normal(90, 10), 68, 112))
    e_aa = Rotation.from_rotvec(skew * n_ps).apply(e_fe)
    bone = Rotation.from_rotvec(np.deg2rad(rng.normal(0, 10 / np.sqrt(2), 3))).apply(n_ps)
    up = _unit(np.array([0.0, 0.0, 1.0]) - bone[2] * bone)
    side = np.cross(bone, up)
    L1 = rng.uniform(34, 44)
    T0 = np.array([c_aa + 10 * bone + 7 * up + 5 * side,
                   c_aa + L1 * bone + 7 * up + 4 * side,
                   c_aa + L1 * bone + 6 * up - 9 * side]) + rng.normal(0, 1.2, (3, 3))
    return _Hand(H, T0, c_fe, e_fe, n_ps, c_aa, e_aa, float(d),
                 (float(np.deg2rad(rng.uniform(28, 45))), float(np.deg2rad(rng.uniform(15, 30)))))


def _repetition(hand: _Hand, rng: np.random.Generator, opt: OptionsB):
    n = opt.n_samples
    static = round(opt.static_s * opt.rate_hz)
    m = n - 2 * static
    a1, a3 = hand.half_ranges
    core = _path(rng, m, a1, a3) + np.array([rng.normal(0, 0.06), rng.normal(0, 0.04)])
    fa = np.concatenate([np.repeat(core[:1] * 0, static, 0), core, np.repeat(core[:1] * 0, static, 0)])
    fa[:static] = core[0]
    fa[-static:] = core[-1]
    # PS: a random mix of couplings to FE, AA and their product, plus slow wander, scaled to
    # ``ps_sd_deg``
    u1, u3 = fa[:, 0] / a1, fa[:, 1] / a3
    c = rng.normal(0.0, 1.0, 3)
    ps = c[0] * u1 + c[1] * u3 + c[2] * u1 * u3 / 0.3 + 1.0 * _smooth(rng, n, 60.0)
    ps = np.deg2rad(opt.ps_sd_deg) * (ps - ps.mean()) / max(ps.std(), 1e-12)
    R1, t1 = _about_line(hand.c_fe, hand.e_fe, fa[:, 0])
    R2, t2 = _about_line(hand.c_fe, hand.n_ps, ps)
    R3, t3 = _about_line(hand.c_aa, hand.e_aa, fa[:, 1])
    R = R1 @ R2 @ R3
    t = np.einsum("nij,nj->ni", R1 @ R2, t3) + np.einsum("nij,nj->ni", R1, t2) + t1
    thumb = np.einsum("nij,mj->nmi", R, hand.T0) + t[:, None]  # (n, 3, 3) anatomical frame
    clean = np.concatenate([np.repeat(hand.H[None], n, 0), thumb], axis=1)
    art = np.zeros_like(clean)
    if opt.sta_mm > 0:
        g = rng.normal(0, 1, (3, 2))
        trans = (fa / np.array([a1, a3])) @ g.T + _smooth(rng, n, 30.0, (3,))
        rot = np.deg2rad(2.0) * ((fa / np.array([a1, a3])) @ rng.normal(0, 1, (3, 2)).T
                                 + _smooth(rng, n, 30.0, (3,)))
        cen = thumb.mean(axis=1, keepdims=True)
        rigid = (np.einsum("nij,nmj->nmi", Rotation.from_rotvec(rot).as_matrix(), thumb - cen)
                 + cen - thumb) + trans[:, None]
        nonrigid = 0.3 * _smooth(rng, n, 20.0, (3, 3))
        th = rigid + nonrigid
        art[:, 3:] = opt.sta_mm * th / np.maximum(th.std(axis=0, keepdims=True), 1e-12)
        art[:, :3] = 0.5 * opt.sta_mm * _smooth(rng, n, 40.0, (3, 3))
    # the hand in the lab
    heading = Rotation.from_euler("zyx", [rng.uniform(-180, 180), rng.uniform(-15, 15),
                                          rng.uniform(-15, 15)], degrees=True)
    wob = Rotation.from_rotvec(np.deg2rad(8.0) * _smooth(rng, n, 200.0, (3,)))
    R_lab = (heading * wob).as_matrix()
    o_lab = np.array([300.0, 500.0, 900.0]) + 20.0 * _smooth(rng, n, 200.0, (3,))
    lab = np.einsum("nij,nmj->nmi", R_lab, clean + art) + o_lab[:, None]
    if opt.noise_mm > 0:
        lab = lab + rng.normal(0, opt.noise_mm, lab.shape)
    if opt.gap_fraction > 0:
        while np.mean(~np.all(np.isfinite(lab), axis=(1, 2))) < opt.gap_fraction:
            k = int(rng.integers(static, n - static))
            length = 1 + int(rng.exponential(15))
            lab[k:k + length, int(rng.integers(0, 6))] = np.nan
    return lab, fa, ps, R, clean


def _signed(v: np.ndarray, ref: np.ndarray) -> np.ndarray:
    v = _unit(v)
    return v if v @ ref >= 0 else -v


def random_case(rng: np.random.Generator, options: OptionsB = OptionsB(),
                repetitions: int = 2) -> CaseB:
    """One hand of the second phantom with ``repetitions`` repetitions and its truth."""
    hand = _random_hand(rng)
    reps = [_repetition(hand, rng, options) for _ in range(repetitions)]
    Rh_tcs = _tcs(*hand.H)  # hand TCS in the anatomical frame (the hand markers are rigid)
    T0 = hand.T0
    Rt_tcs0 = _tcs(*T0)  # thumb TCS at the neutral pose, anatomical frame
    zh = _signed(Rh_tcs.T @ hand.e_fe, FE_REFERENCE)
    zt = _signed(Rt_tcs0.T @ hand.e_aa, AA_REFERENCE)
    t2 = []
    fa_all = []
    for _, fa, _, R, clean in reps:
        R_thumb = _tcs(clean[:, 3], clean[:, 4], clean[:, 5])  # (n, 3, 3)
        Rm = Rh_tcs.T[None] @ R_thumb
        t2.append(np.arccos(np.clip(np.einsum("i,nij,j->n", zh, Rm, zt), -1, 1)))
        fa_all.append(fa)
    t2 = np.concatenate(t2)
    fa = np.concatenate(fa_all)
    truth = {
        "fe_axis": zh, "aa_axis": zt, "d_mm": hand.d_mm,
        "skew_deg": float(np.rad2deg(t2.mean())),
        "rom_deg": {"fe": float(np.rad2deg(np.ptp(fa[:, 0]))),
                    "aa": float(np.rad2deg(np.ptp(fa[:, 1]))),
                    "ps": float(np.rad2deg(np.ptp(t2)))},
    }
    return CaseB(markers=tuple(r[0] for r in reps), truth=truth, rate_hz=options.rate_hz)


def trials_of(case: CaseB, name: str = "b"):
    """The repetitions as cmcfit Trials (labels H1..T3)."""
    from cmcfit.io.trial import Trial

    labels = ("H1", "H2", "H3", "T1", "T2", "T3")
    return [Trial(markers=m, labels=labels, rate_hz=case.rate_hz, source=f"{name}-rep{i + 1}",
                  format="memory") for i, m in enumerate(case.markers)]
