"""The study manifest (``study.toml``): which trials make which hand, and how to fit them.

Layout (paths are relative to the manifest's folder)::

    [defaults]                      # all optional
    map = { H1 = "RMC3B", H2 = "RMC3H", H3 = "RMC2H", T1 = "RTMCB", T2 = "RTMCH", T3 = "RTMCU" }
    methods = ["constant", "anatomy", "recon3", "recon2", "hybrid"]
    weights = { sigma_ps_deg = 5.0, mu_d_mm = 5.0, sigma_d_mm = 5.0 }
    search = "global"               # or "paper"
    seed = 0
    admissible = { enabled = true, max_range_deg = 180.0, singularity_margin_deg = 10.0 }

    [quality]                       # optional: thresholds of the verdict (docs/verdict.md)
    min_range_deg = 20.0

    [[hands]]
    subject = "S01"
    side = "right"
    trials = ["S01_right_rep1.trc", "S01_right_rep2.trc"]
    # map = { ... }                 # optional, per hand; or a string: "preset:vicon-right",
    #                               # "H1=RMC3B,...", "protocol.toml"

A map may be an inline table of protocol name → file label or any form ``--map`` accepts.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

from cmcfit.errors import InputError
from cmcfit.io._common import atomic_write_bytes, read_input_text
from cmcfit.io.markermap import MarkerMap, resolve_map
from cmcfit.names import METHODS as ALL_METHODS
from cmcfit.names import SEARCHES, SIDES, STUDY_DEFAULT_METHODS, Method, SearchKind, Side
from cmcfit.options import ADMISSIBLE_FIELDS, WEIGHT_FIELDS, Admissible, Weights
from cmcfit.results import QualityThresholds

__all__ = ["METHODS", "HandSpec", "Manifest", "read_manifest", "write_manifest"]

#: The approaches of a manifest that names none, in the order the tables list them: the
#: published four, then the default method (``defaults.methods = ["constant", "anatomy",
#: "recon3", "recon2"]`` runs the paper's approaches only).
METHODS: tuple[Method, ...] = STUDY_DEFAULT_METHODS


@dataclass(frozen=True)
class HandSpec:
    """One hand of a study.

    Attributes
    ----------
    subject : str
    side : {"right", "left"}
    trials : tuple of Path
        One or two repetitions (absolute paths).
    marker_map : MarkerMap
    """

    subject: str
    side: Side
    trials: tuple[Path, ...]
    marker_map: MarkerMap

    @property
    def key(self) -> str:
        """``<subject>_<side>``, the stem of this hand's output files."""
        return f"{self.subject}_{self.side}"


@dataclass(frozen=True)
class Manifest:
    """A parsed ``study.toml``: its hands and the settings every hand is fitted with (the
    defaults where the manifest says nothing; :func:`cmcfit.options.changed_fields` gives what
    it spelled out)."""

    path: Path
    hands: tuple[HandSpec, ...]
    methods: tuple[Method, ...] = METHODS
    weights: Weights = field(default_factory=Weights)
    search: SearchKind = "global"
    seed: int = 0
    admissible: Admissible = field(default_factory=Admissible)
    quality: QualityThresholds = field(default_factory=QualityThresholds)


def _map_from(value: Any, where: str, base: Path) -> MarkerMap:
    if isinstance(value, dict):
        if not all(isinstance(v, str) for v in value.values()):
            raise InputError(where, "a map must name a file label (a string) per marker")
        return MarkerMap(labels=dict(value), source=where)
    if isinstance(value, str):
        text = value.strip()
        if text.lower().endswith(".toml") and "=" not in text:
            p = Path(text)
            return resolve_map(p if p.is_absolute() else base / p)
        return resolve_map(text)
    raise InputError(where, f"a map must be a table or a string, got {value!r}")


def _expect(cond: bool, where: str, message: str) -> None:
    if not cond:
        raise InputError(where, message)


