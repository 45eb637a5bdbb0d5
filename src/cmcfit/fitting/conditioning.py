"""Conditioning of a calibration repetition before a fit: static ends clipped, motion checked.

A calibration trial starts and ends with the hand at rest (the paper clips these static poses,
and so does the phantom's design: 1 s at each end). They carry no information about the joint
axes but weigh in every sum, so :func:`condition` removes them: the speed of the thumb markers
in the hand technical frame (so that a hand moving in the lab does not count) is computed with
a light smoothing, and a leading or trailing run of samples where it stays under
``static_speed_mm_s`` for at least ``static_min_s`` is clipped. Short bursts above the threshold
(a marker swap, a glitch; under 0.1 s) do not end a static run.

Then the motion is checked:

* **degenerate** (a :class:`~cmcfit.errors.FitError`): the thumb never moves relative to the
  hand (no sample above the speed threshold, when clipping), or its orientation in the hand
  frame spreads less than ``min_spread_deg`` (99th percentile of the angle from the mean
  orientation, after a 0.25 s moving average) — a static trial, or thumb markers that are
  really on the hand;
* **too few samples to fit** (a :class:`~cmcfit.errors.FitError`): fewer than
  :data:`~cmcfit.fitting.motion.MIN_SAMPLES` usable samples once the static ends are clipped.

Whether what is left makes a meaningful fit — enough samples, FE and AA ranges (shortest arcs)
that identify the axes — is the verdict's to say (``few_samples``, ``unidentified_dof``;
docs/verdict.md), with its thresholds (:class:`~cmcfit.results.QualityThresholds`).
:func:`with_rom` records each repetition's ranges under the fitted model.

Units: mm, s, degrees at the boundary (options, reports); radians inside.

Examples
--------
>>> import numpy as np
>>> from cmcfit.fitting.conditioning import static_bounds
>>> speed = np.r_[np.full(100, 2.0), np.full(300, 80.0), np.full(100, 3.0)]  # mm/s, 100 Hz
>>> static_bounds(speed, 100.0, threshold_mm_s=20.0, min_s=0.5)
(100, 400)
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace

import numpy as np

from cmcfit.errors import FitError
from cmcfit.fitting.costs import feasibility_of_angles
from cmcfit.fitting.motion import MIN_SAMPLES, RelativeMotion
from cmcfit.options import ConditioningOptions
from cmcfit.results import Conditioning, RangeOfMotion

__all__ = [
    "ConditioningOptions",
    "ConditioningReport",
    "condition",
    "describe",
    "drop_flips",
    "orientation_spread_deg",
    "segment_checks",
    "static_bounds",
    "thumb_speed",
    "with_rom",
]

logger = logging.getLogger(__name__)

#: Window of the moving average applied to positions before differentiating, s.
SMOOTH_S = 0.1
#: Half-span of the central difference, s.
DIFF_HALF_S = 0.15
#: Bursts above the speed threshold shorter than this do not end a static run, s.
MIN_BURST_S = 0.1
#: Window of the moving average of the orientations before their spread is taken, s.
SPREAD_SMOOTH_S = 0.25


@dataclass(frozen=True)
class ConditioningReport:
    """What :func:`condition` did to one repetition, and what it found.

    Attributes
    ----------
    source : str
        The trial.
    rate_hz : float
        Its sampling rate, Hz.
    n_samples : int
        Samples in the trial.
    start, stop : int
        The kept samples are ``start <= k < stop`` (trial sample indices). The clipped ends
        hold every sample cut, gaps (unknown speed) included.
    n_usable : int
        Usable samples (all six markers present, frames defined) among the kept ones.
    spread_deg : float
        99th percentile of the angle between the thumb's orientation in the hand TCS (smoothed
        over :data:`SPREAD_SMOOTH_S`) and its mean orientation, over the kept usable samples,
        degrees.
    options : ConditioningOptions
    rom_deg : RangeOfMotion or None
        FE, AA and PS range of motion of this repetition under the fitted model (shortest
        arcs), degrees (filled in by :func:`with_rom`).
    warnings : tuple of str
        Reasons the fit may not be meaningful (none are raised here now: the verdict holds the
        checks of the samples and the ranges; model files written before may carry some).
    segments : dict or None
        The segment checks (:func:`segment_checks`).
    damaged_rows : tuple of int
        Line numbers of the trial file's damaged rows, which its reader dropped.
    """

    source: str
    rate_hz: float
    n_samples: int
    start: int
    stop: int
    n_usable: int
    spread_deg: float
    options: ConditioningOptions = field(default_factory=ConditioningOptions)
    rom_deg: RangeOfMotion | None = None
    warnings: tuple[str, ...] = ()
    segments: dict | None = None
    damaged_rows: tuple[int, ...] = ()

    @property
    def clipped_start(self) -> int:
        """Samples clipped at the start."""
        return self.start

    @property
    def clipped_end(self) -> int:
        """Samples clipped at the end."""
        return self.n_samples - self.stop

    def record(self) -> Conditioning:
        """What the model file records of this report (``repetitions[i]["conditioning"]``)."""
        return Conditioning(options=self.options, n_samples_in=int(self.n_samples),
                            start=int(self.start), stop=int(self.stop),
                            clipped_start_s=self.clipped_start / self.rate_hz,
                            clipped_end_s=self.clipped_end / self.rate_hz,
                            n_usable=int(self.n_usable), spread_deg=float(self.spread_deg),
                            warnings=tuple(self.warnings), rom_deg=self.rom_deg,
                            segments=self.segments, damaged_rows=tuple(self.damaged_rows))

    def to_dict(self) -> dict:
        """The report as written to the model file (:meth:`record`'s ``to_dict``)."""
        return self.record().to_dict()

    def summary(self) -> str:
        """One line for the terminal (:func:`describe`)."""
        return describe(self.to_dict())


def describe(report: dict) -> str:
    """One line saying what was clipped, from a report dict (:meth:`ConditioningReport.to_dict`,
    as in a model file's ``repetitions[i]["conditioning"]``)."""
    if not report.get("clip_static", True):
        return "static clip off"
    start, end = int(report["clipped_start"]), int(report["clipped_end"])
    if not start and not end:
        return "no static segment at either end"
    return (
        f"clipped {report['clipped_start_s']:.2f} s static at the start and "
        f"{report['clipped_end_s']:.2f} s at the end ({start} + {end} samples under "
        f"{report['static_speed_mm_s']:g} mm/s)"
    )


def _moving_mean(x: np.ndarray, window: int) -> np.ndarray:
    """Centred moving mean along axis 0 that skips NaN; NaN where no more than half of the
    window (truncated at the ends) is present. ``x`` has shape (n, k)."""
    n = x.shape[0]
    ok = np.isfinite(x)
    v = np.where(ok, x, 0.0)
    csum = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(v, axis=0)])
    ccnt = np.concatenate([np.zeros((1, x.shape[1])), np.cumsum(ok, axis=0)])
    half = window // 2
    k = np.arange(n)
    lo = np.clip(k - half, 0, n)
    hi = np.clip(k + half + 1, 0, n)
    total = csum[hi] - csum[lo]
    count = ccnt[hi] - ccnt[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = total / count
    out[2 * count <= (hi - lo)[:, None]] = np.nan
    return out


def thumb_speed(motion: RelativeMotion, rate_hz: float) -> np.ndarray:
    """Speed of the thumb markers in the hand TCS, per trial sample.

    Parameters
    ----------
    motion : RelativeMotion
        Prepared repetition; ``motion.p`` holds T1, T2, T3 in the hand TCS (mm) for the usable
        samples ``motion.keep``.
    rate_hz : float
        Sampling rate, Hz.

    Returns
    -------
    ndarray, shape (n_samples,)
        The largest of the three markers' speeds, mm/s, from positions smoothed over
        :data:`SMOOTH_S` and a central difference over ±:data:`DIFF_HALF_S`; NaN where unknown
        (markers missing).
    """
    n = motion.keep.size
    p = np.full((n, 9), np.nan)
    p[motion.keep] = motion.p.reshape(-1, 9)
    window = max(1, round(SMOOTH_S * rate_hz))
    smooth = _moving_mean(p, window)
    h = max(1, round(DIFF_HALF_S * rate_hz))
    k = np.arange(n)
    hi = np.minimum(k + h, n - 1)
    lo = np.maximum(k - h, 0)
    span = np.maximum(hi - lo, 1) / rate_hz
    v = (smooth[hi] - smooth[lo]) / span[:, None]
    speed = np.sqrt(np.einsum("nij,nij->ni", v.reshape(n, 3, 3), v.reshape(n, 3, 3)))
    return np.fmax.reduce(speed, axis=1)


def _runs(mask: np.ndarray) -> np.ndarray:
    """(start, stop) of each run of True in a boolean array, shape (n_runs, 2)."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return np.column_stack([np.flatnonzero(d == 1), np.flatnonzero(d == -1)])


def static_bounds(
    speed: np.ndarray, rate_hz: float, *, threshold_mm_s: float, min_s: float
) -> tuple[int, int] | None:
    """The samples to keep once static runs at both ends are clipped.

    Parameters
    ----------
    speed : ndarray, shape (n_samples,)
        Thumb speed, mm/s; NaN where unknown (neither static nor moving).
    rate_hz : float
        Sampling rate, Hz.
    threshold_mm_s : float
        A sample is static under this speed, moving at or above it, mm/s.
    min_s : float
        A leading or trailing run is clipped when it holds at least this much static time, s.

    Returns
    -------
    (start, stop) or None
        Keep samples ``start <= k < stop``; None if the thumb never moves (no burst of moving
        samples at least :data:`MIN_BURST_S` long).
    """
    with np.errstate(invalid="ignore"):
        moving = speed >= threshold_mm_s
        static = speed < threshold_mm_s
    burst = max(1, round(MIN_BURST_S * rate_hz))
    runs = _runs(moving)
    runs = runs[(runs[:, 1] - runs[:, 0]) >= burst]
    if not len(runs):
        return None
    first, last = int(runs[0, 0]), int(runs[-1, 1])
    need = min_s * rate_hz
    n = speed.size
    start = first if first > 0 and np.count_nonzero(static[:first]) >= need else 0
    stop = last if last < n and np.count_nonzero(static[last:]) >= need else n
    return start, stop


def orientation_spread_deg(R: np.ndarray, q: float = 99.0, window: int = 1) -> float:
    """Spread of a sequence of rotations: the ``q``-th percentile of the angle from their mean.

    Parameters
    ----------
    R : ndarray, shape (n, 3, 3)
        Rotations in time order (here the thumb TCS in the hand TCS).
    q : float
        Percentile, 0..100.
    window : int
        Moving average of the matrices over this many samples (then projected back onto the
        rotations) before the spread is taken, so that marker noise on a small marker cluster
        does not pass for motion.

    Returns
    -------
    float
        Degrees; 0 for an empty sequence.
    """
    if len(R) == 0:
        return 0.0
    R = np.asarray(R, dtype=float)
    if window > 1 and len(R) > window:
        R = _moving_mean(R.reshape(-1, 9), window).reshape(-1, 3, 3)
        U, _, Vt = np.linalg.svd(R)
        D = np.ones((len(R), 3))
        D[:, 2] = np.sign(np.linalg.det(U @ Vt))
        R = (U * D[:, None, :]) @ Vt
    U, _, Vt = np.linalg.svd(R.mean(axis=0))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
    mean = U @ D @ Vt
    cos = (np.einsum("ij,nij->n", mean, R) - 1.0) / 2.0
    angles = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    return float(np.percentile(angles, q))


def condition(
    motion: RelativeMotion,
    rate_hz: float,
    options: ConditioningOptions | None = None,
) -> tuple[RelativeMotion, ConditioningReport]:
    """Clip the static ends of a prepared repetition and check what is left.

    Parameters
    ----------
    motion : RelativeMotion
        The whole repetition, prepared (``motion.keep`` spans every sample of the trial).
    rate_hz : float
        Sampling rate of the trial, Hz.
    options : ConditioningOptions, optional

    Returns
    -------
    motion : RelativeMotion
        The kept samples (``keep`` spans ``report.start <= k < report.stop``).
    report : ConditioningReport

    Raises
    ------
    FitError
        If the thumb never moves relative to the hand (clipping on), fewer than
        :data:`~cmcfit.fitting.motion.MIN_SAMPLES` usable samples are left, or the thumb's orientation
        in the hand does not spread by ``options.min_spread_deg``.
    """
    opts = options or ConditioningOptions()
    source = motion.source
    n = motion.keep.size
    start, stop = 0, n
    if opts.clip_static:
        bounds = static_bounds(
            thumb_speed(motion, rate_hz),
            rate_hz,
            threshold_mm_s=opts.static_speed_mm_s,
            min_s=opts.static_min_s,
        )
        if bounds is None:
            raise FitError(
                source,
                f"the thumb never moves faster than {opts.static_speed_mm_s:g} mm/s relative "
                "to the hand: a static trial? (--static-speed-mm-s sets the threshold, "
                "--no-clip-static keeps every sample)",
            )
        start, stop = bounds
    if (start, stop) != (0, n):
        index = np.flatnonzero(motion.keep)
        inside = (index >= start) & (index < stop)
        kept = int(np.count_nonzero(inside))
        if kept < MIN_SAMPLES:
            raise FitError(
                source,
                f"only {kept} usable samples once the static ends are clipped "
                f"({start / rate_hz:.2f} s at the start, {(n - stop) / rate_hz:.2f} s at the "
                f"end, gaps included; at least {MIN_SAMPLES} needed; --no-clip-static keeps "
                "them)",
            )
        motion = RelativeMotion.from_arrays(
            motion.R[inside], motion.p[inside], motion.keep[start:stop], source=source,
            mirrored=motion.mirrored,
        )
    spread = orientation_spread_deg(motion.R, window=max(1, round(SPREAD_SMOOTH_S * rate_hz)))
    if spread < opts.min_spread_deg:
        raise FitError(
            source,
            f"the thumb does not rotate relative to the hand ({spread:.2f} deg orientation "
            f"spread, under {opts.min_spread_deg:g} deg): are T1, T2, T3 on the thumb "
            "metacarpal and H1, H2, H3 on the hand?",
        )
    report = ConditioningReport(
        source=source,
        rate_hz=float(rate_hz),
        n_samples=n,
        start=start,
        stop=stop,
        n_usable=motion.n,
        spread_deg=spread,
        options=opts,
    )
    logger.info("%s: %s", source, report.summary())
    return motion, report


def with_rom(report: ConditioningReport, theta: np.ndarray) -> ConditioningReport:
    """The report with the repetition's range of motion under a fitted model.

    Parameters
    ----------
    report : ConditioningReport
        The repetition's report from :func:`condition`.
    theta : ndarray, shape (n, 3)
        (θ1 FE, θ2 PS, θ3 AA) of the repetition's kept samples under the model, canonical,
        radians.

    Returns
    -------
    ConditioningReport
        With ``rom_deg`` set: the shortest arcs of θ1 and θ3 and the spread of θ2
        (:meth:`~cmcfit.results.Feasibility.rom`, the ranges the verdict reads), degrees.
    """
    theta = np.asarray(theta, dtype=float)
    rom_deg = (feasibility_of_angles(theta).rom() if theta.size
               else RangeOfMotion(fe=0.0, aa=0.0, ps=0.0))
    return replace(report, rom_deg=rom_deg)


#: Marker names of each segment's three axis markers, in the protocol's order.
_SEGMENTS = {"hand": ("H1", "H2", "H3"), "thumb": ("T1", "T2", "T3")}


def _turns_deg(R: np.ndarray) -> np.ndarray:
    """Angle between consecutive rotations of a sequence, degrees, shape (n - 1,)."""
    rel = np.einsum("nji,njk->nik", R[:-1], R[1:])
    cos = (np.trace(rel, axis1=1, axis2=2) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def segment_checks(
    markers: np.ndarray,
    motion: RelativeMotion,
    rate_hz: float,
    *,
    max_turn_deg: float = 30.0,
    source: str = "<memory>",
) -> dict:
    """How rigid and well-conditioned each segment is, and where the thumb frame jumps.

    Parameters
    ----------
    markers : ndarray, shape (n_samples, 6, 3)
        H1, H2, H3, T1, T2, T3 of the whole trial, lab frame, mm, NaN for gaps.
    motion : RelativeMotion
        The whole trial's relative motion (``motion.keep`` spans every trial sample).
    rate_hz : float
        Sampling rate, Hz.
    max_turn_deg : float
        A turn of the thumb TCS in the hand TCS above this between consecutive samples is a
        jump, degrees.
    source : str
        The trial (kept in the result).

    Returns
    -------
    dict
        JSON-ready: ``source``; ``spread_mm`` {segment: {"H1–H2": mm, ...}}, the 5th–95th
        percentile spread of each inter-marker distance after a :data:`SMOOTH_S` moving mean
        (white marker noise averages out, a marker on another bone does not); ``triangle_deg``
        {segment: degrees}, the median over samples of the triangle's smallest angle;
        ``roll_deg_per_mm`` {segment: degrees}, how far 1 mm of marker noise normal to the
        plane turns the frame (atan(1 mm / the third marker's median distance from the line
        of the first two)); ``jumps``: ``count``, ``n`` (consecutive sample pairs looked at),
        ``max_deg``, ``threshold_deg`` and ``ranges`` [[first, last, t_s], ...] (trial sample
        indices from 0, and the time of the first).
    """
    m = np.asarray(markers, dtype=float)
    window = max(1, round(SMOOTH_S * rate_hz))
    spread: dict = {}
    triangle: dict = {}
    roll: dict = {}
    for seg, names in _SEGMENTS.items():
        base = 0 if seg == "hand" else 3
        P = m[:, base:base + 3]
        ok = np.all(np.isfinite(P), axis=(1, 2))
        pairs = {}
        for a, b in ((0, 1), (0, 2), (1, 2)):
            d = np.linalg.norm(P[:, a] - P[:, b], axis=1)
            d = _moving_mean(d[:, None], window)[:, 0]
            d = d[np.isfinite(d)]
            if d.size:
                lo, hi = np.percentile(d, [5.0, 95.0])
                pairs[f"{names[a]}–{names[b]}"] = float(hi - lo)
        spread[seg] = pairs
        Q = P[ok]
        if len(Q):
            angs = []
            for k in range(3):
                u = Q[:, (k + 1) % 3] - Q[:, k]
                v = Q[:, (k + 2) % 3] - Q[:, k]
                c = np.einsum("ni,ni->n", u, v) / (np.linalg.norm(u, axis=1)
                                                   * np.linalg.norm(v, axis=1))
                angs.append(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
            triangle[seg] = float(np.median(np.min(angs, axis=0)))
            x = Q[:, 1] - Q[:, 0]
            x /= np.linalg.norm(x, axis=1)[:, None]
            w = Q[:, 2] - Q[:, 0]
            h = np.linalg.norm(w - np.einsum("ni,ni->n", w, x)[:, None] * x, axis=1)
            roll[seg] = float(np.degrees(np.arctan(1.0 / max(float(np.median(h)), 1e-9))))
        else:
            triangle[seg] = float("nan")
            roll[seg] = float("nan")
    index = np.flatnonzero(motion.keep)
    adjacent = np.flatnonzero(np.diff(index) == 1)
    turns = _turns_deg(np.asarray(motion.R, dtype=float))[adjacent] if len(index) > 1 else \
        np.zeros(0)
    big = adjacent[turns > max_turn_deg]
    ranges: list[list] = []
    for k in big:
        first, last = int(index[k]), int(index[k + 1])
        if ranges and first - ranges[-1][1] <= max(1, round(0.1 * rate_hz)):
            ranges[-1][1] = last
        else:
            ranges.append([first, last, first / rate_hz])
    flips = _flipped_segments(np.asarray(motion.R, dtype=float), index, adjacent, turns,
                              max_turn_deg)
    jumps = {"count": int(big.size), "n": int(adjacent.size),
             "max_deg": float(turns.max()) if turns.size else 0.0,
             "threshold_deg": float(max_turn_deg), "ranges": ranges,
             "dropped": [[a, b, a / rate_hz, b / rate_hz] for a, b in flips],
             "n_dropped": int(sum(int(np.count_nonzero((index >= a) & (index <= b)))
                                  for a, b in flips))}
    if big.size:
        logger.info("%s: %d thumb-frame jumps above %g deg", source, big.size, max_turn_deg)
    return {"source": source, "spread_mm": spread, "triangle_deg": triangle,
            "roll_deg_per_mm": roll, "jumps": jumps}


def _flipped_segments(R: np.ndarray, index: np.ndarray, adjacent: np.ndarray,
                      turns: np.ndarray, max_turn_deg: float) -> list[tuple[int, int]]:
    """Runs of samples between a jump out and a jump back: the thumb frame before the first
    jump and after the second agree within ``max_turn_deg`` (a triangle that flipped, or two
    labels swapped for a while). Each run is (first, last) trial sample, inclusive, and holds
    less than half of the samples; later jumps are tried up to three ahead."""
    jumps = [int(k) for k in adjacent[turns > max_turn_deg]]  # R[k] → R[k + 1] jumps
    out: list[tuple[int, int]] = []
    i = 0
    while i < len(jumps):
        a = jumps[i]
        for j in range(i + 1, min(i + 4, len(jumps))):
            b = jumps[j]
            rel = R[a].T @ R[b + 1]
            ang = np.degrees(np.arccos(np.clip((np.trace(rel) - 1.0) / 2.0, -1.0, 1.0)))
            if ang < max_turn_deg and (b - a) < len(index) / 2:
                out.append((int(index[a + 1]), int(index[b])))
                i = j
                break
        i += 1
    return out


def drop_flips(motion: RelativeMotion, checks: dict) -> RelativeMotion:
    """The motion without the samples of the flipped runs that :func:`segment_checks` found
    (``checks["jumps"]["dropped"]``, trial samples, inclusive); unchanged when there are none.

    Parameters
    ----------
    motion : RelativeMotion
        The whole trial (``motion.keep`` spans every trial sample).
    checks : dict
        :func:`segment_checks` of the same trial.

    Returns
    -------
    RelativeMotion
        The dropped samples count as gaps (``keep`` False).
    """
    runs = checks["jumps"].get("dropped") or []
    if not runs:
        return motion
    index = np.flatnonzero(motion.keep)
    out = np.zeros(index.size, dtype=bool)
    for a, b, *_ in runs:
        out |= (index >= a) & (index <= b)
    keep = motion.keep.copy()
    keep[index[out]] = False
    # the verdict says it (frame_jumps): a log record would repeat the reason
    logger.info("%s: dropped %d samples in %d flipped run(s) of the thumb frame", motion.source,
                   int(out.sum()), len(runs))
    return RelativeMotion.from_arrays(motion.R[~out], motion.p[~out], keep, source=motion.source,
                                      mirrored=motion.mirrored)
