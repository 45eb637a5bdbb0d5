"""The Denavit–Hartenberg model of the CMC joint: forward kinematics, angles, canonical reference.

The measured pose of the thumb TCS in the hand TCS is modelled as ``Am(k) = Ah · Aj(k) · At``
(docs/method.md §2), with

    Aj(k) = Rz(θ1) · Trans(0, d, 0) · Ry(θ2) · Rz(θ3),
    Rj = Rz(θ1) Ry(θ2) Rz(θ3),   pj = d · (−sin θ1, cos θ1, 0).

θ1 is flexion–extension about the FE axis ``zh`` (z of ``Rh``, fixed in the hand), θ2 the rotation
about the PS axis (the common perpendicular of the two axes), θ3 abduction–adduction about the AA
axis ``zt`` (z of ``Rt^T``, fixed in the metacarpal). Angles are radians.

Frame names state their direction (``R_<to>_<from>``, docs/conventions.md): ``Rm`` is
``R_handTCS_thumbTCS``, ``Rh`` is ``R_handTCS_handFCS`` (the hand FCS in the hand TCS), ``Rj`` is
``R_handFCS_thumbFCS`` and ``Rt`` is ``R_thumbFCS_thumbTCS`` (the thumb TCS in the thumb FCS), so
``Rm = Rh · Rj · Rt`` chains neighbours that cancel.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "MODE_BIN",
    "canonical_reference",
    "dh_rotation",
    "dh_translation",
    "extract_angles",
    "forward",
    "joint_angles",
    "mode_5deg",
    "rot_x",
    "rot_y",
    "rot_z",
    "rotation_with_z",
    "wrap_angle",
]

#: Width of the bins of the canonical-reference mode (Chang & Pollard 2008, §II-D2), radians.
MODE_BIN = np.deg2rad(5.0)
_N_BINS = round(2 * np.pi / MODE_BIN)


def rot_x(a: np.ndarray | float) -> np.ndarray:
    """Rotation matrices about x, shape ``a.shape + (3, 3)``; ``a`` in radians."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def rot_y(a: np.ndarray | float) -> np.ndarray:
    """Rotation matrices about y, shape ``a.shape + (3, 3)``; ``a`` in radians."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rot_z(a: np.ndarray | float) -> np.ndarray:
    """Rotation matrices about z, shape ``a.shape + (3, 3)``; ``a`` in radians."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def dh_rotation(theta: np.ndarray) -> np.ndarray:
    """Joint rotation ``Rj = Rz(θ1) Ry(θ2) Rz(θ3)``.

    Parameters
    ----------
    theta : ndarray, shape (n_samples, 3)
        Joint angles (θ1, θ2, θ3), radians.

    Returns
    -------
    ndarray, shape (n_samples, 3, 3)
        Thumb FCS orientation in the hand FCS.
    """
    theta = np.asarray(theta, dtype=float)
    return rot_z(theta[:, 0]) @ rot_y(theta[:, 1]) @ rot_z(theta[:, 2])


def dh_translation(theta1: np.ndarray, d: float) -> np.ndarray:
    """Joint translation ``pj = d · (−sin θ1, cos θ1, 0)``, shape (n_samples, 3), mm."""
    theta1 = np.asarray(theta1, dtype=float)
    return d * np.stack([-np.sin(theta1), np.cos(theta1), np.zeros_like(theta1)], axis=-1)


