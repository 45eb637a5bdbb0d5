"""Technical coordinate systems (TCS) from three markers, relative poses, and mirroring.

Segments with more than three markers (clusters) get their pose per sample by least squares,
a rigid-body fit of the marker cloud (Söderkvist & Wedin 1993, "Determining the movements of the
skeleton using well-configured markers", J Biomech 26:1473; Challis 1995, J Biomech 28:733):
:func:`cluster_reference`, :func:`fit_rigid` and :func:`fitted_axis_markers`. The axis
convention stays the three-marker one, applied to the fitted positions of the segment's three
axis markers, so a TCS means the same thing with three markers or with twenty.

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
    "cluster_reference",
    "fit_rigid",
    "fitted_axis_markers",
    "frame_statement",
    "hand_tcs",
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


#: Sides of the H1–H2 line on which a marker set may put H3 (:func:`hand_tcs`).
H3_SIDES: tuple[str, ...] = ("radial", "ulnar")


def hand_tcs(
    h1: np.ndarray, h2: np.ndarray, h3: np.ndarray, *, h3_side: str = "radial"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The hand TCS of the documented convention: x distal, y radial, z dorsal (right hand).

    The three-marker rule (:func:`tcs_from_markers`) gives y toward H3; the standard protocol
    puts H3 radial of the H1–H2 line (the 2nd metacarpal's head beside the 3rd's), so y is
    radial and z dorsal. A marker set whose H3 sits ulnar of the line (``h3_side="ulnar"``,
    e.g. the Heidelberg set: H1 = CMC2, H2 = MP2, H3 = MP3) gives the frame turned 180° about
    x; here it is turned back, so that the convention holds for every protocol.

    Parameters
    ----------
    h1, h2, h3 : ndarray, shape (n_samples, 3)
        Hand markers, lab frame (mirrored already for a left hand), mm.
    h3_side : {"radial", "ulnar"}
        Where H3 sits relative to the H1–H2 line.

    Returns
    -------
    R_lab_hand, origin, ok
        As :func:`tcs_from_markers`.

    Examples
    --------
    >>> import numpy as np
    >>> R, _, _ = hand_tcs(np.zeros((1, 3)), np.array([[2.0, 0, 0]]), np.array([[1.0, -1, 0]]),
    ...                    h3_side="ulnar")
    >>> (R[0].round(6) + 0.0).tolist()
    [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    """
    if h3_side not in H3_SIDES:
        raise ValueError(f"Expected `h3_side` in {H3_SIDES}, got {h3_side!r}")
    R, o, ok = tcs_from_markers(h1, h2, h3)
    if h3_side == "ulnar":
        R = R.copy()
        R[..., 1] *= -1.0
        R[..., 2] *= -1.0
    return R, o, ok


def frame_statement(markers: np.ndarray, *, h3_side: str = "radial", side: str = "right",
                    labels: tuple[str, ...] = ("H1", "H2", "H3")) -> str:
    """What hand frame a marker map gives on a trial, and whether the data agree with the
    convention (x distal, y radial, z dorsal): a thumb lies radial and palmar of the hand.

    Parameters
    ----------
    markers : ndarray, shape (n_samples, 6, 3)
        H1, H2, H3, T1, T2, T3 as the map picks them, lab frame, mm (not mirrored).
    h3_side : {"radial", "ulnar"}
        The map's side of H3 (:func:`hand_tcs`).
    side : {"right", "left"}
        The hand (a left hand is mirrored first).
    labels : tuple of str
        The file labels of H1, H2, H3, for the sentence.

    Returns
    -------
    str
        One sentence, e.g. ``"hand TCS x CMC2→MP2 (distal), MP3 ulnar of that line: the thumb
        markers lie at y = +35.1, z = -33.0 mm, radial and palmar as documented"``.
    """
    m = np.asarray(markers, dtype=float)
    if side == "left":
        m = mirror_lab(m)
    R, o, ok = hand_tcs(m[:, 0], m[:, 1], m[:, 2], h3_side=h3_side)
    ok &= np.all(np.isfinite(m[:, 3:]), axis=(1, 2))
    head = (f"hand TCS ({side} hand) x {labels[0]}→{labels[1]} (distal), {labels[2]} "
            f"{h3_side} of that line")
    if not ok.any():
        return head + ": no sample has all six markers to check it"
    p = points_in_frame(R[ok], o[ok], m[ok, 3:]).reshape(-1, 3).mean(axis=0)
    where = f"the thumb markers lie at y = {p[1]:+.1f}, z = {p[2]:+.1f} mm"
    if p[1] > 0 and p[2] < 0:
        return f"{head}: {where}, radial and palmar as documented"
    if p[1] <= 0 and p[2] >= 0:
        why = "ulnar and dorsal: H3 is on the other side (H2/H3 swapped, or h3_side)"
    elif p[2] >= 0:
        why = "dorsal: a mirrored frame (check --side)"
    else:
        why = "ulnar: check --side and H2/H3"
    return f"{head}: {where}, {why}, not the documented frame"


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


