"""The :class:`Trial` value type: one recorded (or simulated) marker trial.

A trial holds the lab positions of every marker in a file, in millimetres, time-first and xyz-last,
with NaN where a marker was missing. Readers build it; the pipeline only ever reads it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cmcfit.errors import InputError

__all__ = ["Trial", "SEGMENT_MARKERS"]

#: The six markers of the protocol, in the order the pipeline uses them (design.md §1).
SEGMENT_MARKERS: tuple[str, ...] = ("H1", "H2", "H3", "T1", "T2", "T3")


@dataclass(frozen=True)
class Trial:
    """Marker trajectories of one trial.

    Parameters
    ----------
    markers : ndarray, shape (n_samples, n_markers, 3)
        Marker positions in the lab frame, mm. NaN where a marker is missing.
    labels : tuple of str, length n_markers
        Marker labels as stored in the file (padding stripped).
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

    def marker(self, label: str) -> np.ndarray:
        """Positions of one marker, shape (n_samples, 3), lab frame, mm.

        Raises :class:`~cmcfit.errors.InputError` if the label is absent or repeated.
        """
        hits = [i for i, s in enumerate(self.labels) if s == label]
        if not hits:
            raise InputError(
                self.source,
                f"no marker labelled {label!r} (labels: {', '.join(self.labels) or 'none'})",
            )
        if len(hits) > 1:
            raise InputError(
                self.source,
                f"marker label {label!r} appears {len(hits)} times; refusing to guess which",
            )
        return self.markers[:, hits[0], :]

    def select(self, labels: "list[str] | tuple[str, ...]") -> np.ndarray:
        """Positions of the given markers, shape (n_samples, len(labels), 3), lab frame, mm."""
        return np.stack([self.marker(lab) for lab in labels], axis=1)
