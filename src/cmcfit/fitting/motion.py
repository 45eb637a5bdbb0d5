"""Relative motion of the thumb metacarpal in the hand TCS, prepared once per repetition.

:func:`relative_motion` turns the six protocol markers of a trial into what every cost evaluation
needs: the measured orientations ``Rm(k)``, the three thumb markers in the hand TCS, and the O(N)
sums of the location least squares that do not depend on the candidate axes (docs/method.md §2).
Everything here is computed once; the search only reads it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from cmcfit.errors import FitError
from cmcfit.frames import hand_tcs, mirror_lab, points_in_frame, relative_pose, tcs_from_markers

__all__ = ["MIN_SAMPLES", "RelativeMotion", "concatenate", "relative_motion"]

#: Fewest usable samples a repetition may have.
MIN_SAMPLES = 100


@dataclass(frozen=True)
class RelativeMotion:
    """Measured thumb motion relative to the hand, with the precomputed least-squares sums.

    Attributes
    ----------
    R : ndarray, shape (n, 3, 3)
        ``Rm(k)``, thumb TCS orientation in the hand TCS, for the usable samples.
    p : ndarray, shape (n, 3, 3)
        ``pm1..pm3(k)``: T1, T2, T3 in the hand TCS, mm (axis 1 is the marker).
    keep : ndarray of bool, shape (n_samples,)
        Which samples of the source trial are usable (all six markers present, frames defined).
    offset : ndarray, shape (3,)
        Mean thumb-marker position in the hand TCS, mm. The sums below are of the positions
        relative to it (``pmi − offset``), which keeps the normal equations well scaled.
    p_sum : ndarray, shape (n, 3)
        ``Σ_i (pmi(k) − offset)``, mm.
    sum_R : ndarray, shape (3, 3)
        ``Σ_k Rm(k)``.
    sum_p : ndarray, shape (3,)
        ``Σ_k Σ_i (pmi(k) − offset)``, mm (zero up to rounding).
    sum_Rtp : ndarray, shape (3, 3)
        Row i is ``Σ_k Rm(k)^T (pmi(k) − offset)``, mm.
    sum_pp : float
        ``Σ_k Σ_i |pmi(k) − offset|²``, mm².
    R_soa : ndarray, shape (9, n)
        ``Rm`` as structure-of-arrays (row ``3 i + j`` is ``Rm[:, i, j]``), for the kernels.
    p_sum_soa : ndarray, shape (3, n)
        ``p_sum`` transposed, for the kernels.
    p_soa : ndarray, shape (9, n)
        Centred thumb markers, row ``3 i + j`` = coordinate j of marker i, for the kernels, mm.
    source : str
        What the data came from (for messages).
    mirrored : bool
        True if the lab coordinates were mirrored (a left hand).
    n_damaged : int
        Rows of the source file that its reader dropped as damaged (not in ``keep``); counted
        in :attr:`n_dropped`.
    """

    R: np.ndarray
    p: np.ndarray
    keep: np.ndarray
    offset: np.ndarray
    p_sum: np.ndarray
    sum_R: np.ndarray
    sum_p: np.ndarray
    sum_Rtp: np.ndarray
    sum_pp: float
    R_soa: np.ndarray
    p_sum_soa: np.ndarray
    p_soa: np.ndarray
    source: str = "<memory>"
    mirrored: bool = False
    n_damaged: int = 0

    @property
    def n(self) -> int:
        """Number of usable samples."""
        return int(self.R.shape[0])

    @property
    def n_dropped(self) -> int:
        """Samples of the source dropped because a marker was missing or a frame undefined, or
        because the file's row was damaged."""
        return int(self.keep.size - self.n) + int(self.n_damaged)

    def subsample(self, max_samples: int) -> RelativeMotion:
        """Every k-th sample, with k the smallest stride that leaves at most ``max_samples``."""
        step = max(1, -(-self.n // max_samples))
        if step == 1:
            return self
        return RelativeMotion.from_arrays(self.R[::step], self.p[::step], source=self.source,
                                          mirrored=self.mirrored)

    @classmethod
    def from_arrays(
        cls,
        R: np.ndarray,
        p: np.ndarray,
        keep: np.ndarray | None = None,
        *,
        source: str = "<memory>",
        mirrored: bool = False,
    ) -> RelativeMotion:
        """Build from ``Rm`` (n, 3, 3) and the thumb markers in the hand TCS (n, 3, 3), mm."""
        R = np.ascontiguousarray(R, dtype=float)
        p = np.ascontiguousarray(p, dtype=float)
        if keep is None:
            keep = np.ones(R.shape[0], dtype=bool)
        offset = p.mean(axis=(0, 1))
        pc = p - offset
        p_sum = pc.sum(axis=1)
        return cls(
            R=R,
            p=p,
            keep=np.asarray(keep, dtype=bool),
            offset=offset,
            p_sum=p_sum,
            sum_R=R.sum(axis=0),
            sum_p=p_sum.sum(axis=0),
            sum_Rtp=np.einsum("nji,nmj->mi", R, pc),
            sum_pp=float(np.einsum("nmi,nmi->", pc, pc)),
            R_soa=np.ascontiguousarray(R.reshape(-1, 9).T),
            p_sum_soa=np.ascontiguousarray(p_sum.T),
            p_soa=np.ascontiguousarray(pc.reshape(-1, 9).T),
            source=source,
            mirrored=mirrored,
        )


def relative_motion(
    markers: np.ndarray,
    *,
    mirror: bool = False,
    source: str = "<memory>",
    min_samples: int = MIN_SAMPLES,
    h3_side: str = "radial",
) -> RelativeMotion:
    """Prepare one repetition from the six protocol markers.

    Parameters
    ----------
    markers : ndarray, shape (n_samples, 6, 3)
        H1, H2, H3, T1, T2, T3 in the lab frame, mm; NaN where missing.
    mirror : bool
        Mirror the lab coordinates first (left hand, docs/conventions.md).
    source : str
        Name of the data for messages.
    min_samples : int
        Fewest usable samples accepted (a fit needs ``MIN_SAMPLES``; applying a model, one).
    h3_side : {"radial", "ulnar"}
        Where H3 sits relative to the H1–H2 line (:func:`cmcfit.frames.hand_tcs`): the hand
        TCS is x distal, y radial, z dorsal either way.

    Returns
    -------
    RelativeMotion

    Raises
    ------
    FitError
        If fewer than ``min_samples`` samples are usable, naming why (missing markers or
        collinear markers).
    """
    m = np.asarray(markers, dtype=float)
    if m.ndim != 3 or m.shape[1:] != (6, 3):
        raise FitError(source, f"expected markers with shape (n_samples, 6, 3), got {m.shape}")
    if mirror:
        m = mirror_lab(m)
    present = np.all(np.isfinite(m), axis=(1, 2))
    R_lab_hand, o_hand, ok_h = hand_tcs(m[:, 0], m[:, 1], m[:, 2], h3_side=h3_side)
    R_lab_thumb, o_thumb, ok_t = tcs_from_markers(m[:, 3], m[:, 4], m[:, 5])
    keep = present & ok_h & ok_t
    n = int(keep.sum())
    if n < max(min_samples, 1):
        if not present.any():
            why = "no sample has all six markers (H1..H3, T1..T3)"
        elif not (present & ok_h).any():
            why = "the hand markers H1, H2, H3 are collinear in every sample"
        elif not (present & ok_t).any():
            why = "the thumb markers T1, T2, T3 are collinear in every sample"
        else:
            why = f"only {n} usable samples (at least {min_samples} needed)"
        raise FitError(source, why)
    R, _ = relative_pose(R_lab_hand[keep], o_hand[keep], R_lab_thumb[keep], o_thumb[keep])
    p = points_in_frame(R_lab_hand[keep], o_hand[keep], m[keep, 3:6])
    return RelativeMotion.from_arrays(R, p, keep, source=source, mirrored=mirror)


def concatenate(parts: list[RelativeMotion]) -> RelativeMotion:
    """Join repetitions of the same hand into one data set (sums add)."""
    if len(parts) == 1:
        return parts[0]
    joined = RelativeMotion.from_arrays(
        np.concatenate([q.R for q in parts]),
        np.concatenate([q.p for q in parts]),
        np.concatenate([q.keep for q in parts]),
        source=" + ".join(q.source for q in parts),
        mirrored=parts[0].mirrored,
    )
    n_damaged = sum(q.n_damaged for q in parts)
    return replace(joined, n_damaged=n_damaged) if n_damaged else joined