def read_manifest(path: str | os.PathLike) -> Manifest:
    """Read and check a study manifest; every problem is an InputError naming the manifest.

    Parameters
    ----------
    path : path-like
        The ``study.toml``; trial paths in it are relative to its folder.
    """
    path = Path(path)
    text = read_input_text(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path, f"not valid TOML ({exc})") from None
    base = path.resolve().parent
    src = str(path)
    unknown_top = set(data) - {"defaults", "hands", "quality"}
    _expect(not unknown_top, src, f"unknown top-level key(s): "
                                  f"{', '.join(f'[{k}]' for k in sorted(unknown_top))} "
                                  "(expected [defaults], [quality] and [[hands]])")
    defaults = data.get("defaults", {})
    _expect(isinstance(defaults, dict), src, "[defaults] must be a table")
    unknown = set(defaults) - {"map", "methods", "weights", "search", "seed", "admissible"}
    _expect(not unknown, src, f"unknown key(s) in [defaults]: {', '.join(sorted(unknown))}")
    methods = tuple(defaults.get("methods", METHODS))
    _expect(len(methods) > 0 and all(m in ALL_METHODS for m in methods), src,
            f"defaults.methods must be a list of {', '.join(ALL_METHODS)}, got "
            f"{list(methods)!r}")
    _expect(len(set(methods)) == len(methods), src, "defaults.methods repeats a method")
    weights = defaults.get("weights", {})
    _expect(isinstance(weights, dict) and set(weights) <= set(WEIGHT_FIELDS), src,
            f"defaults.weights may hold {', '.join(WEIGHT_FIELDS)}, got {weights!r}")
    for k, v in weights.items():
        _expect(isinstance(v, (int, float)) and not isinstance(v, bool), src,
                f"defaults.weights.{k} must be a number, got {v!r}")
    try:
        cost_weights = Weights(**{k: float(v) for k, v in weights.items()})
    except ValueError as exc:
        raise InputError(src, f"defaults.weights: {exc}") from None
    search = defaults.get("search", "global")
    _expect(search in SEARCHES, src,
            f"defaults.search must be 'global' or 'paper', got {search!r}")
    seed = defaults.get("seed", 0)
    _expect(isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0, src,
            f"defaults.seed must be a non-negative integer, got {seed!r}")
    admissible = defaults.get("admissible", {})
    _expect(isinstance(admissible, dict), src, "defaults.admissible must be a table")
    try:
        unknown = set(admissible) - set(ADMISSIBLE_FIELDS)
        _expect(not unknown, src, f"unknown key(s) in defaults.admissible: "
                                  f"{', '.join(sorted(unknown))}")
        admissible_set = Admissible(**admissible)
    except (TypeError, ValueError) as exc:
        raise InputError(src, f"defaults.admissible: {exc}") from None
    quality = data.get("quality", {})
    from cmcfit.io.thresholds import thresholds_from

    thresholds = thresholds_from(quality, src)
    default_map = _map_from(defaults["map"], f"{src} [defaults].map", base) \
        if "map" in defaults else None
    hands_data = data.get("hands")
    _expect(isinstance(hands_data, list) and len(hands_data) > 0, src,
            "no [[hands]] entries")
    assert isinstance(hands_data, list)  # checked just above, for the type checker
    hands = []
    seen = set()
    for i, h in enumerate(hands_data, start=1):
        where = f"{src} [[hands]] #{i}"
        _expect(isinstance(h, dict), where, "must be a table")
        unknown = set(h) - {"subject", "side", "trials", "map"}
        _expect(not unknown, where, f"unknown key(s): {', '.join(sorted(unknown))}")
        subject = h.get("subject")
        _expect(isinstance(subject, str) and subject.strip() != "", where,
                "needs a subject (a non-empty string)")
        _expect(all(c.isalnum() or c in "-_." for c in subject), where,
                f"subject {subject!r} may hold only letters, digits, '-', '_' and '.'")
        side = h.get("side")
        _expect(side in SIDES, where, f"side must be 'right' or 'left', got {side!r}")
        trials = h.get("trials")
        _expect(isinstance(trials, list) and 1 <= len(trials) <= 2
                and all(isinstance(t, str) for t in trials), where,
                "trials must be a list of one or two file names")
        key = (subject, side)
        _expect(key not in seen, where, f"{subject} {side} appears twice")
        seen.add(key)
        if "map" in h:
            mm = _map_from(h["map"], f"{where}.map", base)
        elif default_map is not None:
            mm = default_map
        else:
            mm = MarkerMap.default()
        paths = tuple((base / t) if not Path(t).is_absolute() else Path(t) for t in trials)
        hands.append(HandSpec(subject=subject, side=cast(Side, side), trials=paths, marker_map=mm))
    return Manifest(path=path, hands=tuple(hands), methods=methods,
                    weights=cost_weights, search=search, seed=seed, admissible=admissible_set,
                    quality=thresholds)


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _toml_table(d: dict[str, str]) -> str:
    return "{ " + ", ".join(f"{k} = {_toml_str(v)}" for k, v in d.items()) + " }"


def write_manifest(
    path: str | os.PathLike,
    hands: list[dict],
    *,
    methods: tuple[Method, ...] = METHODS,
    comment: str = "",
) -> None:
    """Write a ``study.toml`` (atomically).

    Parameters
    ----------
    hands : list of dict
        Each with ``subject``, ``side``, ``trials`` (names relative to the manifest) and ``map``
        (protocol name → file label).
    """
    lines = [f"# {line}" for line in comment.splitlines()] if comment else []
    lines += ["[defaults]", "methods = [" + ", ".join(_toml_str(m) for m in methods) + "]", ""]
    for h in hands:
        lines += ["[[hands]]", f"subject = {_toml_str(h['subject'])}",
                  f"side = {_toml_str(h['side'])}",
                  "trials = [" + ", ".join(_toml_str(t) for t in h["trials"]) + "]",
                  f"map = {_toml_table(h['map'])}", ""]
    atomic_write_bytes(Path(path), "\n".join(lines).encode("utf-8"))
