"""OpenSim motion file (``.mot``) of the three CMC coordinates.

The header OpenSim's storage readers expect (a name line, ``version=1``, ``nRows``, ``nColumns``,
``inDegrees=yes``, ``endheader``), then tab-separated columns ``time``, ``cmc_flexion``,
``cmc_pronation``, ``cmc_abduction`` in degrees: θ1, θ2, θ3 exactly as ``cmcfit angles`` reports
them, which the exported ``.osim`` model takes without offsets. Samples with a missing marker
(NaN angles) are left out, since OpenSim cannot replay them; the header says how many.

Examples
--------
>>> import numpy as np
>>> text = mot_text(np.array([0.0, 0.01]), np.deg2rad([[10.0, 90.0, -5.0], [11.0, 90.5, -4.0]]))
>>> print(text.splitlines()[7])
time	cmc_flexion	cmc_pronation	cmc_abduction
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from cmcfit.errors import InputError
from cmcfit.export.chain import COORDINATES
from cmcfit.io import atomic_write_bytes

__all__ = ["mot_text", "write_mot"]

log = logging.getLogger(__name__)


def mot_text(time_s: np.ndarray, theta: np.ndarray, *, name: str = "cmc_angles",
             source: str = "<angles>") -> str:
    """The ``.mot`` text of joint angles.

    Parameters
    ----------
    time_s : ndarray, shape (n,)
        Sample times, s.
    theta : ndarray, shape (n, 3)
        (θ1, θ2, θ3), radians; rows with a NaN are left out.
    name : str
        The name line of the file.
    source : str
        What the angles are of (for the message when no sample is usable).

    Raises
    ------
    InputError
        If no sample has all three angles.
    """
    time_s = np.asarray(time_s, dtype=float)
    theta = np.asarray(theta, dtype=float)
    ok = np.all(np.isfinite(theta), axis=1) & np.isfinite(time_s)
    if not ok.any():
        raise InputError(source, "no sample has all six markers: nothing to write to a .mot")
    n_left_out = int(np.count_nonzero(~ok))
    if n_left_out:
        log.warning("%s: %d samples with missing markers left out of the .mot file", source,
                    n_left_out)
    deg = np.rad2deg(theta[ok])
    lines = [
        name,
        "version=1",
        f"nRows={int(ok.sum())}",
        f"nColumns={1 + len(COORDINATES)}",
        "inDegrees=yes",
        # OpenSim keeps any key=value line before endheader as metadata
        f"cmcfit_samples_left_out={n_left_out}",
        "endheader",
        "\t".join(("time",) + COORDINATES),
    ]
    lines += ["\t".join(repr(float(v)) for v in (t, *row)) for t, row in zip(time_s[ok], deg)]
    return "\n".join(lines) + "\n"


def write_mot(path: str | os.PathLike, time_s: np.ndarray, theta: np.ndarray, *,
              source: str = "<angles>") -> Path:
    """Write a ``.mot`` file atomically (see :func:`mot_text`); returns the path."""
    p = Path(path)
    name = p.stem or "cmc_angles"
    atomic_write_bytes(p, mot_text(time_s, theta, name=name, source=source).encode("utf-8"))
    return p
