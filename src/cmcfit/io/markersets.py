"""Known hand marker sets: which built-in map fits a file's labels (for ``cmcfit markers``).

A preset fits a trial when each of its six file labels names exactly one marker of the trial,
either literally or as the one ``SUBJECT:LABEL`` ending in it (Vicon Nexus and Motive prefix
the subject or asset). :func:`propose` returns the fitting presets as ready ``--map`` values,
with the warnings the map would give (a marker on another bone than its segment's).
"""

from __future__ import annotations

from dataclasses import dataclass

from cmcfit.errors import InputError
from cmcfit.io.markermap import PRESETS, MarkerMap
from cmcfit.io.trial import SEGMENT_MARKERS, Trial

__all__ = ["Proposal", "propose"]


@dataclass(frozen=True)
class Proposal:
    """A built-in map that fits a trial's labels.

    Attributes
    ----------
    preset : str
        The preset's name (``--map preset:NAME``).
    labels : dict of str to str
        Protocol marker → the label in the file that it resolves to.
    warnings : tuple of str
        What applying the map would warn about (borrowed markers).
    description : str
        The preset's one-line description.
    frame : str
        The hand frame the map gives on the trial, checked against the convention
        (:func:`cmcfit.frames.frame_statement`); empty if not computed.
    """

    preset: str
    labels: dict[str, str]
    warnings: tuple[str, ...]
    description: str
    frame: str = ""

    @property
    def option(self) -> str:
        """The ``--map`` value: the preset, or explicit pairs when prefixed labels are used."""
        own = PRESETS[self.preset][0]
        if all(self.labels[k] == own.get(k, k) for k in SEGMENT_MARKERS):
            return f"preset:{self.preset}"
        return ",".join(f"{k}={v}" for k, v in self.labels.items())

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return {
            "preset": self.preset,
            "map": self.option,
            "labels": dict(self.labels),
            "warnings": list(self.warnings),
            "description": self.description,
            "frame": self.frame,
        }


def _find(trial: Trial, label: str) -> str | None:
    hits = trial.indices(label)
    if len(hits) == 1:
        return label
    if hits:
        return None
    prefixed = [s for s in trial.labels if s.endswith(":" + label)]
    return prefixed[0] if len(prefixed) == 1 and trial.labels.count(prefixed[0]) == 1 else None


def _frame(trial: Trial, found: dict[str, str], mm: MarkerMap) -> str:
    from cmcfit.frames import frame_statement

    m = MarkerMap(dict(found), h3_side=mm.h3_side)
    try:
        markers = trial.markers[:, m.indices(trial), :]
    except InputError:  # a label the map cannot resolve: the proposal says nothing of the frame
        return ""
    return frame_statement(markers, h3_side=mm.h3_side, side=mm.side or "right",
                           labels=tuple(found[k] for k in ("H1", "H2", "H3")))


def propose(trial: Trial) -> list[Proposal]:
    """The built-in maps whose six labels are all in ``trial``, each label once.

    Parameters
    ----------
    trial : Trial

    Returns
    -------
    list of Proposal
        In :data:`~cmcfit.io.markermap.PRESETS` order; empty if none fits.
    """
    out = []
    for name, (labels, _, description) in PRESETS.items():
        found: dict[str, str] = {}
        for key in SEGMENT_MARKERS:
            hit = _find(trial, labels.get(key, key))
            if hit is None:
                break
            found[key] = hit
        else:
            mm = MarkerMap.preset(name)
            out.append(Proposal(name, found, tuple(mm.borrowed()), description,
                                _frame(trial, found, mm)))
    return out
