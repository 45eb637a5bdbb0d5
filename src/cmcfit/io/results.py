"""Results files: the model JSON (schema ``cmcfit.model/1``) and joint-angle CSV."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from cmcfit.errors import InputError
from cmcfit.io._common import atomic_write_bytes, read_input_text

__all__ = ["angles_csv_bytes", "json_bytes", "read_json", "write_angles_csv", "write_json"]


def _clean(obj: Any) -> Any:
    """JSON-safe copy: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def json_bytes(data: dict) -> bytes:
    """A dictionary as indented JSON (UTF-8), as :func:`write_json` writes it."""
    return (json.dumps(_clean(data), indent=2, allow_nan=False) + "\n").encode("utf-8")


def write_json(path: str | os.PathLike, data: dict) -> None:
    """Write a dictionary as indented JSON, atomically."""
    atomic_write_bytes(Path(path), json_bytes(data))


def read_json(path: str | os.PathLike) -> dict:
    """Read a JSON object; an unreadable or malformed file is an :class:`InputError`."""
    text = read_input_text(path)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(path, f"not valid JSON ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(data, dict):
        raise InputError(path, "expected a JSON object at the top level")
    return data


def write_angles_csv(path: str | os.PathLike, time_s: np.ndarray, theta_deg: np.ndarray) -> None:
    """Write joint angles as CSV, atomically (:func:`angles_csv_bytes`)."""
    atomic_write_bytes(Path(path), angles_csv_bytes(time_s, theta_deg))


def angles_csv_bytes(time_s: np.ndarray, theta_deg: np.ndarray,
                     flags: list[str] | None = None) -> bytes:
    """Joint angles as CSV: ``time_s,fe_deg,ps_deg,aa_deg``, ``NaN`` where missing.

    Parameters
    ----------
    time_s : ndarray, shape (n,)
        Sample times, s.
    theta_deg : ndarray, shape (n, 3)
        (θ1 FE, θ2 PS, θ3 AA), degrees, NaN where markers were missing.
    flags : list of str, optional
        One per sample (:func:`cmcfit.angle_flags.flag_angles`): adds a ``flags`` column, empty
        where the sample is clean.
    """
    lines = ["time_s,fe_deg,ps_deg,aa_deg" + (",flags" if flags is not None else "")]
    for k, (t, row) in enumerate(zip(time_s, theta_deg)):
        cells = ["NaN" if not np.isfinite(v) else f"{v:.6f}" for v in row]
        if flags is not None:
            cells.append(flags[k])
        lines.append(f"{t:.6f}," + ",".join(cells))
    return ("\n".join(lines) + "\n").encode("utf-8")
