"""The marker map: which label in a marker file is which protocol marker.

The protocol has six markers, H1, H2, H3 on the hand and T1, T2, T3 on the thumb metacarpal
(:data:`cmcfit.io.trial.SEGMENT_MARKERS`); a lab names them as it likes. A :class:`MarkerMap`
says, for each protocol name, the label in the file. It comes from the command line
(``--map H1=RMC3B,H2=RMC3H,...``) or from a TOML protocol file, which may also say the side of
the hand and the reference directions used to sign the reported axes::

    side = "left"                 # optional: "right" or "left"

    [markers]                     # protocol name = label in the marker file
    H1 = "RMC3B"
    H2 = "RMC3H"
    H3 = "RMC2H"
    T1 = "RMC1BR"
    T2 = "RMC1HR"
    T3 = "RMC1HU"

    [reference]                   # optional, each a 3-vector (normalised on reading)
    fe_axis = [0.0, 0.0, 1.0]     # FE reference direction, hand technical frame
    aa_axis = [0.0, 1.0, 0.0]     # AA reference direction, thumb technical frame

Protocol names not given map to themselves (H1 → "H1", ...).

Built-in presets (``--map preset:NAME``, :meth:`MarkerMap.preset`, :data:`PRESETS`):
``default`` (the labels are H1, H2, H3, T1, T2, T3), ``vicon-right`` and ``vicon-left`` (the
labels RMC3B, RMC3H, RMC2H, RTMCB, RTMCH, RTMCU, or with an L prefix, as the phantom writes them;
each also sets the side).

A label that appears more than once in a file (C3D files do have them) is refused unless the map
picks one occurrence: ``LABEL#k`` is the k-th marker with that label, counting from 1 in file
order (``--map H1=RMC3B#2``); ``cmcfit markers FILE`` lists them under these names. A label
that is literally in the file (``"Marker#2"``) always means itself. When a label is not in the
file but exactly one ``SUBJECT:LABEL`` is (Vicon Nexus and Motive exports prefix the subject or
asset name), that one is used, and the log says so.

Examples
--------
>>> from cmcfit.io.markermap import MarkerMap
>>> mm = MarkerMap.from_string("H1=RMC3B, T3=RMC1HU")
>>> mm.labels["H1"], mm.labels["H2"], mm.labels["T3"]
('RMC3B', 'H2', 'RMC1HU')
>>> mm.file_labels
('RMC3B', 'H2', 'H3', 'T1', 'T2', 'RMC1HU')
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cmcfit.errors import InputError
from cmcfit.io.trial import SEGMENT_MARKERS, Trial, label_list

__all__ = ["PRESETS", "SIDES", "MarkerMap", "resolve_map"]

logger = logging.getLogger(__name__)

#: Values accepted for ``side``.
SIDES: tuple[str, ...] = ("right", "left")

_MAP_SOURCE = "--map"
_PRESET_PREFIX = "preset:"

#: The phantom's (and a common Vicon hand model's) labels without the side prefix; the same as
#: :data:`cmcfit.simulate.VICON_LABELS`, restated here so that ``cmcfit.io`` does not import the
#: simulator.
_VICON = {"H1": "MC3B", "H2": "MC3H", "H3": "MC2H", "T1": "TMCB", "T2": "TMCH", "T3": "TMCU"}

#: Built-in marker maps: name → (protocol name → file label, side or None, description).
PRESETS: dict[str, tuple[dict[str, str], str | None, str]] = {
    "default": ({}, None, "labels H1, H2, H3, T1, T2, T3"),
    "vicon-right": (
        {k: "R" + v for k, v in _VICON.items()},
        "right",
        "right hand, labels " + ", ".join("R" + v for v in _VICON.values()),
    ),
    "vicon-left": (
        {k: "L" + v for k, v in _VICON.items()},
        "left",
        "left hand, labels " + ", ".join("L" + v for v in _VICON.values()),
    ),
}
_TOP_LEVEL_KEYS = {"markers", "side", "reference", "name", "description"}
_REFERENCE_KEYS = {"fe_axis": "fe_reference", "aa_axis": "aa_reference"}


def _check_labels(source: str | Path | None, labels: dict[str, str]) -> dict[str, str]:
    """Validate a protocol-name → file-label mapping; return it complete and in protocol order."""
    for name, label in labels.items():
        if name not in SEGMENT_MARKERS:
            raise InputError(
                source,
                f"unknown protocol marker {name!r} (expected {', '.join(SEGMENT_MARKERS)})",
            )
        if not isinstance(label, str) or not label.strip():
            raise InputError(source, f"marker {name} needs a non-empty file label, got {label!r}")
    full = {name: labels.get(name, name).strip() for name in SEGMENT_MARKERS}
    seen: dict[str, str] = {}
    for name, label in full.items():
        if label in seen:
            raise InputError(
                source, f"file label {label!r} is given for both {seen[label]} and {name}"
            )
        seen[label] = name
    return full


def _check_side(source: str | Path | None, side: Any) -> str | None:
    if side is None:
        return None
    if not isinstance(side, str) or side.strip().lower() not in SIDES:
        raise InputError(source, f"side must be 'right' or 'left', got {side!r}")
    return side.strip().lower()


def _check_direction(
    source: str | Path | None, name: str, value: Any
) -> tuple[float, float, float] | None:
    if value is None:
        return None
    try:
        vec = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(source, f"{name} must be 3 numbers, got {value!r}") from None
    if vec.shape != (3,):
        raise InputError(source, f"{name} must be 3 numbers, got {value!r}")
    norm = float(np.linalg.norm(vec))
    if not math.isfinite(norm) or norm == 0:
        raise InputError(source, f"{name} must be a finite, non-zero direction, got {value!r}")
    unit = vec / norm
    return (float(unit[0]), float(unit[1]), float(unit[2]))


@dataclass(frozen=True)
class MarkerMap:
    """Which file label is each protocol marker, and optional protocol facts.

    Parameters
    ----------
    labels : dict of str to str
        Protocol name (H1, H2, H3, T1, T2, T3) → label in the marker file. Names left out map to
        themselves; the stored dict is complete and in protocol order.
    side : {"right", "left"} or None
        The hand, when the protocol says it.
    fe_reference : tuple of 3 floats or None
        Reference direction for the sign of the flexion–extension axis, unit vector, in the hand
        technical frame (the frame zh is expressed in).
    aa_reference : tuple of 3 floats or None
        Reference direction for the sign of the abduction–adduction axis, unit vector, in the
        thumb technical frame (the frame zt is expressed in).
    source : str or None
        Where the map came from (``"--map"``, a protocol file path, or None for the default).
    """

    labels: dict[str, str] = field(default_factory=dict)
    side: str | None = None
    fe_reference: tuple[float, float, float] | None = None
    aa_reference: tuple[float, float, float] | None = None
    source: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "labels", _check_labels(self.source, dict(self.labels)))
        object.__setattr__(self, "side", _check_side(self.source, self.side))
        object.__setattr__(
            self, "fe_reference", _check_direction(self.source, "fe_axis", self.fe_reference)
        )
        object.__setattr__(
            self, "aa_reference", _check_direction(self.source, "aa_axis", self.aa_reference)
        )

    def __hash__(self) -> int:
        return hash((tuple(self.labels.items()), self.side, self.fe_reference, self.aa_reference))

    # -- constructors -------------------------------------------------------------------------

    @classmethod
    def default(cls) -> MarkerMap:
        """The identity map: the file labels are H1, H2, H3, T1, T2, T3."""
        return cls({})

    @classmethod
    def preset(cls, name: str) -> MarkerMap:
        """A built-in map (:data:`PRESETS`): ``"default"``, ``"vicon-right"``, ``"vicon-left"``.

        Raises
        ------
        InputError
            If there is no preset of that name (the message lists them).
        """
        key = name.strip().lower()
        if key.startswith(_PRESET_PREFIX):
            key = key[len(_PRESET_PREFIX) :].strip()
        if key not in PRESETS:
            raise InputError(
                _MAP_SOURCE,
                f"unknown marker preset {name!r} (presets: {', '.join(PRESETS)})",
            )
        labels, side, _ = PRESETS[key]
        return cls(dict(labels), side=side, source=f"{_PRESET_PREFIX}{key}")

    @classmethod
    def from_string(cls, text: str) -> MarkerMap:
        """Parse the ``--map`` form ``"H1=RMC3B,H2=RMC3H,..."``.

        Pairs are separated by commas, white space around names and labels is ignored, and
        protocol names may be written in any case. Names not given map to themselves.

        Raises
        ------
        InputError
            If the text is empty, a pair is not ``NAME=LABEL``, a name is unknown or repeated,
            or one file label is given to two protocol markers. The message quotes the text.
        """
        if not isinstance(text, str) or not text.strip():
            raise InputError(_MAP_SOURCE, f"empty marker map {text!r}; expected H1=LABEL,...")
        labels: dict[str, str] = {}
        for pair in text.split(","):
            if not pair.strip():
                continue
            name, sep, label = pair.partition("=")
            name, label = name.strip(), label.strip()
            if not sep or not name or not label or "=" in label:
                raise InputError(
                    _MAP_SOURCE, f"malformed pair {pair.strip()!r} in {text!r}; expected NAME=LABEL"
                )
            key = name.upper()
            if key not in SEGMENT_MARKERS:
                raise InputError(
                    _MAP_SOURCE,
                    f"unknown protocol marker {name!r} in {text!r} "
                    f"(expected {', '.join(SEGMENT_MARKERS)})",
                )
            if key in labels:
                raise InputError(_MAP_SOURCE, f"{key} is given twice in {text!r}")
            labels[key] = label
        if not labels:
            raise InputError(_MAP_SOURCE, f"empty marker map {text!r}; expected H1=LABEL,...")
        try:
            return cls(labels, source=_MAP_SOURCE)
        except InputError as exc:
            raise InputError(_MAP_SOURCE, f"{exc.reason} in {text!r}") from None

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> MarkerMap:
        """Read a TOML protocol file (layout in the module docstring).

        Raises
        ------
        InputError
            If the file is missing, empty, not UTF-8, not valid TOML, has no ``[markers]``
            table, or holds an unknown marker name, a bad ``side`` or a bad reference axis.
        """
        import tomllib

        from cmcfit.io._common import read_input_text

        path = Path(path)
        text = read_input_text(path)
        try:
            doc = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise InputError(path, f"not valid TOML ({' '.join(str(exc).split())})") from None
        unknown = sorted(set(doc) - _TOP_LEVEL_KEYS)
        if unknown:
            logger.warning("%s: ignoring unknown protocol keys: %s", path, ", ".join(unknown))
        markers = doc.get("markers")
        if not isinstance(markers, dict):
            raise InputError(path, 'no [markers] table (H1 = "label", ...)')
        reference = doc.get("reference", {})
        if not isinstance(reference, dict):
            raise InputError(path, "'reference' must be a table with fe_axis and aa_axis")
        bad = sorted(set(reference) - set(_REFERENCE_KEYS))
        if bad:
            raise InputError(
                path, f"unknown key {bad[0]!r} in [reference] (expected fe_axis, aa_axis)"
            )
        return cls(
            markers,
            side=doc.get("side"),
            fe_reference=reference.get("fe_axis"),
            aa_reference=reference.get("aa_axis"),
            source=str(path),
        )

    # -- use ----------------------------------------------------------------------------------

    @property
    def file_labels(self) -> tuple[str, ...]:
        """File labels in protocol order (H1, H2, H3, T1, T2, T3)."""
        return tuple(self.labels[name] for name in SEGMENT_MARKERS)

    def indices(self, trial: Trial) -> list[int]:
        """Marker index in ``trial`` of each protocol marker, in protocol order.

        Raises
        ------
        InputError
            Naming the trial's file, if a mapped label is missing from it (the message names the
            protocol marker and the label), appears more than once and the map does not pick
            one (``LABEL#k``), or two protocol markers resolve to the same marker.
        """
        out: list[int] = []
        for name in SEGMENT_MARKERS:
            out.append(_resolve(trial, name, self.labels[name]))
        seen: dict[int, str] = {}
        for name, index in zip(SEGMENT_MARKERS, out):
            if index in seen:
                raise InputError(
                    trial.source,
                    f"protocol markers {seen[index]} and {name} both resolve to marker "
                    f"{index + 1} ({trial.labels[index]!r})",
                )
            seen[index] = name
        return out

    def apply(self, trial: Trial) -> np.ndarray:
        """The six protocol markers of a trial, in protocol order.

        Parameters
        ----------
        trial : Trial
            Any trial; markers in the file that the map does not name are ignored.

        Returns
        -------
        ndarray, shape (n_samples, 6, 3)
            Positions of H1, H2, H3, T1, T2, T3, lab frame, mm, NaN for gaps (a new array).

        Raises
        ------
        InputError
            As :meth:`indices`.
        """
        return trial.markers[:, self.indices(trial), :]  # fancy indexing: a new array


def _resolve(trial: Trial, name: str, label: str) -> int:
    """Index of the marker ``label`` names for protocol marker ``name`` (see module docs)."""
    hits = trial.indices(label)
    if len(hits) == 1:
        return hits[0]
    if len(hits) > 1:
        where = ", ".join(str(i + 1) for i in hits[:10]) + (", ..." if len(hits) > 10 else "")
        raise InputError(
            trial.source,
            f"protocol marker {name} is mapped to label {label!r}, which appears {len(hits)} "
            f"times in the file (markers {where}); pick one in the map, e.g. "
            f"{name}={label}#{len(hits)} for the last (occurrences count from 1)",
        )
    base, sep, k = label.rpartition("#")
    if sep and base and k.isdigit() and trial.indices(base):
        try:
            return trial.find(label)
        except InputError as exc:
            raise InputError(trial.source, f"protocol marker {name}: {exc.reason}") from None
    prefixed = [i for i, s in enumerate(trial.labels) if s.endswith(":" + label)]
    if len(prefixed) == 1:
        logger.info(
            "%s: protocol marker %s: using %r for label %r",
            trial.source,
            name,
            trial.labels[prefixed[0]],
            label,
        )
        return prefixed[0]
    if len(prefixed) > 1:
        raise InputError(
            trial.source,
            f"protocol marker {name} is mapped to label {label!r}, which is not in the file; "
            f"{len(prefixed)} labels end with ':{label}' "
            f"({', '.join(trial.labels[i] for i in prefixed[:6])}): name one in the map",
        )
    raise InputError(
        trial.source,
        f"protocol marker {name} is mapped to label {label!r}, which is not in the "
        f"file (labels: {label_list(trial.labels)})",
    )


def resolve_map(spec: MarkerMap | str | os.PathLike | None) -> MarkerMap:
    """Turn what the user gave into a :class:`MarkerMap`.

    Parameters
    ----------
    spec : MarkerMap, str, path-like or None
        None for the identity map; ``"preset:NAME"`` for a built-in map (:data:`PRESETS`); a
        ``--map`` string (``"H1=RMC3B,..."``); or a path to a ``.toml`` protocol file (a
        :class:`~pathlib.Path` is always read as one).

    Raises
    ------
    InputError
        If the string is neither ``NAME=LABEL`` pairs nor a ``.toml`` path, or as
        :meth:`MarkerMap.from_string` and :meth:`MarkerMap.from_toml`.
    """
    if spec is None:
        return MarkerMap.default()
    if isinstance(spec, MarkerMap):
        return spec
    if isinstance(spec, os.PathLike):
        return MarkerMap.from_toml(spec)
    if not isinstance(spec, str):
        raise InputError(_MAP_SOURCE, f"expected a marker map string or path, got {spec!r}")
    text = spec.strip()
    if text.lower().startswith(_PRESET_PREFIX):
        return MarkerMap.preset(text)
    if text.lower().endswith(".toml"):
        return MarkerMap.from_toml(text)
    if "=" in text:
        return MarkerMap.from_string(text)
    raise InputError(
        _MAP_SOURCE,
        f"{spec!r} is neither NAME=LABEL pairs (H1=RMC3B,...), a preset:NAME "
        f"({', '.join(PRESETS)}) nor a .toml file",
    )
