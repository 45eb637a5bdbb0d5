"""Read the Heidelberg Qualisys exports in tests/data/heidelberg/ into Trials (test helper).

The files are tab-separated text with a header ``Frame Time FT1X FT1Y FT1Z ...`` (the axis letter
glued to the label), 150 Hz, mm, and gaps written as ``0 0 0``; here a marker whose three
coordinates are all exactly 0 becomes NaN. Until the readers learn this format (the real-input
work), the tests convert the files with this helper.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cmcfit.io import Trial

DATA = Path(__file__).resolve().parent / "data" / "heidelberg"

#: The protocol markers on this marker set (README.md beside the data).
HEIDELBERG_MAP = "H1=CMC2,H2=MP2,H3=MP3,T1=CMC1,T2=MP1,T3=IP"

TRIALS = ("Thumb_abduction_trial0", "Thumb_abduction_trial1", "Thumb_flexion_trial0",
          "Thumb_flexion_trial1")


def heidelberg_trial(name: str) -> Trial:
    """The trial ``name`` (a file stem of :data:`TRIALS`) as a Trial, gaps as NaN."""
    path = DATA / f"{name}.csv"
    with path.open(encoding="utf-8") as fh:
        header = fh.readline().rstrip("\n").split("\t")
    data = np.loadtxt(path, delimiter="\t", skiprows=1, dtype=float)
    cols = header[2:]
    if len(cols) % 3 or any(not c.endswith(a) for c, a in zip(cols, "XYZ" * len(cols))):
        raise ValueError(f"{path}: unexpected header")
    labels = tuple(c[:-1] for c in cols[::3])
    xyz = data[:, 2:].reshape(len(data), len(labels), 3)
    xyz[np.all(xyz == 0.0, axis=2)] = np.nan
    time_s = data[:, 1]
    rate = float(round(1.0 / np.median(np.diff(time_s))))
    return Trial(markers=xyz, labels=labels, rate_hz=rate, source=str(path), time_s=time_s,
                 units="mm", format="memory")
