"""Technical coordinate systems (TCS) from three markers, relative poses, and mirroring.

Conventions (docs/method.md §1, docs/conventions.md): a TCS built from markers (P1, P2, P3) has origin P1,
``x = unit(P2 - P1)``, ``z = unit(x × (P3 - P1))``, ``y = z × x``. The hand TCS comes from
(H1, H2, H3) and the thumb TCS from (T1, T2, T3). Rotations are stored as matrices whose columns are
the axes of the named frame expressed in the other: ``R_lab_hand[:, :, 0]`` is the hand x axis in
the lab.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "MIRROR_AXIS",
    "mirror_lab",
    "points_in_frame",
    "relative_pose",
    "tcs_from_markers",
]

#: Lab axis negated to mirror a left hand into a right hand (0 = lab x). Any axis gives the same
#: joint model, because a reflection about another axis differs from this one by a rigid rotation of
#: the lab, which the pipeline is invariant to.
MIRROR_AXIS = 0

#: Smallest accepted sine of the angle at P1 between (P2 - P1) and (P3 - P1).
COLLINEAR_SINE = 1e-3


def tcs_from_markers(
    p1: np.ndarray, p2: np.ndarray, p3: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Technical coordinate system of a segment from three markers.

    Parameters
    ----------
    p1, p2, p3 : ndarray, shape (n_samples, 3)
        Marker positions, any common frame (usually the lab), mm. P1 is the origin.

    Returns
    -------
    R_lab_tcs : ndarray, shape (n_samples, 3, 3)
        Columns are the TCS x, y, z axes in the frame of the markers. NaN where the sample is
        missing or degenerate.
    origin : ndarray, shape (n_samples, 3)
        The TCS origin (P1), mm.
    ok : ndarray of bool, shape (n_samples,)
        True where all three markers are present and not collinear (the sine of the angle at P1
        is at least ``COLLINEAR_SINE``).

    Examples
    --------
    >>> import numpy as np
    >>> R, o, ok = tcs_from_markers(np.zeros((1, 3)), np.array([[2.0, 0, 0]]),
    ...                             np.array([[1.0, 1, 0]]))
    >>> R[0].round(6).tolist()
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    """
    p1 = np.asarray(p1, dtype=float)
    p2 = np.asarray(p2, dtype=float)
    p3 = np.asarray(p3, dtype=float)
    a = p2 - p1
    b = p3 - p1
    na = np.linalg.norm(a, axis=-1)
    nb = np.linalg.norm(b, axis=-1)
    c = np.cross(a, b)
    nc = np.linalg.norm(c, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = np.isfinite(nc) & (nc >= COLLINEAR_SINE * na * nb) & (na > 0) & (nb > 0)
        x = a / na[..., None]
        z = c / nc[..., None]
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=-1)
    R[~ok] = np.nan
    return R, p1.copy(), ok


def relative_pose(
    R_lab_hand: np.ndarray, o_hand: np.ndarray, R_lab_thumb: np.ndarray, o_thumb: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pose of the thumb TCS in the hand TCS.

    Parameters
    ----------
    R_lab_hand, R_lab_thumb : ndarray, shape (n_samples, 3, 3)
        Orientations of the two TCS in the lab.
    o_hand, o_thumb : ndarray, shape (n_samples, 3)
        Their origins in the lab, mm.

    Returns
    -------
    R_hand_thumb : ndarray, shape (n_samples, 3, 3)
        ``Rm(k)`` of docs/method.md §1.
    p_hand : ndarray, shape (n_samples, 3)
        The thumb TCS origin in the hand TCS, ``pm(k)``, mm.
    """
    R_hand_thumb = np.einsum("nji,njk->nik", R_lab_hand, R_lab_thumb)
    p_hand = np.einsum("nji,nj->ni", R_lab_hand, o_thumb - o_hand)
    return R_hand_thumb, p_hand


def points_in_frame(R_lab_frame: np.ndarray, origin: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Express lab points in a moving frame.

    Parameters
    ----------
    R_lab_frame : ndarray, shape (n_samples, 3, 3)
        Frame orientation in the lab.
    origin : ndarray, shape (n_samples, 3)
        Frame origin in the lab, mm.
    points : ndarray, shape (n_samples, n_points, 3)
        Points in the lab, mm.

    Returns
    -------
    ndarray, shape (n_samples, n_points, 3)
        The points in the frame, mm.
    """
    return np.einsum("nji,npj->npi", R_lab_frame, points - origin[:, None, :])


def mirror_lab(markers: np.ndarray, axis: int = MIRROR_AXIS) -> np.ndarray:
    """Mirror lab coordinates (negate one lab axis), turning a left hand into a right hand.

    Parameters
    ----------
    markers : ndarray, shape (..., 3)
        Positions in the lab, mm.
    axis : int
        Lab axis to negate.

    Returns
    -------
    ndarray, shape (..., 3)
        A mirrored copy; the input is not modified. Mirroring twice is the identity.
    """
    out = np.array(markers, dtype=float, copy=True)
    out[..., axis] *= -1.0
    return out
