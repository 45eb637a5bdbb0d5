"""The verdict's thresholds read from a file: a ``[quality]`` table (docs/verdict.md)."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from cmcfit.errors import InputError
from cmcfit.io._common import read_input_text
from cmcfit.results import QualityThresholds

__all__ = ["read_thresholds", "thresholds_from"]


def thresholds_from(data: dict, source: str) -> QualityThresholds:
    """Thresholds from a ``[quality]`` table (keys: the fields of :class:`QualityThresholds`,
    any subset; the others keep their defaults); a bad key or value is an InputError naming
    ``source``."""
    if not isinstance(data, dict):
        raise InputError(source, f"[quality] must be a table, got {data!r}")
    try:
        return QualityThresholds.from_dict(dict(data))
    except (TypeError, ValueError) as exc:
        raise InputError(source, f"[quality]: {exc}") from None


def read_thresholds(path: str | os.PathLike) -> QualityThresholds:
    """Thresholds of the verdict from a TOML file with a ``[quality]`` table (docs/verdict.md),
    e.g. ``min_range_deg = 15`` under ``[quality]``; every problem is an InputError naming the
    file."""
    text = read_input_text(Path(path))
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path, f"not valid TOML ({exc})") from None
    unknown = sorted(set(data) - {"quality"})
    if unknown or "quality" not in data:
        raise InputError(path, "expected one [quality] table of thresholds"
                               + (f" (unknown: {', '.join(unknown)})" if unknown else ""))
    return thresholds_from(data["quality"], str(path))