def rotation_with_z(z: np.ndarray) -> np.ndarray:
    """A rotation matrix whose third column is the unit vector ``z``.

    The first column is the unit projection of whichever of e_x, e_y is less parallel to ``z``, so
    the result is a smooth, deterministic function of ``z`` away from that switch.

    Parameters
    ----------
    z : ndarray, shape (3,)
        Unit vector.

    Returns
    -------
    ndarray, shape (3, 3)
    """
    z = np.asarray(z, dtype=float)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = helper - z * (helper @ z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Wrap angles to (−π, π], radians."""
    out = np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2 * np.pi)
    # mod() rounds a tiny negative remainder up to 2π, which would give −π
    return np.where(out <= -np.pi, out + 2 * np.pi, out)


def mode_5deg(a: np.ndarray) -> float:
    """Centre of the most populated 5° bin of angles in (−π, π].

    Bins are [−180° + 5°·i, −175° + 5°·i); ties go to the lowest bin. Radians in and out.
    """
    a = np.asarray(a, dtype=float)
    idx = np.clip(np.floor((a + np.pi) / MODE_BIN).astype(np.int64), 0, _N_BINS - 1)
    counts = np.bincount(idx, minlength=_N_BINS)
    return float(-np.pi + (np.argmax(counts) + 0.5) * MODE_BIN)


def extract_angles(
    R_hand_thumb: np.ndarray, R_h: np.ndarray, R_t: np.ndarray
) -> np.ndarray:
    """Joint angles on the positive-θ2 branch for given functional frames.

    ``Rj(k) = Rh^T Rm(k) Rt^T``; θ2 = acos(Rj33) ∈ [0, π] (evaluated as
    atan2(hypot(Rj13, Rj23), Rj33), which is exact to rounding near 0 and π), θ1 = atan2(Rj23,
    Rj13), θ3 = atan2(Rj32, −Rj31).

    Parameters
    ----------
    R_hand_thumb : ndarray, shape (n_samples, 3, 3)
        Measured thumb TCS orientation in the hand TCS, ``Rm`` (``R_handTCS_thumbTCS``).
    R_h : ndarray, shape (3, 3)
        ``R_handTCS_handFCS``: hand FCS in the hand TCS (third column = FE axis ``zh``).
    R_t : ndarray, shape (3, 3)
        ``R_thumbFCS_thumbTCS``: thumb TCS in the thumb FCS (third row = AA axis ``zt`` in the
        thumb TCS).

    Returns
    -------
    ndarray, shape (n_samples, 3)
        (θ1, θ2, θ3), radians; θ1, θ3 in (−π, π], θ2 in [0, π].
    """
    zh = R_h[:, 2]
    zt = R_t[2, :]
    w = R_hand_thumb @ zt  # Rm zt, (n, 3)
    v = np.einsum("nji,j->ni", R_hand_thumb, zh)  # Rm^T zh
    a13 = w @ R_h[:, 0]
    a23 = w @ R_h[:, 1]
    t1 = np.arctan2(a23, a13)
    # θ2 = acos(Rj33), computed as atan2(sin θ2, cos θ2): the same angle, accurate near 0 and π
    t2 = np.arctan2(np.hypot(a13, a23), w @ zh)
    t3 = np.arctan2(v @ R_t[1, :], -(v @ R_t[0, :]))
    return np.column_stack([wrap_angle(t1), t2, wrap_angle(t3)])


def canonical_reference(
    theta: np.ndarray, R_h: np.ndarray, R_t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shift θ1 and θ3 so that their 5° modes are zero, and fold the shifts into the frames.

    Parameters
    ----------
    theta : ndarray, shape (n_samples, 3)
        Angles from :func:`extract_angles` for ``R_h``, ``R_t``, radians.
    R_h, R_t : ndarray, shape (3, 3)
        The frames the angles were extracted with.

    Returns
    -------
    theta : ndarray, shape (n_samples, 3)
        Shifted angles, θ1 and θ3 wrapped to (−π, π].
    R_h : ndarray, shape (3, 3)
        ``R_h @ Rz(m1)``.
    R_t : ndarray, shape (3, 3)
        ``Rz(m3) @ R_t``.
    """
    m1 = mode_5deg(theta[:, 0])
    m3 = mode_5deg(theta[:, 2])
    out = theta.copy()
    out[:, 0] = wrap_angle(theta[:, 0] - m1)
    out[:, 2] = wrap_angle(theta[:, 2] - m3)
    return out, R_h @ rot_z(m1), rot_z(m3) @ R_t


def joint_angles(
    R_hand_thumb: np.ndarray, zh_hand: np.ndarray, zt_thumb: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Canonical joint angles and functional frames for a pair of axis directions.

    Parameters
    ----------
    R_hand_thumb : ndarray, shape (n_samples, 3, 3)
        Measured ``Rm``.
    zh_hand : ndarray, shape (3,)
        FE axis direction in the hand TCS (unit).
    zt_thumb : ndarray, shape (3,)
        AA axis direction in the thumb TCS (unit).

    Returns
    -------
    theta : ndarray, shape (n_samples, 3)
        Canonical (θ1, θ2, θ3), radians.
    R_h, R_t : ndarray, shape (3, 3)
        Canonical hand FCS in the hand TCS and thumb TCS in the thumb FCS.
    """
    R_h = rotation_with_z(zh_hand)
    R_t = rotation_with_z(zt_thumb).T
    theta = extract_angles(R_hand_thumb, R_h, R_t)
    return canonical_reference(theta, R_h, R_t)


def forward(
    theta: np.ndarray,
    R_h: np.ndarray,
    p_h: np.ndarray,
    R_t: np.ndarray,
    p_t: np.ndarray,
    d: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics ``Am(k) = Ah · Aj(k) · At``.

    Parameters
    ----------
    theta : ndarray, shape (n_samples, 3)
        Joint angles, radians.
    R_h, p_h : ndarray, shapes (3, 3), (3,)
        ``Ah`` = hand FCS in the hand TCS (``R_handTCS_handFCS``; origin in the hand TCS, mm).
    R_t, p_t : ndarray, shapes (3, 3), (3,)
        ``At`` = thumb TCS in the thumb FCS (``R_thumbFCS_thumbTCS``; origin in the thumb FCS,
        mm).
    d : float
        Directed distance from the FE to the AA axis along the PS axis (the DH parameter), mm.

    Returns
    -------
    R_hand_thumb : ndarray, shape (n_samples, 3, 3)
    p_hand : ndarray, shape (n_samples, 3)
        Thumb TCS origin in the hand TCS, mm.
    """
    Rj = dh_rotation(theta)
    pj = dh_translation(theta[:, 0], d)
    R = R_h @ Rj @ R_t
    p = p_h + (pj + Rj @ p_t) @ R_h.T
    return R, p
