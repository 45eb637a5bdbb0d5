"""The marker map: which label in a marker file is which protocol marker.

The protocol has six markers, H1, H2, H3 on the hand and T1, T2, T3 on the thumb metacarpal
(:data:`cmcfit.io.trial.SEGMENT_MARKERS`); a lab names them as it likes. A :class:`MarkerMap`
says, for each protocol name, the label in the file. It comes from the command line
(``--map H1=RMC3B,H2=RMC3H,...``) or from a TOML protocol file, which may also say the side of
the hand and the reference directions used to sign the reported axes::

    side = "left"                 # optional: "right" or "left"
    h3_side = "radial"            # optional: "radial" (the protocol's) or "ulnar"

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

Protocol names not given map to themselves (H1 → "H1", ...). ``h3_side`` says on which side of
the H1–H2 line the marker set puts H3; the hand TCS is x distal, y radial, z dorsal either way
(:func:`cmcfit.frames.hand_tcs`). The ``qualisys-heidelberg`` preset has it ``ulnar``.

Segments of three or more markers (clusters) and where markers sit, also in the protocol file::

    [segments.hand]               # the first three (or `axes`) are H1, H2, H3
    markers = ["CMC2", "MP2", "MP3", "CMC5"]
    bone = ["second metacarpal", "third metacarpal"]   # optional

    [segments.thumb]
    markers = ["CMC1", "MP1", "IP"]
    axes = ["CMC1", "MP1", "IP"]  # optional: origin, x toward, plane marker
    bone = "thumb metacarpal"

    [bones]                       # optional: file label = the bone it sits on
    IP = "thumb proximal phalanx"

The axis convention is always the three-marker one (origin P1, x toward P2, z normal to the
plane of P1, P2, P3), applied to the segment's three axis markers. A segment of more than three
markers gets them by least squares: the cluster's mean shape is fitted to every sample
(:func:`cmcfit.frames.fitted_axis_markers`, Söderkvist & Wedin 1993), so its frame uses every
marker and survives the loss of any but three. A marker whose ``[bones]`` entry is not one of
its segment's ``bone`` values is warned about whenever the map is applied (the Heidelberg thumb
"segment" borrows IP from the proximal phalanx). With three markers a segment is computed
exactly as without ``[segments]``.

Built-in presets (``--map preset:NAME``, :meth:`MarkerMap.preset`, :data:`PRESETS`):
``default`` (the labels are H1, H2, H3, T1, T2, T3), ``vicon-right`` and ``vicon-left`` (the
labels RMC3B, RMC3H, RMC2H, RTMCB, RTMCH, RTMCU, or with an L prefix, as the phantom writes them;
each also sets the side), ``qualisys-heidelberg`` (the public Heidelberg Qualisys hand set: hand
CMC2, MP2, MP3, thumb CMC1, MP1, IP, with IP warned about as a proximal-phalanx marker).
:func:`cmcfit.io.markersets.propose` picks the presets a file's labels fit, for ``cmcfit
markers``.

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

__all__ = ["PRESETS", "PRESET_BONES", "PRESET_H3_SIDE", "SEGMENT_SLOTS", "SIDES", "MarkerMap", "preset_names", "resolve_map"]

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
    "qualisys-heidelberg": (
        {"H1": "CMC2", "H2": "MP2", "H3": "MP3", "T1": "CMC1", "T2": "MP1", "T3": "IP"},
        None,
        (
            "Qualisys hand set of the Heidelberg data (Ganguly et al. 2021): hand CMC2, MP2, "
            "MP3; thumb CMC1, MP1 and IP (on the proximal phalanx)"
        ),
    ),
}

#: Presets whose H3 sits ulnar of the H1–H2 line (every other: radial, the protocol's).
PRESET_H3_SIDE: dict[str, str] = {"qualisys-heidelberg": "ulnar"}

def _check_preset_names() -> None:
    from cmcfit.names import PRESET_NAMES

    if tuple(PRESETS) != PRESET_NAMES:  # pragma: no cover - a programming error
        raise AssertionError(f"PRESETS {tuple(PRESETS)} != names.PRESET_NAMES {PRESET_NAMES}")


_check_preset_names()

_FIRST_MC = "thumb metacarpal"
#: Where each preset's markers sit: (file label → bone, segment → the bones it should use).
PRESET_BONES: dict[str, tuple[dict[str, str], dict[str, tuple[str, ...]]]] = {
    **{
        name: (
            {
                side + "MC3B": "third metacarpal",
                side + "MC3H": "third metacarpal",
                side + "MC2H": "second metacarpal",
                side + "TMCB": _FIRST_MC,
                side + "TMCH": _FIRST_MC,
                side + "TMCU": _FIRST_MC,
            },
            {"hand": ("second metacarpal", "third metacarpal"), "thumb": (_FIRST_MC,)},
        )
        for name, side in (("vicon-right", "R"), ("vicon-left", "L"))
    },
    "qualisys-heidelberg": (
        {
            "CMC2": "second metacarpal",
            "MP2": "second metacarpal",
            "MP3": "third metacarpal",
            "CMC1": _FIRST_MC,
            "MP1": _FIRST_MC,
            "IP": "thumb proximal phalanx",
        },
        {"hand": ("second metacarpal", "third metacarpal"), "thumb": (_FIRST_MC,)},
    ),
}
_TOP_LEVEL_KEYS = {"markers", "side", "h3_side", "reference", "name", "description", "segments", "bones"}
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


#: The two segments and the protocol markers that hold their three axis markers.
SEGMENT_SLOTS: dict[str, tuple[str, str, str]] = {
    "hand": ("H1", "H2", "H3"),
    "thumb": ("T1", "T2", "T3"),
}


def _check_segments(
    source: str | Path | None, segments: dict[str, Any]
) -> dict[str, tuple[str, ...]]:
    out: dict[str, tuple[str, ...]] = {}
    for name, labels in segments.items():
        if name not in SEGMENT_SLOTS:
            raise InputError(source, f"unknown segment {name!r} (expected hand, thumb)")
        labels = tuple(labels)
        if len(labels) < 3 or not all(isinstance(s, str) and s.strip() for s in labels):
            raise InputError(
                source, f"segment {name} needs at least three non-empty marker labels, got "
                f"{list(labels)!r}"
            )
        labels = tuple(s.strip() for s in labels)
        if len(set(labels)) != len(labels):
            raise InputError(source, f"segment {name} names a marker twice: {list(labels)!r}")
        out[name] = labels
    return out


def _segments_from_toml(
    path: Path, table: Any
) -> tuple[dict[str, tuple[str, ...]], dict[str, tuple[str, ...]]]:
    """``[segments.hand]`` / ``[segments.thumb]``: markers, axes (optional), bone (optional)."""
    if not isinstance(table, dict):
        raise InputError(path, "'segments' must be a table with hand and thumb tables")
    segments: dict[str, tuple[str, ...]] = {}
    bones: dict[str, tuple[str, ...]] = {}
    for name, seg in table.items():
        if name not in SEGMENT_SLOTS:
            raise InputError(path, f"unknown segment [segments.{name}] (expected hand, thumb)")
        if not isinstance(seg, dict):
            raise InputError(path, f"[segments.{name}] must be a table with a markers list")
        bad = sorted(set(seg) - {"markers", "axes", "bone"})
        if bad:
            raise InputError(
                path, f"unknown key {bad[0]!r} in [segments.{name}] (expected markers, axes, bone)"
            )
        markers = seg.get("markers")
        if not isinstance(markers, list) or len(markers) < 3:
            raise InputError(
                path, f"[segments.{name}] markers must list at least three file labels"
            )
        axes = seg.get("axes", markers[:3])
        if not isinstance(axes, list) or len(axes) != 3 or not set(axes) <= set(markers):
            raise InputError(
                path, f"[segments.{name}] axes must name three of its markers (origin, x, plane)"
            )
        segments[name] = tuple(axes) + tuple(m for m in markers if m not in axes)
        bone = seg.get("bone")
        if bone is not None:
            bones[name] = (bone,) if isinstance(bone, str) else tuple(bone)
    return segments, bones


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
    segments : dict of str to tuple of str
        Optional: ``"hand"`` / ``"thumb"`` → the segment's file labels, its three axis markers
        first (they are H1, H2, H3 or T1, T2, T3). A segment of more than three markers gets
        its frame by least squares (:func:`cmcfit.frames.fitted_axis_markers`).
    bones : dict of str to str
        Optional: file label → the bone the marker sits on.
    segment_bones : dict of str to tuple of str
        Optional: segment → the bones its markers should sit on; a marker on another bone
        (per ``bones``) is warned about (:meth:`borrowed`).
    h3_side : {"radial", "ulnar"}
        On which side of the H1–H2 line H3 sits (:func:`cmcfit.frames.hand_tcs`).
    """

    labels: dict[str, str] = field(default_factory=dict)
    side: str | None = None
    fe_reference: tuple[float, float, float] | None = None
    aa_reference: tuple[float, float, float] | None = None
    source: str | None = field(default=None, compare=False)
    segments: dict[str, tuple[str, ...]] = field(default_factory=dict)
    bones: dict[str, str] = field(default_factory=dict)
    segment_bones: dict[str, tuple[str, ...]] = field(default_factory=dict)
    h3_side: str = "radial"

    def __post_init__(self) -> None:
        from cmcfit.frames import H3_SIDES

        if not isinstance(self.h3_side, str) or self.h3_side.strip().lower() not in H3_SIDES:
            raise InputError(self.source, f"h3_side must be 'radial' or 'ulnar', got "
                                          f"{self.h3_side!r}")
        object.__setattr__(self, "h3_side", self.h3_side.strip().lower())
        segments = _check_segments(self.source, dict(self.segments))
        labels = dict(self.labels)
        for segment, names in SEGMENT_SLOTS.items():
            if segment in segments:
                for name, label in zip(names, segments[segment][:3]):
                    if name in labels and labels[name].strip() != label:
                        raise InputError(
                            self.source,
                            f"[markers] gives {name} = {labels[name]!r} but [segments.{segment}] "
                            f"makes {label!r} its axis marker {names.index(name) + 1}",
                        )
                    labels[name] = label
        object.__setattr__(self, "segments", segments)
        object.__setattr__(self, "labels", _check_labels(self.source, labels))
        object.__setattr__(self, "bones", {str(k): str(v) for k, v in dict(self.bones).items()})
        object.__setattr__(
            self,
            "segment_bones",
            {k: tuple(str(b) for b in v) for k, v in dict(self.segment_bones).items()},
        )
        object.__setattr__(self, "side", _check_side(self.source, self.side))
        object.__setattr__(
            self, "fe_reference", _check_direction(self.source, "fe_axis", self.fe_reference)
        )
        object.__setattr__(
            self, "aa_reference", _check_direction(self.source, "aa_axis", self.aa_reference)
        )

    def __hash__(self) -> int:
        return hash((tuple(self.labels.items()), self.side, self.fe_reference, self.aa_reference,
                     tuple(self.segments.items()), tuple(self.bones.items()), self.h3_side))

    # -- constructors -------------------------------------------------------------------------

    def to_model(self, given: str | None = None) -> dict[str, Any]:
        """What a model file remembers of the map (key ``marker_map``): ``labels``,
        ``h3_side``, ``segments`` (only with more than three markers on a segment) and
        ``given`` (the ``--map`` text or protocol path, when there was one)."""
        out: dict[str, Any] = {"labels": dict(self.labels), "h3_side": self.h3_side}
        if self.segments:
            out["segments"] = {k: list(v) for k, v in self.segments.items()}
        if given:
            out["given"] = str(given)
        return out

    @classmethod
    def from_model(cls, data: dict[str, Any], source: str | None = None) -> MarkerMap:
        """The map a model file remembers (:meth:`to_model`); errors name ``source``."""
        try:
            return cls(dict(data["labels"]), source=source,
                       segments={k: tuple(v) for k, v in dict(data.get("segments", {})).items()},
                       h3_side=str(data.get("h3_side", "radial")))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(source, f"malformed `marker_map` in the model file ({exc})") from None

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
        bones, segment_bones = PRESET_BONES.get(key, ({}, {}))
        return cls(dict(labels), side=side, source=f"{_PRESET_PREFIX}{key}", bones=dict(bones),
                   segment_bones=dict(segment_bones), h3_side=PRESET_H3_SIDE.get(key, "radial"))

    @classmethod
    def from_string(cls, text: str) -> MarkerMap:
        """Parse the ``--map`` form ``"H1=RMC3B,H2=RMC3H,..."``.

        Pairs are separated by commas, white space around names and labels is ignored, and
        protocol names may be written in any case. Names not given map to themselves.
        ``h3_side=ulnar`` (or ``radial``) says where H3 sits, as in a protocol file.

        Raises
        ------
        InputError
            If the text is empty, a pair is not ``NAME=LABEL``, a name is unknown or repeated,
            or one file label is given to two protocol markers. The message quotes the text.
        """
        if not isinstance(text, str) or not text.strip():
            raise InputError(_MAP_SOURCE, f"empty marker map {text!r}; expected H1=LABEL,...")
        labels: dict[str, str] = {}
        h3_side = "radial"
        for pair in text.split(","):
            if not pair.strip():
                continue
            name, sep, label = pair.partition("=")
            name, label = name.strip(), label.strip()
            if not sep or not name or not label or "=" in label:
                raise InputError(
                    _MAP_SOURCE, f"malformed pair {pair.strip()!r} in {text!r}; expected NAME=LABEL"
                )
            if name.lower() == "h3_side":
                h3_side = label
                continue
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
            return cls(labels, source=_MAP_SOURCE, h3_side=h3_side)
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
        markers = doc.get("markers", {} if "segments" in doc else None)
        if not isinstance(markers, dict):
            raise InputError(path, 'no [markers] table (H1 = "label", ...) nor [segments]')
        segments, segment_bones = _segments_from_toml(path, doc.get("segments", {}))
        bones = doc.get("bones", {})
        if not isinstance(bones, dict) or not all(
            isinstance(v, str) and v.strip() for v in bones.values()
        ):
            raise InputError(path, '[bones] must map file labels to bone names (IP = "...")')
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
            segments=segments,
            bones=bones,
            segment_bones=segment_bones,
            h3_side=doc.get("h3_side", "radial"),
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
        index = self.indices(trial)
        for message in self.borrowed():  # a fit's verdict says it (non_rigid_segment)
            logger.info("%s: %s", trial.source, message)
        if not self.clusters:
            return trial.markers[:, index, :]  # fancy indexing: a new array
        from cmcfit.frames import fitted_axis_markers

        out = trial.markers[:, index, :]
        for segment, names in SEGMENT_SLOTS.items():
            labels = self.segments.get(segment, ())
            if len(labels) <= 3:
                continue
            slot = SEGMENT_MARKERS.index(names[0])
            columns = index[slot : slot + 3] + [
                _resolve(trial, f"{segment} cluster marker", label) for label in labels[3:]
            ]
            if len(set(columns)) != len(columns):
                raise InputError(
                    trial.source, f"segment {segment}: two of its markers are the same marker"
                )
            try:
                out[:, slot : slot + 3] = fitted_axis_markers(trial.markers[:, columns, :])
            except ValueError:
                raise InputError(
                    trial.source,
                    f"segment {segment}: no sample has all {len(labels)} of its markers "
                    f"({', '.join(labels)}), so the cluster's shape is unknown",
                ) from None
        return out

    @property
    def clusters(self) -> bool:
        """True if a segment has more than three markers (its frame by least squares)."""
        return any(len(v) > 3 for v in self.segments.values())

    def segment_labels(self, segment: str) -> tuple[str, ...]:
        """File labels of a segment (``"hand"`` or ``"thumb"``), its three axis markers first."""
        if segment in self.segments:
            return self.segments[segment]
        return tuple(self.labels[name] for name in SEGMENT_SLOTS[segment])

    def borrowed(self) -> list[str]:
        """Messages for markers that sit on another bone than their segment's.

        Known only where the map says where the markers sit (a preset such as
        ``qualisys-heidelberg``, or a protocol file's ``[bones]`` and ``bone`` keys).
        """
        out = []
        for segment in SEGMENT_SLOTS:
            allowed = self.segment_bones.get(segment)
            if not allowed:
                continue
            for label in self.segment_labels(segment):
                bone = self.bones.get(label)
                if bone is not None and bone not in allowed:
                    out.append(
                        f"the {segment} segment uses marker {label!r}, which sits on the {bone}, "
                        f"not on the {' or '.join(allowed)}: the {segment} frame moves with the "
                        "joint between them"
                    )
        return out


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
        f"file (labels: {label_list(trial.labels)}; `cmcfit markers {trial.source}` lists "
        "them with a proposed map)",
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
    if text.lower() in PRESETS:
        raise InputError(_MAP_SOURCE, f"{spec!r} is a preset: write --map preset:{text.lower()}")
    raise InputError(
        _MAP_SOURCE,
        f"{spec!r} is neither NAME=LABEL pairs (H1=RMC3B,...), a preset:NAME "
        f"({', '.join(PRESETS)}) nor a .toml file",
    )


def preset_names(prefix: str = _PRESET_PREFIX) -> str:
    """Every built-in preset as ``--map`` writes it, comma-separated (the one list the help
    and the docs quote): ``"preset:default, preset:vicon-right, ..."``."""
    from cmcfit.names import PRESET_NAMES

    return ", ".join(f"{prefix}{name}" for name in PRESET_NAMES)