def cluster_reference(points: np.ndarray, axes: tuple[int, int, int] = (0, 1, 2)) -> np.ndarray:
    """Mean shape of a marker cluster, in the TCS of its three axis markers.

    Parameters
    ----------
    points : ndarray, shape (n_samples, n_markers, 3)
        The segment's markers in the lab, mm, NaN for gaps (n_markers >= 3).
    axes : tuple of 3 int
        Which markers are P1, P2, P3 of the TCS convention (:func:`tcs_from_markers`).

    Returns
    -------
    ndarray, shape (n_markers, 3)
        Each marker's mean position in that TCS over the samples where every marker is present
        and the TCS is defined, mm.

    Raises
    ------
    ValueError
        If no sample has every marker of the cluster with a defined TCS.
    """
    points = np.asarray(points, dtype=float)
    R, origin, ok = tcs_from_markers(points[:, axes[0]], points[:, axes[1]], points[:, axes[2]])
    ok &= np.isfinite(points).all(axis=(1, 2))
    if not ok.any():
        raise ValueError("no sample has every marker of the cluster")
    local = points_in_frame(R[ok], origin[ok], points[ok])
    return local.mean(axis=0)


def fit_rigid(
    reference: np.ndarray, points: np.ndarray, *, min_markers: int = 3
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares rigid motion carrying a reference cloud onto measured markers, per sample.

    Minimises ``sum_i |R a_i + t - b_i|^2`` over the markers present in each sample, by the
    singular value decomposition of their cross-covariance (Söderkvist & Wedin 1993), with the
    determinant sign fixed so that ``R`` is a rotation, not a reflection.

    Parameters
    ----------
    reference : ndarray, shape (n_markers, 3)
        Marker positions in the segment's frame, mm (e.g. :func:`cluster_reference`).
    points : ndarray, shape (n_samples, n_markers, 3)
        Measured positions, lab frame, mm, NaN for gaps.
    min_markers : int
        Fewest markers present for a sample to count (at least 3).

    Returns
    -------
    R_lab_ref : ndarray, shape (n_samples, 3, 3)
        Rotation from the reference frame to the lab; NaN where the sample is not usable.
    t_lab : ndarray, shape (n_samples, 3)
        Translation, mm, so that ``b ≈ R_lab_ref @ a + t_lab``.
    ok : ndarray of bool, shape (n_samples,)
        Samples with at least ``min_markers`` markers present, not (nearly) collinear.
    rms : ndarray, shape (n_samples,)
        Root-mean-square residual of the present markers, mm (NaN where not ``ok``).

    Examples
    --------
    >>> import numpy as np
    >>> ref = np.array([[0.0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 10]])
    >>> R, t, ok, rms = fit_rigid(ref, (ref + [1.0, 2, 3])[None])
    >>> bool(ok[0]), t[0].round(9).tolist(), float(rms[0].round(9))
    (True, [1.0, 2.0, 3.0], 0.0)
    """
    a = np.asarray(reference, dtype=float)
    b = np.asarray(points, dtype=float)
    w = np.isfinite(b).all(axis=2)
    count = w.sum(axis=1)
    wf = w.astype(float)
    safe = np.maximum(count, 1)[:, None]
    bz = np.where(w[..., None], b, 0.0)
    ca = (wf @ a) / safe
    cb = np.einsum("nm,nmi->ni", wf, bz) / safe
    da = (a[None, :, :] - ca[:, None, :]) * wf[..., None]
    db = (bz - cb[:, None, :]) * wf[..., None]
    H = np.einsum("nmi,nmj->nij", da, db)
    U, S, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.einsum("nji,nkj->nik", Vt, U)))
    d[d == 0] = 1.0
    D = np.zeros_like(H)
    D[:, 0, 0] = 1.0
    D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    R = np.einsum("nji,njk,nlk->nil", Vt, D, U)
    t = cb - np.einsum("nij,nj->ni", R, ca)
    scale = np.maximum(S[:, 0], np.finfo(float).tiny)
    ok = (count >= max(3, min_markers)) & (S[:, 1] >= COLLINEAR_SINE**2 * scale)
    resid = (np.einsum("nij,mj->nmi", R, a) + t[:, None, :] - bz) * wf[..., None]
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.sqrt(np.einsum("nmi,nmi->n", resid, resid) / safe[:, 0])
    R[~ok] = np.nan
    t[~ok] = np.nan
    rms[~ok] = np.nan
    return R, t, ok, rms


def fitted_axis_markers(
    points: np.ndarray, axes: tuple[int, int, int] = (0, 1, 2)
) -> np.ndarray:
    """Least-squares positions of a cluster's three axis markers, per sample.

    The cluster's mean shape (:func:`cluster_reference`) is fitted to every sample
    (:func:`fit_rigid`), and the fitted positions of the axis markers P1, P2, P3 are returned:
    :func:`tcs_from_markers` of them is the segment's TCS by least squares, with the
    three-marker axis convention. A sample keeps its pose while any three markers of the
    cluster are seen.

    Parameters
    ----------
    points : ndarray, shape (n_samples, n_markers, 3)
        The segment's markers, lab frame, mm, NaN for gaps (n_markers >= 3).
    axes : tuple of 3 int
        Indices of P1, P2, P3 in ``points``.

    Returns
    -------
    ndarray, shape (n_samples, 3, 3)
        Fitted P1, P2, P3 (axis 1), lab frame, mm; NaN where fewer than three markers are
        present or they are collinear.

    Raises
    ------
    ValueError
        As :func:`cluster_reference`.
    """
    reference = cluster_reference(points, axes)
    R, t, ok, _ = fit_rigid(reference, points)
    out = np.einsum("nij,mj->nmi", R, reference[list(axes)]) + t[:, None, :]
    out[~ok] = np.nan
    return out
