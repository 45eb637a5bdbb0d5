"""The synthetic phantom: calibration trials of virtual hands with a known CMC joint model.

Each virtual hand has a plausible CMC model (axis directions, locations, separation and skew varied
around a nominal anatomy) and a marker set placed on its bones. A repetition of the calibration
movement of Chang & Pollard (2008, Fig. 2) — circumduction both ways, a star of arcs, a zig-zag of
fast AA with slowly changing FE, and the converse — drives the model; the PS angle varies a little
about the skew; marker noise, smooth soft-tissue artifact, occlusion gaps, static poses at the start
and end and a moving hand are added. Left hands are right hands mirrored through the lab's x = 0
plane, so the truth of a left hand is a right-hand model with ``mirrored: true``.

Geometry of the nominal right hand, in the hand TCS of the standard protocol (x distal along the
3rd metacarpal, y radial, z dorsal), mm: H1 at the origin, H2 = (60, 0, 0), H3 = (57, 20, 0); the
FE axis passes through (−5, 25, −18), the thumb metacarpal points along (0.55, 0.55, −0.63) at the
neutral pose.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from cmcfit.frames import mirror_lab, tcs_from_markers
from cmcfit.io.trial import SEGMENT_MARKERS, Trial
from cmcfit.joint import dh_rotation, dh_translation, rot_y, wrap_angle
from cmcfit.model import JointModel
from cmcfit.options import PhantomOptions
from cmcfit.results import TRUTH_SCHEMA

if TYPE_CHECKING:  # pragma: no cover
    from concurrent.futures import Executor

__all__ = [
    "EXTRA_LABELS",
    "VICON_LABELS",
    "PhantomHand",
    "PhantomOptions",
    "calibration_angles",
    "nominal_hand",
    "random_hand",
    "simulate_cohort",
    "simulate_repetition",
]

log = logging.getLogger(__name__)

#: File labels of the six protocol markers in phantom files (side prefix R or L added).
VICON_LABELS = {"H1": "MC3B", "H2": "MC3H", "H3": "MC2H", "T1": "TMCB", "T2": "TMCH", "T3": "TMCU"}
#: Extra markers written to phantom files (a thumb tip and a wrist marker) that a fit ignores.
EXTRA_LABELS = ("THTIP", "WRU")

_H_MARKERS = np.array([[0.0, 0.0, 0.0], [60.0, 0.0, 0.0], [57.0, 20.0, 0.0]])
_P_H = np.array([-5.0, 25.0, -18.0])
_M_DIR = np.array([0.55, 0.55, -0.63])


@dataclass(frozen=True)
class PhantomHand:
    """One virtual right hand: its true joint model and where its markers sit.

    Attributes
    ----------
    model : JointModel
        True model (right-hand frame); its reference angles are the neutral pose.
    skew_deg : float
        Centre of the PS angle, degrees.
    rom_deg : tuple of float
        Half-ranges of the FE and AA calibration movement about neutral, degrees.
    hand_markers : ndarray, shape (3, 3)
        H1, H2, H3 in the hand TCS, mm.
    thumb_markers : ndarray, shape (3, 3)
        T1, T2, T3 in the thumb FCS, mm.
    """

    model: JointModel
    skew_deg: float
    rom_deg: tuple[float, float]
    hand_markers: np.ndarray
    thumb_markers: np.ndarray

    def thumb_in_hand(self, theta: np.ndarray) -> np.ndarray:
        """T1..T3 in the hand TCS for joint angles (n, 3) radians → (n, 3, 3) mm."""
        m = self.model
        Rj = dh_rotation(theta)
        pj = dh_translation(theta[:, 0], m.dh_d_mm)
        local = pj[:, None, :] + np.einsum("nij,mj->nmi", Rj, self.thumb_markers)
        return m.p_h + local @ m.R_h.T


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _small_rotation(rng: np.random.Generator, sd_deg: float) -> np.ndarray:
    return Rotation.from_rotvec(rng.normal(0.0, np.deg2rad(sd_deg), 3)).as_matrix()


def _build_hand(
    R_tilt_h: np.ndarray,
    R_tilt_t: np.ndarray,
    p_h: np.ndarray,
    d_mm: float,
    skew_deg: float,
    scale: float,
    marker_jitter: np.ndarray,
    rom_deg: tuple[float, float],
) -> PhantomHand:
    m = _unit(_M_DIR)
    z = -np.array([0.0, 0.0, 1.0])
    z = _unit(z - (z @ m) * m)  # FE axis: palmar, perpendicular to the metacarpal
    x = np.cross(m, z)
    R_h = R_tilt_h @ np.column_stack([x, m, z])
    # markers at the neutral pose (θ1 = θ3 = 0, θ2 = skew), in the hand TCS
    xF, yF, zF = R_h[:, 0], R_h[:, 1], R_h[:, 2]
    base = p_h + d_mm * yF
    up = -zF  # dorsal surface of the thumb
    T = np.array([
        base + scale * (8 * yF + 8 * up + 6 * xF),
        base + scale * (40 * yF + 8 * up + 6 * xF),
        base + scale * (40 * yF + 8 * up - 8 * xF),
    ]) + marker_jitter
    Rj0 = rot_y(np.deg2rad(skew_deg))
    pt = (T - base) @ R_h @ Rj0  # rows: Ry(skew)^T Rh^T (T − base)
    pt = pt @ R_tilt_t.T  # tilt the AA axis relative to the metacarpal markers
    H = _H_MARKERS * np.array([scale, scale, 1.0])
    R_t, _, ok = tcs_from_markers(pt[None, 0], pt[None, 1], pt[None, 2])
    assert ok[0]
    model = JointModel(R_h=R_h, p_h=p_h, R_t=R_t[0], p_t=pt[0], dh_d_mm=d_mm, d_mm=d_mm,
                       side="right", mirrored=False, method="truth")
    return PhantomHand(model=model, skew_deg=skew_deg, rom_deg=rom_deg, hand_markers=H,
                       thumb_markers=pt)


def nominal_hand() -> PhantomHand:
    """The nominal right hand (no variation): skew 87°, d 4.6 mm."""
    return _build_hand(np.eye(3), np.eye(3), _P_H.copy(), 4.6, 87.0, 1.0, np.zeros((3, 3)),
                       (38.0, 22.0))


def random_hand(rng: np.random.Generator) -> PhantomHand:
    """A plausible right hand drawn around the nominal one.

    Variation: FE axis direction SD 8° per component, AA axis SD 10°, FE axis location SD 3 mm,
    separation 4.6 ± 1.2 mm (clipped to [1.5, 8]), skew 87 ± 8° (clipped to [65, 110]), hand size
    ± 8 %, marker placement SD 1.5 mm, FE and AA half-ranges 38 ± 5° and 22 ± 4°.
    """
    return _build_hand(
        _small_rotation(rng, 8.0),
        _small_rotation(rng, 10.0),
        _P_H + rng.normal(0.0, 3.0, 3),
        float(np.clip(rng.normal(4.6, 1.2), 1.5, 8.0)),
        float(np.clip(rng.normal(87.0, 8.0), 65.0, 110.0)),
        float(np.clip(rng.normal(1.0, 0.08), 0.8, 1.2)),
        rng.normal(0.0, 1.5, (3, 3)),
        (float(np.clip(rng.normal(38.0, 5.0), 25, 50)),
         float(np.clip(rng.normal(22.0, 4.0), 12, 32))),
    )


def _smooth(rng: np.random.Generator, n: int, sigma: float, shape: tuple = ()) -> np.ndarray:
    """Smooth zero-mean unit-SD noise, shape (n,) + shape; sigma in samples."""
    x = gaussian_filter1d(rng.normal(size=(n,) + shape), sigma, axis=0, mode="wrap")
    sd = x.std(axis=0)
    return x / np.where(sd > 0, sd, 1.0)


def _ease(u: np.ndarray) -> np.ndarray:
    return 0.5 - 0.5 * np.cos(np.pi * u)


def calibration_angles(
    n: int, rng: np.random.Generator, hand: PhantomHand, *, ps_sd_deg: float = 2.5,
    static: int = 100,
) -> np.ndarray:
    """Joint angles of one calibration movement.

    Parameters
    ----------
    n : int
        Samples in all, including ``static`` samples at neutral at each end.
    rng : numpy.random.Generator
    hand : PhantomHand
    ps_sd_deg : float
        SD of the PS angle about the skew, degrees.
    static : int
        Samples of static pose at each end.

    Returns
    -------
    ndarray, shape (n, 3)
        (θ1 FE, θ2 PS, θ3 AA), radians, in the reference of ``hand.model``.
    """
    a1, a3 = np.deg2rad(hand.rom_deg[0]), np.deg2rad(hand.rom_deg[1])
    c1, c3 = rng.normal(0.0, 0.08), rng.normal(0.0, 0.05)  # centre of the RoM (rad)
    m = n - 2 * static
    frac = np.array([0.3, 0.25, 0.225, 0.225]) * rng.uniform(0.9, 1.1, 4)
    sizes = np.floor(frac / frac.sum() * m).astype(int)
    sizes[-1] = m - sizes[:-1].sum()
    segs = []
    # 1. circumduction, two turns each way, radius breathing a little
    k = sizes[0]
    u = np.linspace(0.0, 1.0, k, endpoint=False)
    phi = np.where(u < 0.5, 4 * np.pi * _ease(2 * u), 4 * np.pi * (1 - _ease(2 * u - 1)))
    r = 1.0 - 0.08 * (1 + np.sin(2 * np.pi * 3 * u + rng.uniform(0, 2 * np.pi)))
    segs.append(np.column_stack([a1 * r * np.cos(phi), a3 * r * np.sin(phi)]))
    # 2. star: arcs out to the boundary and back, 8 directions
    k = sizes[1]
    dirs = np.linspace(0, 2 * np.pi, 8, endpoint=False) + rng.uniform(0, np.pi / 8)
    idx = np.linspace(0, 8, k, endpoint=False)
    which = np.floor(idx).astype(int)
    s = np.sin(np.pi * (idx - which))  # 0 → 1 → 0
    bend = 0.15 * np.sin(2 * np.pi * (idx - which))
    ang = dirs[which] + bend
    segs.append(np.column_stack([a1 * s * np.cos(ang), a3 * s * np.sin(ang)]))
    # 3. zig-zag: fast AA while FE sweeps slowly across its range
    k = sizes[2]
    u = np.linspace(0.0, 1.0, k, endpoint=False)
    fe = a1 * np.sin(2 * np.pi * u - np.pi / 2) * -1
    aa = a3 * np.sin(2 * np.pi * 9 * u) * np.cos(np.pi * (u - 0.5)) ** 0.3
    segs.append(np.column_stack([fe * 0.95, aa]))
    # 4. the converse: fast FE while AA sweeps slowly
    k = sizes[3]
    u = np.linspace(0.0, 1.0, k, endpoint=False)
    aa = a3 * np.sin(2 * np.pi * u - np.pi / 2) * -1
    fe = a1 * np.sin(2 * np.pi * 9 * u) * np.cos(np.pi * (u - 0.5)) ** 0.3
    segs.append(np.column_stack([fe, aa * 0.95]))
    core = np.concatenate(segs)
    # smooth the joins between segments and add a little wander
    core = gaussian_filter1d(core, 4.0, axis=0, mode="nearest")
    core += np.deg2rad(1.0) * _smooth(rng, m, 30.0, (2,))
    ramp_in = _ease(np.clip(np.arange(m) / 60.0, 0, 1))[:, None]
    ramp_out = _ease(np.clip((m - 1 - np.arange(m)) / 60.0, 0, 1))[:, None]
    core = core * ramp_in * ramp_out
    fe_aa = np.concatenate([np.zeros((static, 2)), core, np.zeros((static, 2))])
    # PS: a slow wander plus a small coupling to FE and AA
    ps = np.deg2rad(ps_sd_deg) * (0.6 * _smooth(rng, n, 40.0)
                                  + 0.4 * fe_aa[:, 0] / a1 - 0.24 * fe_aa[:, 1] / a3)
    theta1 = fe_aa[:, 0] + c1
    theta2 = np.deg2rad(hand.skew_deg) + ps
    theta3 = fe_aa[:, 1] + c3
    return np.column_stack([wrap_angle(theta1), theta2, wrap_angle(theta3)])


def _lab_pose(rng: np.random.Generator, n: int, moving: bool) -> tuple[np.ndarray, np.ndarray]:
    """Hand TCS pose in the lab: a palm-down hand on a table, drifting and turning slowly."""
    base = Rotation.from_euler("z", rng.uniform(-40, 40), degrees=True)
    origin = np.array([400.0, 250.0, 750.0]) + rng.normal(0, 30, 3)
    if not moving:
        return np.repeat(base.as_matrix()[None], n, 0), np.repeat(origin[None], n, 0)
    wobble = np.deg2rad(6.0) * _smooth(rng, n, 150.0, (3,))
    R = (base * Rotation.from_rotvec(wobble)).as_matrix()
    t = origin + 15.0 * _smooth(rng, n, 150.0, (3,))
    return R, t


def simulate_repetition(
    hand: PhantomHand,
    rng: np.random.Generator,
    options: PhantomOptions = PhantomOptions(),
    *,
    side: str = "right",
    source: str = "<phantom>",
) -> tuple[Trial, np.ndarray]:
    """One repetition of the calibration movement as a marker trial.

    Parameters
    ----------
    hand : PhantomHand
    rng : numpy.random.Generator
    options : PhantomOptions
    side : {"right", "left"}
        A left hand is the right hand mirrored through the lab's x = 0 plane.
    source : str
        Name given to the trial.

    Returns
    -------
    trial : Trial
        Labels ``R``/``L`` + :data:`VICON_LABELS` values, then :data:`EXTRA_LABELS`; lab frame, mm.
    theta : ndarray, shape (n_samples, 3)
        The true joint angles, radians.
    """
    n = options.n_samples
    static = round(options.static_s * options.rate_hz)
    static = min(static, n // 5)
    theta = calibration_angles(n, rng, hand, ps_sd_deg=options.ps_sd_deg, static=static)
    thumb = hand.thumb_in_hand(theta)  # (n, 3, 3)
    tip_local = np.array([0.0, 70.0, 0.0])  # a point further along the thumb (extra marker)
    Rj = dh_rotation(theta)
    tip = (hand.model.p_h + (dh_translation(theta[:, 0], hand.model.dh_d_mm)
                             + Rj @ tip_local) @ hand.model.R_h.T)
    wrist = np.array([-40.0, -5.0, 5.0])
    local = np.concatenate([
        np.repeat(hand.hand_markers[None], n, 0),
        thumb,
        tip[:, None, :],
        np.repeat(wrist[None, None, :], n, 0),
    ], axis=1)  # (n, 8, 3) in the hand TCS
    R_lab, t_lab = _lab_pose(rng, n, options.hand_motion)
    lab = np.einsum("nij,nmj->nmi", R_lab, local) + t_lab[:, None, :]
    n_m = lab.shape[1]
    if options.sta_mm > 0:
        sta = options.sta_mm * _smooth(rng, n, 25.0, (n_m, 3))
        # skin over the thumb base slides with flexion
        slide = rng.normal(0, 1, (3, 3))
        sta[:, 3:6, :] += 0.5 * options.sta_mm * theta[:, 0, None, None] * slide[None] / 0.6
        lab += sta
    if options.noise_mm > 0:
        lab += rng.normal(0.0, options.noise_mm, lab.shape)
    if options.gap_fraction > 0:
        lost = 0
        target = options.gap_fraction * n
        while lost < target:
            length = int(rng.integers(5, 40))
            start = int(rng.integers(static, max(static + 1, n - static - length)))
            marker = int(rng.integers(0, 6))
            lab[start:start + length, marker, :] = np.nan
            lost = int(np.sum(~np.all(np.isfinite(lab[:, :6]), axis=(1, 2))))
    prefix = "R" if side == "right" else "L"
    labels = tuple(prefix + VICON_LABELS[k] for k in SEGMENT_MARKERS) + tuple(
        prefix + e for e in EXTRA_LABELS)
    if side == "left":
        lab = mirror_lab(lab)
    trial = Trial(markers=lab, labels=labels, rate_hz=options.rate_hz, source=source,
                  format="memory")
    return trial, theta


def marker_map_for(side: str) -> dict[str, str]:
    """Protocol name → phantom file label for one side."""
    prefix = "R" if side == "right" else "L"
    return {k: prefix + v for k, v in VICON_LABELS.items()}


def truth_entry(hand: PhantomHand, side: str, subject: str, trials: list[str],
                thetas: list[np.ndarray]) -> dict:
    """The ``truth.json`` entry of one phantom hand: its true model (mirrored for a left hand),
    subject, side, trial names and the ranges of the true angles ``thetas`` (radians, one
    (n_samples, 3) array per trial)."""
    model = replace(hand.model, side=side, mirrored=(side == "left"))
    theta = np.concatenate(thetas)
    out = model.to_dict()
    out.update({
        "subject": subject,
        "trials": trials,
        "skew_deg": float(np.rad2deg(theta[:, 1].mean())),
        "skew_centre_deg": hand.skew_deg,
        "rom_deg": {
            "fe": float(np.rad2deg(np.ptp(theta[:, 0]))),
            "aa": float(np.rad2deg(np.ptp(theta[:, 2]))),
            "ps": float(np.rad2deg(np.ptp(theta[:, 1]))),
        },
        "n_samples": int(theta.shape[0]),
        "map": marker_map_for(side),
    })
    return out


def _simulate_hand(job: tuple) -> dict:
    """One hand of :func:`simulate_cohort` (its two repetitions written): its truth entry."""
    out, subject, side, seq, options, fmt = job
    from cmcfit.io import write_trial

    rng = np.random.default_rng(seq)
    hand = random_hand(rng)
    names, thetas = [], []
    for rep in (1, 2):
        name = f"{subject}_{side}_rep{rep}.{fmt}"
        trial, theta = simulate_repetition(hand, rng, options, side=side, source=name)
        write_trial(out / name, trial)
        names.append(name)
        thetas.append(theta)
    return truth_entry(hand, side, subject, names, thetas)


def simulate_cohort(
    outdir: str | os.PathLike,
    *,
    n_subjects: int = 1,
    options: PhantomOptions = PhantomOptions(),
    seed: int = 0,
    fmt: str = "trc",
    sides: tuple[str, ...] = ("right", "left"),
    executor: Executor | None = None,
) -> dict:
    """Write phantom trials for a cohort, and ``truth.json``.

    Files: ``S01_right_rep1.trc`` ... (``fmt`` one of trc, c3d, csv), one marker-protocol TOML per
    side (``protocol_right.toml``, ``protocol_left.toml``), a study manifest ``study.toml`` for
    ``cmcfit study`` and ``truth.json``: ``{"schema": "cmcfit.truth/1", "seed", "options",
    "hands": [model-file dict + subject, trials, map]}``.

    ``executor`` (a local process pool) simulates the hands as parallel jobs; each hand has its
    own random stream, so the files are the same either way.

    Returns
    -------
    dict
        The content of ``truth.json``.
    """
    from cmcfit.executors import map_jobs
    from cmcfit.io.manifest import write_manifest

    if fmt not in ("trc", "c3d", "csv"):
        raise ValueError(f"Expected `fmt` in ('trc', 'c3d', 'csv'), got {fmt!r}")
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    root = np.random.SeedSequence(seed)
    jobs = [(out, f"S{s + 1:02d}", side, hs, options, fmt)
            for s, ss in enumerate(root.spawn(n_subjects))
            for side, hs in zip(sides, ss.spawn(len(sides)))]
    hands = map_jobs(_simulate_hand, jobs, executor=executor)
    for side in sides:
        lines = [f'side = "{side}"', "", "[markers]"]
        lines += [f'{k} = "{v}"' for k, v in marker_map_for(side).items()]
        _atomic_text(out / f"protocol_{side}.toml", "\n".join(lines) + "\n")
    truth = {
        "schema": TRUTH_SCHEMA,
        "seed": int(seed),
        "options": {k: getattr(options, k) for k in options.__dataclass_fields__},
        "hands": hands,
    }
    _atomic_text(out / "truth.json", json.dumps(truth, indent=2) + "\n")
    write_manifest(out / "study.toml", hands,
                   comment=f"Phantom cohort written by cmcfit simulate (seed {seed}); "
                           "the truth is in truth.json.")
    return truth


def _atomic_text(path: Path, text: str) -> None:
    from cmcfit.io import atomic_write_bytes

    atomic_write_bytes(path, text.encode("utf-8"))
