"""The :class:`Trial` value type: one recorded (or simulated) marker trial.

A trial holds the lab positions of every marker in a file, in millimetres, time-first and xyz-last,
with NaN where a marker was missing. Readers build it; the pipeline only ever reads it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cmcfit.errors import InputError

__all__ = ["SEGMENT_MARKERS", "Trial", "label_list"]

#: The six markers of the protocol, in the order the pipeline uses them (docs/method.md §1).
SEGMENT_MARKERS: tuple[str, ...] = ("H1", "H2", "H3", "T1", "T2", "T3")


@dataclass(frozen=True)
class Trial:
    """Marker trajectories of one trial.

    Parameters
    ----------
    markers : ndarray, shape (n_samples, n_markers, 3)
        Marker positions in the lab frame, mm. NaN where a marker is missing.
    labels : tuple of str, length n_markers
        Marker labels as stored in the file (padding stripped; the readers turn a character
        that is not printable, such as a control character, into ``?``).
    rate_hz : float
        Sampling rate, Hz (> 0).
    source : str
        Where the trial came from (a path, or a description for generated data).
    time_s : ndarray, shape (n_samples,), optional
        Sample times, s. Defaults to ``arange(n_samples) / rate_hz``.
    units : str
        Length unit as stored in the source (the arrays are always mm).
    format : str
        Source format: ``"trc"``, ``"csv"``, ``"c3d"`` or ``"memory"``.
    meta : dict
        Format-specific facts (e.g. the C3D processor type), for ``cmcfit markers``.
    """

    markers: np.ndarray
    labels: tuple[str, ...]
    rate_hz: float
    source: str = "<memory>"
    time_s: np.ndarray | None = None
    units: str = "mm"
    format: str = "memory"
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        markers = np.asarray(self.markers, dtype=float)
        if markers.ndim != 3 or markers.shape[2] != 3:
            raise InputError(
                self.source,
                f"expected markers with shape (n_samples, n_markers, 3), got {markers.shape}",
            )
        labels = tuple(str(s) for s in self.labels)
        if len(labels) != markers.shape[1]:
            raise InputError(
                self.source, f"{len(labels)} labels for {markers.shape[1]} markers"
            )
        if not np.isfinite(self.rate_hz) or self.rate_hz <= 0:
            raise InputError(self.source, f"sampling rate must be positive, got {self.rate_hz}")
        markers = np.where(np.isfinite(markers), markers, np.nan)
        if self.time_s is None:
            time_s = np.arange(markers.shape[0]) / float(self.rate_hz)
        else:
            time_s = np.asarray(self.time_s, dtype=float)
            if time_s.shape != (markers.shape[0],):
                raise InputError(
                    self.source,
                    f"expected time_s with shape ({markers.shape[0]},), got {time_s.shape}",
                )
        markers.setflags(write=False)
        time_s.setflags(write=False)
        object.__setattr__(self, "markers", markers)
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "rate_hz", float(self.rate_hz))
        object.__setattr__(self, "time_s", time_s)

    @property
    def n_samples(self) -> int:
        """Number of time samples."""
        return int(self.markers.shape[0])

    def indices(self, label: str) -> list[int]:
        """Marker indices (0-based, file order) whose label is exactly ``label``."""
        return [i for i, s in enumerate(self.labels) if s == label]

    @property
    def selectors(self) -> tuple[str, ...]:
        """One name per marker that picks it out: its label, or ``LABEL#k`` (k = 1, 2, ...,
        in file order) for a label that appears more than once."""
        counts: dict[str, int] = {}
        for s in self.labels:
            counts[s] = counts.get(s, 0) + 1
        seen: dict[str, int] = {}
        out = []
        for s in self.labels:
            if counts[s] == 1:
                out.append(s)
            else:
                seen[s] = seen.get(s, 0) + 1
                out.append(f"{s}#{seen[s]}")
        return tuple(out)

    def find(self, selector: str) -> int:
        """Index of the marker named by ``selector``: a label, or ``LABEL#k`` for the k-th
        (1-based, file order) of a repeated label.

        A label that is literally in the file wins over the ``#k`` reading, so a label such as
        ``"Marker#2"`` still finds itself.

        Raises
        ------
        InputError
            If no marker has the label, the label repeats (naming how many times, where, and
            how to pick one), or ``#k`` asks for an occurrence the file does not have.
        """
        hits = self.indices(selector)
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            raise InputError(self.source, _repeated_message(selector, hits))
        base, sep, k = selector.rpartition("#")
        if sep and base and k.isdigit():
            hits = self.indices(base)
            j = int(k)
            if hits and 1 <= j <= len(hits):
                return hits[j - 1]
            if hits:
                raise InputError(
                    self.source,
                    f"{selector!r} asks for occurrence {j} of label {base!r}, which appears "
                    f"{len(hits)} time{'s' if len(hits) > 1 else ''} (occurrences count from 1)",
                )
        raise InputError(
            self.source, f"no marker labelled {selector!r} (labels: {label_list(self.labels)})"
        )

    def marker(self, label: str) -> np.ndarray:
        """Positions of one marker, shape (n_samples, 3), lab frame, mm.

        ``label`` is a label or a ``LABEL#k`` selector (:meth:`find`). Raises
        :class:`~cmcfit.errors.InputError` if the label is absent, or repeated without ``#k``.
        """
        return self.markers[:, self.find(label), :]


def printable(label: str) -> str:
    """``label`` with every character that is not printable (control characters, line
    breaks, tabs) replaced by ``?``: what readers do to the labels they find."""
    if label.isprintable():
        return label
    return "".join(ch if ch.isprintable() else "?" for ch in label)


def label_list(labels: tuple[str, ...] | list[str], limit: int = 24) -> str:
    """Labels for a message: comma-separated, at most ``limit`` of them, then a count."""
    if not labels:
        return "none"
    shown = ", ".join(labels[:limit])
    return shown if len(labels) <= limit else f"{shown}, ... ({len(labels)} in all)"


def _repeated_message(label: str, hits: list[int]) -> str:
    where = ", ".join(str(i + 1) for i in hits[:10]) + (", ..." if len(hits) > 10 else "")
    joiner = " or " if len(hits) == 2 else " to "
    picks = f"{label}#1{joiner}{label}#{len(hits)}"
    return (
        f"marker label {label!r} appears {len(hits)} times (markers {where}); refusing to guess "
        f"which: name one as {picks}"
    )
