"""Flags on joint angles computed with a fitted model: which samples not to trust.

A model is calibrated on the angles its calibration trials covered (the model file's
``angle_range_deg``); applied to another trial it extrapolates outside them, and near the θ2
singularity (0° or 180°) θ1 and θ3 are not separable. A jump of the angles between consecutive
samples far above what a thumb does is a label swap or an angle wrapping at ±180°. Each sample
gets the flags that apply (an empty string when clean):

``fe_range``, ``ps_range``, ``aa_range``
    The angle lies more than ``margin_deg`` outside the calibrated [min, max] of that DOF.
``singular``
    θ2 within ``singularity_deg`` of 0° or 180°.
``jump``
    An angle changes by more than ``jump_deg`` from the previous sample.

Units: degrees at the boundary, radians in ``theta``.

Examples
--------
>>> import numpy as np
>>> theta = np.deg2rad([[0.0, 90.0, 0.0], [70.0, 90.0, 0.0], [0.0, 5.0, 0.0]])
>>> flag_angles(theta, {"fe": (-10.0, 60.0), "ps": (80.0, 100.0), "aa": (-20.0, 20.0)})
['', 'fe_range;jump', 'ps_range;singular;jump']
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

__all__ = ["FLAGS", "WARN_SHARE", "AngleCheck", "check_angles", "flag_angles", "flag_counts"]

#: Share of flagged samples above which ``cmcfit angles`` prints a warning line.
WARN_SHARE = 0.05

#: Every flag, in the order they are written.
FLAGS = ("fe_range", "ps_range", "aa_range", "singular", "jump")


def flag_angles(
    theta: np.ndarray,
    calibrated_deg: dict[str, tuple[float, float]] | None,
    *,
    margin_deg: float = 5.0,
    singularity_deg: float = 10.0,
    jump_deg: float = 30.0,
) -> list[str]:
    """The flags of each sample, ``;``-joined (``""`` when clean, also for missing samples).

    Parameters
    ----------
    theta : ndarray, shape (n_samples, 3)
        (θ1 FE, θ2 PS, θ3 AA), radians, NaN where markers were missing.
    calibrated_deg : dict or None
        ``fe``, ``ps``, ``aa`` → (min, max) over the calibration, degrees (the model file's
        ``angle_range_deg``); None: no range flags.
    margin_deg, singularity_deg, jump_deg : float
        Degrees (see the module docstring).

    Returns
    -------
    list of str, length n_samples
    """
    if margin_deg < 0 or singularity_deg < 0 or jump_deg <= 0:
        raise ValueError(f"Expected margin_deg >= 0, singularity_deg >= 0, jump_deg > 0, got "
                         f"{margin_deg}, {singularity_deg}, {jump_deg}")
    t = np.rad2deg(np.asarray(theta, dtype=float))
    n = len(t)
    marks = {f: np.zeros(n, dtype=bool) for f in FLAGS}
    with np.errstate(invalid="ignore"):
        if calibrated_deg:
            for name, j in (("fe", 0), ("ps", 1), ("aa", 2)):
                if name in calibrated_deg:
                    lo, hi = calibrated_deg[name]
                    marks[f"{name}_range"] = ((t[:, j] < lo - margin_deg)
                                              | (t[:, j] > hi + margin_deg))
        marks["singular"] = (t[:, 1] < singularity_deg) | (t[:, 1] > 180.0 - singularity_deg)
        if n > 1:
            step = np.fmax.reduce(np.abs(np.diff(t, axis=0)), axis=1)
            marks["jump"][1:] = step > jump_deg
    return [";".join(f for f in FLAGS if marks[f][k]) for k in range(n)]


def flag_counts(flags: list[str]) -> dict[str, int]:
    """How many samples carry each flag, and ``any`` (samples with at least one)."""
    c: Counter = Counter()
    for f in flags:
        if f:
            c["any"] += 1
            c.update(f.split(";"))
    return {k: int(c.get(k, 0)) for k in (*FLAGS, "any")}


@dataclass(frozen=True)
class AngleCheck:
    """Flags of a trial's angles under a model, their counts and the model's verdict.

    Attributes
    ----------
    flags : list of str
        One per sample (:func:`flag_angles`).
    counts : dict of str to int
        :func:`flag_counts`.
    n_present : int
        Samples with angles (not NaN).
    verdict : str or None
        The model file's verdict (``quality.verdict``), None if it has none.
    reasons : tuple of str
        Its reason codes.
    margin_deg : float
    """

    flags: list[str]
    counts: dict[str, int]
    n_present: int
    verdict: str | None
    reasons: tuple[str, ...]
    margin_deg: float

    @property
    def share(self) -> float:
        """Share of the present samples with a flag."""
        return self.counts["any"] / self.n_present if self.n_present else 0.0

    def lines(self) -> list[str]:
        """What ``cmcfit angles`` prints: the counts, a warning above :data:`WARN_SHARE`, and
        the model's verdict when it is not ``ok``."""
        c = self.counts
        parts = ", ".join(f"{c[f]} {f}" for f in FLAGS if c[f])
        out = [f"  flags: {c['any']} of {self.n_present} samples ({100 * self.share:.1f} %)"
               + (f": {parts}" if parts else "")
               + f" (range margin {self.margin_deg:g}°)"]
        if self.share > WARN_SHARE:
            out.append(f"  warning: {100 * self.share:.1f} % of the samples are flagged (outside "
                       "the calibrated range, near the θ2 singularity or after a jump): do not "
                       "read those angles; see the flags column")
        if self.verdict is not None and self.verdict != "ok":
            out.append(f"  warning: the model's verdict is {self.verdict.upper()} "
                       f"({', '.join(self.reasons)})")
        return out


def check_angles(model_data: dict, theta: np.ndarray, *, margin_deg: float = 5.0,
                 singularity_deg: float = 10.0, jump_deg: float = 30.0) -> AngleCheck:
    """:func:`flag_angles` of ``theta`` against a model file's ``angle_range_deg``, with the
    file's verdict.

    Parameters
    ----------
    model_data : dict
        The model file (``cmcfit.model/1``) as read.
    theta : ndarray, shape (n_samples, 3)
        Radians.
    margin_deg, singularity_deg, jump_deg : float
        As :func:`flag_angles`.

    Returns
    -------
    AngleCheck
    """
    ranges = model_data.get("angle_range_deg")
    cal = None if not ranges else {str(k): (float(v[0]), float(v[1])) for k, v in ranges.items()
                                   if v[0] is not None and v[1] is not None}
    flags = flag_angles(theta, cal, margin_deg=margin_deg, singularity_deg=singularity_deg,
                        jump_deg=jump_deg)
    q = model_data.get("quality") or {}
    present = int(np.count_nonzero(np.all(np.isfinite(np.asarray(theta, dtype=float)), axis=1)))
    return AngleCheck(flags=flags, counts=flag_counts(flags), n_present=present,
                      verdict=q.get("verdict"),
                      reasons=tuple(dict.fromkeys(r["code"] for r in q.get("reasons", []))),
                      margin_deg=float(margin_deg))
