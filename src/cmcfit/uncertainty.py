"""How far one fit can be trusted: a moving-block bootstrap of the repetitions (docs/validation.md).

Each repetition is resampled in time by moving blocks (Künsch 1989): blocks of ``block``
consecutive usable samples, starting at uniformly drawn samples, are laid end to end until the
repetition's length is reached. The samples of a calibration movement are strongly
autocorrelated (a 100 Hz recording of a movement lasting seconds, with a smooth soft-tissue
artifact), so an i.i.d. bootstrap would treat every sample as new information and give cones
that are far too narrow; blocks of about one second keep the within-block dependence.

Every replicate is refitted by the fit's own search, warm-started: each repetition's polish
starts from the distinct optima its search found (:attr:`RepetitionFit.optima`), on the
resampled data, over the same admissible set; cross-validation then picks a repetition's answer
as :func:`cmcfit.fitting.fit.fit_hand` does, and the final numbers are computed on the
resampled repetitions together. ``start="cold"`` runs the whole search instead
(benchmarks/bench_bootstrap.py measures how often the two agree).

Replicate ``b`` draws its blocks from ``numpy.random.SeedSequence([seed, b])``, and the
replicates run in fixed chunks on any :class:`concurrent.futures.Executor` (the study's process
pool, or a Dask ``client.get_executor()``), so the result is the same for a seed whatever the
number of workers.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, cast

import numpy as np

from cmcfit.executors import map_jobs

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.fitting.motion import RelativeMotion
    from cmcfit.model import FitResult
    from cmcfit.names import Objective

__all__ = [
    "AxisCone",
    "Uncertainty",
    "axis_cone",
    "block_indices",
    "bootstrap",
    "bootstrap_trials",
    "percentile_interval",
]

log = logging.getLogger(__name__)

#: Replicates per executor task (fixed, so the chunks do not depend on the worker count).
CHUNK = 8
#: Coverage of the cones and intervals.
LEVEL = 0.95
#: Step of a warm-start polish from a known optimum, radians of tilt.
WARM_STEP = 0.05
#: Two answers are in the same basin when both axes are within this of each other, degrees.
SAME_BASIN_DEG = 5.0

Start = Literal["warm", "cold"]


def block_indices(n: int, block: int, rng: np.random.Generator) -> np.ndarray:
    """Sample indices of one moving-block resample of a series of ``n`` samples.

    Parameters
    ----------
    n : int
        Length of the series (usable samples of a repetition).
    block : int
        Block length, samples (clipped to 1..n).
    rng : numpy.random.Generator

    Returns
    -------
    ndarray of int, shape (n,)
        ``ceil(n / block)`` blocks of consecutive indices, each starting at a uniform draw from
        ``0 .. n - block``, concatenated and cut to ``n``.

    Examples
    --------
    >>> import numpy as np
    >>> idx = block_indices(10, 4, np.random.default_rng(0))
    >>> idx.shape, bool(np.all(np.diff(idx[:4]) == 1))
    ((10,), True)
    """
    block = int(min(max(block, 1), n))
    k = -(-n // block)
    starts = rng.integers(0, n - block + 1, size=k)
    return (starts[:, None] + np.arange(block)[None, :]).ravel()[:n]


def _line_angle_deg(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle between lines (sign-free), degrees; u (..., 3), v (3,)."""
    return np.rad2deg(np.arccos(np.clip(np.abs(u @ v), 0.0, 1.0)))


@dataclass(frozen=True)
class AxisCone:
    """Spherical mean and cone of bootstrap axes.

    Attributes
    ----------
    mean : tuple of float
        Spherical mean direction of the bootstrap axes, each first signed into the hemisphere of
        the estimate (unit; the frame of the axis: hand TCS for FE, thumb TCS for AA).
    half_angle_deg : float
        The ``level`` quantile of the angles between the bootstrap axes and ``mean``, degrees:
        the cone about ``mean`` holding that share of the bootstrap axes.
    from_estimate_deg : float
        Angle between ``mean`` and the estimate, degrees.
    """

    mean: tuple[float, float, float]
    half_angle_deg: float
    from_estimate_deg: float

    def contains(self, axis: np.ndarray) -> bool:
        """Whether the line ``axis`` (either sign) lies inside the cone."""
        a = np.asarray(axis, dtype=float)
        return bool(_line_angle_deg(a / np.linalg.norm(a), np.asarray(self.mean))
                    <= self.half_angle_deg)

    def to_dict(self) -> dict[str, Any]:
        return {"mean": [float(v) for v in self.mean],
                "half_angle_deg": float(self.half_angle_deg),
                "from_estimate_deg": float(self.from_estimate_deg)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AxisCone:
        """Inverse of :meth:`to_dict`."""
        m = [float(v) for v in data["mean"]]
        return cls(mean=(m[0], m[1], m[2]), half_angle_deg=float(data["half_angle_deg"]),
                   from_estimate_deg=float(data["from_estimate_deg"]))


def axis_cone(axes: np.ndarray, estimate: np.ndarray, level: float = LEVEL) -> AxisCone:
    """Spherical mean and ``level`` cone of a set of axes (lines), signed to an estimate.

    Parameters
    ----------
    axes : ndarray, shape (n, 3)
        Bootstrap axes (any sign, any length > 0).
    estimate : ndarray, shape (3,)
        The fitted axis; each row of ``axes`` is signed into its hemisphere first.
    level : float
        Share of the axes the cone holds (0 < level < 1).

    Returns
    -------
    AxisCone
        The mean is :func:`scipy.stats.directional_stats`'s mean direction (the normalised
        resultant); the half-angle the ``level`` quantile (linear interpolation) of the angles
        from it.
    """
    from scipy.stats import directional_stats

    a = np.asarray(axes, dtype=float)
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    e = np.asarray(estimate, dtype=float)
    e = e / np.linalg.norm(e)
    a = np.where((a @ e)[:, None] < 0, -a, a)
    mean = directional_stats(a).mean_direction
    ang = np.rad2deg(np.arccos(np.clip(a @ mean, -1.0, 1.0)))
    return AxisCone(mean=(float(mean[0]), float(mean[1]), float(mean[2])),
                    half_angle_deg=float(np.quantile(ang, level)),
                    from_estimate_deg=float(np.rad2deg(np.arccos(np.clip(mean @ e, -1, 1)))))


def percentile_interval(values: np.ndarray, level: float = LEVEL) -> tuple[float, float]:
    """Central ``level`` percentile interval of bootstrap values (NaNs ignored)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (float("nan"), float("nan"))
    lo, hi = np.quantile(v, [(1 - level) / 2, (1 + level) / 2])
    return (float(lo), float(hi))


@dataclass(frozen=True)
class Uncertainty:
    """The bootstrap of one fit (model file key ``uncertainty``).

    Attributes
    ----------
    n : int
        Replicates drawn.
    n_failed : int
        Replicates whose refit failed (no finite cost); left out of every figure below.
    block_s : float
        Block length, s.
    block_samples : tuple of int
        Block length of each repetition, samples.
    seed : int
    start : {"warm", "cold"}
        How each replicate was refitted (see the module docstring).
    level : float
        Coverage of the cones and intervals.
    fe, aa : AxisCone
        FE axis (hand TCS) and AA axis (thumb TCS).
    d_mm, skew_deg : tuple of float
        Percentile intervals of the FE–AA separation (physical sign), mm, and of the skew, deg.
    rom_deg : dict of str to tuple of float
        Percentile intervals of the ranges of motion ``fe``, ``aa``, ``ps``, degrees.
    other_basin : float
        Share of the replicates whose answer lies in a different basin from the estimate's
        (nearer, on both axes, to another distinct optimum of the fit's searches than to the
        estimate, or more than 3 · ``SAME_BASIN_DEG`` = 15° from the estimate on either axis).
    elapsed_s : float
        Wall time, s (not compared).
    fe_axes, aa_axes : ndarray, shape (n - n_failed, 3) or None
        The replicates' axes (signed to the estimate); not written to the model file.
    """

    n: int
    n_failed: int
    block_s: float
    block_samples: tuple[int, ...]
    seed: int
    start: str
    level: float
    fe: AxisCone
    aa: AxisCone
    d_mm: tuple[float, float]
    skew_deg: tuple[float, float]
    rom_deg: dict[str, tuple[float, float]]
    other_basin: float
    elapsed_s: float = field(default=0.0, compare=False)
    fe_axes: np.ndarray | None = field(default=None, compare=False, repr=False)
    aa_axes: np.ndarray | None = field(default=None, compare=False, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The model file's ``uncertainty`` section (mm, degrees)."""
        return {
            "method": "moving-block bootstrap",
            "n": int(self.n),
            "n_failed": int(self.n_failed),
            "block_s": float(self.block_s),
            "block_samples": [int(b) for b in self.block_samples],
            "seed": int(self.seed),
            "start": self.start,
            "level": float(self.level),
            "fe_axis": self.fe.to_dict(),
            "aa_axis": self.aa.to_dict(),
            "d_mm": [float(v) for v in self.d_mm],
            "skew_deg": [float(v) for v in self.skew_deg],
            "rom_deg": {k: [float(lo), float(hi)] for k, (lo, hi) in self.rom_deg.items()},
            "other_basin": float(self.other_basin),
            "elapsed_s": float(self.elapsed_s),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Uncertainty:
        """Inverse of :meth:`to_dict` (without the replicates' axes)."""

        def pair(v: Sequence) -> tuple[float, float]:
            return (_float(v[0]), _float(v[1]))

        return cls(n=int(data["n"]), n_failed=int(data["n_failed"]),
                   block_s=float(data["block_s"]),
                   block_samples=tuple(int(b) for b in data["block_samples"]),
                   seed=int(data["seed"]), start=str(data["start"]),
                   level=float(data["level"]), fe=AxisCone.from_dict(data["fe_axis"]),
                   aa=AxisCone.from_dict(data["aa_axis"]), d_mm=pair(data["d_mm"]),
                   skew_deg=pair(data["skew_deg"]),
                   rom_deg={str(k): pair(v) for k, v in data["rom_deg"].items()},
                   other_basin=float(data["other_basin"]),
                   elapsed_s=_float(data.get("elapsed_s", 0.0)))

    def summary_lines(self) -> list[str]:
        """Terminal lines for ``cmcfit fit --bootstrap``."""
        pct = f"{100 * self.level:g} %"
        r = self.rom_deg
        return [
            (f"  bootstrap: {self.n - self.n_failed} of {self.n} replicates ({self.start} "
             f"start, blocks of {self.block_s:g} s), {self.elapsed_s:.1f} s"),
            (f"    FE axis: {pct} cone {self.fe.half_angle_deg:.1f} deg about the bootstrap mean "
             f"({self.fe.from_estimate_deg:.1f} deg from the estimate)"),
            (f"    AA axis: {pct} cone {self.aa.half_angle_deg:.1f} deg about the bootstrap mean "
             f"({self.aa.from_estimate_deg:.1f} deg from the estimate)"),
            (f"    {pct} intervals: d {self.d_mm[0]:.2f} to {self.d_mm[1]:.2f} mm, skew "
             f"{self.skew_deg[0]:.1f} to {self.skew_deg[1]:.1f} deg"),
            (f"    RoM: FE {r['fe'][0]:.1f} to {r['fe'][1]:.1f}, AA {r['aa'][0]:.1f} to "
             f"{r['aa'][1]:.1f}, PS {r['ps'][0]:.1f} to {r['ps'][1]:.1f} deg"),
            f"    replicates in a different basin: {100 * self.other_basin:.1f} %",
        ]


def _float(v: Any) -> float:
    return float("nan") if v is None else float(v)


@dataclass(frozen=True)
class _Job:
    """What a chunk of replicates needs (pickled to the workers)."""

    motions: tuple  # of RelativeMotion
    blocks: tuple[int, ...]
    seed: int
    replicates: tuple[int, ...]
    method: str
    weights: Any
    reference: Any
    options: Any
    constant: Any
    starts: tuple  # per repetition: ((zh, zt), ...) warm starts
    start: str


def _resample(m: RelativeMotion, block: int, rng: np.random.Generator) -> RelativeMotion:
    from cmcfit.fitting.motion import RelativeMotion

    idx = block_indices(m.n, block, rng)
    return RelativeMotion.from_arrays(m.R[idx], m.p[idx], source=m.source, mirrored=m.mirrored)


def _warm(motion, starts, method, weights, reference, options):
    """Polish each start on ``motion`` with the search's objective; the best (zh, zt, cost)."""
    from cmcfit.fitting.kernels import TiltObjective
    from cmcfit.fitting.search import _polish, axis_to_tilt, tilt_to_axis
    from cmcfit.joint import rotation_with_z

    R_h = rotation_with_z(reference.fe_hand)
    R_t = rotation_with_z(reference.aa_thumb)
    f = TiltObjective(motion, R_h, R_t, weights, method, options.admissible)
    best = None
    for zh, zt in starts:
        zh = zh if zh @ reference.fe_hand >= 0 else -zh
        zt = zt if zt @ reference.aa_thumb >= 0 else -zt
        x0 = np.concatenate([axis_to_tilt(zh, R_h), axis_to_tilt(zt, R_t)])
        r = _polish(f, x0, WARM_STEP, tol_x=options.tol_x, tol_f=options.tol_f,
                    max_evals=options.max_evals)
        if best is None or r.cost < best.cost:
            best = r
    assert best is not None
    return tilt_to_axis(best.tilt[:2], R_h), tilt_to_axis(best.tilt[2:], R_t), best.cost


def _replicate(job: _Job, b: int) -> np.ndarray:
    """One replicate: row of 12 numbers (zh 3, zt 3, d mm, skew deg, RoM fe aa ps deg, ok)."""
    from cmcfit.errors import FitError
    from cmcfit.fitting.fit import repetition_seeds, signed_evaluation
    from cmcfit.fitting.kernels import costs_of
    from cmcfit.fitting.motion import concatenate
    from cmcfit.fitting.search import search_axes

    rng = np.random.default_rng(np.random.SeedSequence([job.seed, b]))
    motions = [_resample(m, k, rng) for m, k in zip(job.motions, job.blocks)]
    arc = job.options.admissible.enabled
    objective = "anatomy" if job.method == "constant" else job.method
    try:
        if job.method == "constant":
            answers = [(job.constant.fe_hand, job.constant.aa_thumb)] * len(motions)
        elif job.start == "cold":
            seeds = repetition_seeds(int(rng.integers(2**63)), len(motions))
            answers = []
            for m, s in zip(motions, seeds):
                r = search_axes(m, method=cast("Objective", job.method), weights=job.weights,
                                reference=job.reference, options=job.options, seed=s)
                answers.append((r.zh, r.zt))
        else:
            answers = [_warm(m, st, job.method, job.weights, job.reference, job.options)[:2]
                       for m, st in zip(motions, job.starts)]
        choice = 0
        if len(motions) == 2:
            cv = [float(costs_of(motions[1 - i], np.concatenate(answers[i])[None], job.weights,
                                 objective, arc=arc)[0]) for i in range(2)]
            choice = int(np.argmin(cv))
        ev = signed_evaluation(concatenate(motions), *answers[choice], job.reference,
                               job.weights, arc=arc)
    except (FitError, ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
        # a degenerate resample: counted, not fatal
        log.debug("bootstrap replicate %d failed: %s", b, exc)
        return np.full(12, np.nan)
    r1, r2, r3 = np.rad2deg(ev.ranges)
    return np.array([*ev.zh, *ev.zt, float(ev.loc.d_physical),
                     float(np.rad2deg(ev.theta[:, 1].mean())), r1, r3, r2, 1.0])


def _run_chunk(job: _Job) -> np.ndarray:
    return np.array([_replicate(job, b) for b in job.replicates]).reshape(-1, 12)


def _other_basin(zh: np.ndarray, zt: np.ndarray, est_h: np.ndarray, est_t: np.ndarray,
                 optima: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """Per replicate: whether its axes lie in another basin than the estimate's."""
    d_est = np.maximum(_line_angle_deg(zh, est_h), _line_angle_deg(zt, est_t))
    out = d_est > 3 * SAME_BASIN_DEG
    for oh, ot in optima:
        if max(_line_angle_deg(oh, est_h), _line_angle_deg(ot, est_t)) <= SAME_BASIN_DEG:
            continue  # the estimate's own basin
        d = np.maximum(_line_angle_deg(zh, oh), _line_angle_deg(zt, ot))
        out |= d < d_est
    return out


def bootstrap(
    result: FitResult,
    motions: Sequence[RelativeMotion],
    *,
    n: int = 200,
    block_samples: Sequence[int],
    block_s: float = 1.0,
    seed: int = 0,
    start: Start = "warm",
    executor: cf.Executor | None = None,
    workers: int | None = 1,
    level: float = LEVEL,
) -> Uncertainty:
    """Moving-block bootstrap of a fit (see the module docstring).

    Parameters
    ----------
    result : FitResult
        The fit of ``motions`` (its method, weights, reference, search options and optima are
        reused).
    motions : sequence of RelativeMotion
        The prepared repetitions the fit used, in the same order.
    n : int
        Replicates (>= 2).
    block_samples : sequence of int
        Block length of each repetition, samples (``round(block_s * rate_hz)``).
    block_s : float
        The block length in seconds, recorded.
    seed : int
        Seed of the block draws: the same seed gives the same result for any executor.
    start : {"warm", "cold"}
        Warm: polish from the fit's optima; cold: the full search for every replicate.
    executor : concurrent.futures.Executor, optional
        Where the chunks run (a process pool, or a Dask ``Client.get_executor()``); by default
        a process pool of ``workers`` (none for ``workers=1``: run here).
    workers : int, optional
        Processes of the default pool (None: all cores).
    level : float
        Coverage of the cones and intervals.

    Returns
    -------
    Uncertainty

    Raises
    ------
    FitError
        If fewer than two replicates could be refitted.
    """
    if n < 2:
        raise ValueError(f"Expected `n` >= 2 bootstrap replicates, got {n}")
    if len(block_samples) != len(motions) or len(motions) != len(result.repetitions):
        raise ValueError(f"Expected one block length and one fitted repetition per motion, got "
                         f"{len(block_samples)} blocks, {len(result.repetitions)} repetitions "
                         f"and {len(motions)} motions")
    if start not in ("warm", "cold"):
        raise ValueError(f"Expected `start` 'warm' or 'cold', got {start!r}")
    from cmcfit.fitting.search import SearchOptions
    from cmcfit.presets import AxisReference

    t0 = time.perf_counter()
    opts = result.optimizer.options
    if result.model.method != "constant" and opts.kind == "none":
        opts = SearchOptions(admissible=opts.admissible)
    starts = []
    for rep in result.repetitions:
        st = [(o.zh, o.zt) for o in rep.optima]  # the repetition's answer is the first
        starts.append(tuple(st) or ((np.asarray(rep.fe_axis), np.asarray(rep.aa_axis)),))
    m = result.model
    constant = AxisReference(m.fe_axis, m.aa_axis, name="fit")
    chunks = [tuple(range(i, min(i + CHUNK, n))) for i in range(0, n, CHUNK)]
    jobs = [_Job(tuple(motions), tuple(int(k) for k in block_samples), int(seed), c,
                 m.method, result.weights, result.reference, opts, constant, tuple(starts),
                 start) for c in chunks]
    rows = map_jobs(_run_chunk, jobs, executor=executor, workers=workers)
    table = np.vstack(rows)
    ok = table[:, 11] == 1.0
    good = table[ok]
    if good.shape[0] < 2:
        from cmcfit.errors import FitError

        source = " + ".join(m.source for m in motions)
        raise FitError(source, f"only {good.shape[0]} of {n} bootstrap replicates could be "
                               "refitted")
    fe = axis_cone(good[:, 0:3], m.fe_axis, level)
    aa = axis_cone(good[:, 3:6], m.aa_axis, level)
    zh = np.where((good[:, 0:3] @ m.fe_axis)[:, None] < 0, -good[:, 0:3], good[:, 0:3])
    zt = np.where((good[:, 3:6] @ m.aa_axis)[:, None] < 0, -good[:, 3:6], good[:, 3:6])
    optima = [(o.zh, o.zt) for rep in result.repetitions for o in rep.optima]
    other = _other_basin(zh, zt, m.fe_axis, m.aa_axis, optima)
    out = Uncertainty(
        n=int(n), n_failed=int(n - good.shape[0]), block_s=float(block_s),
        block_samples=tuple(int(k) for k in block_samples), seed=int(seed), start=start,
        level=float(level), fe=fe, aa=aa, d_mm=percentile_interval(good[:, 6], level),
        skew_deg=percentile_interval(good[:, 7], level),
        rom_deg={"fe": percentile_interval(good[:, 8], level),
                 "aa": percentile_interval(good[:, 9], level),
                 "ps": percentile_interval(good[:, 10], level)},
        other_basin=float(np.mean(other)), elapsed_s=time.perf_counter() - t0,
        fe_axes=zh, aa_axes=zt)
    log.info("bootstrap: %d replicates in %.1f s", n, out.elapsed_s)
    return out


def bootstrap_trials(
    result: FitResult,
    trials: Sequence[Any],
    *,
    marker_map: Any = None,
    conditioning: Any = None,
    n: int = 200,
    block_s: float = 1.0,
    seed: int = 0,
    workers: int | None = None,
    executor: cf.Executor | None = None,
) -> Uncertainty:
    """:func:`bootstrap` of a fit of trial files (or :class:`~cmcfit.io.Trial` objects).

    The trials are prepared again exactly as :func:`cmcfit.api.fit_hand` prepared them (same
    marker map, side and conditioning), and each repetition's block is ``round(block_s ·
    rate_hz)`` samples (at least 1).

    Raises
    ------
    ValueError
        If ``block_s`` is not positive or ``n`` < 2.
    """
    from cmcfit.api import _prepared, _trial

    if not block_s > 0:
        raise ValueError(f"Expected `block_s` > 0, got {block_s}")
    read = [_trial(t) for t in trials]
    motions = [_prepared(t, marker_map, result.model.side, conditioning)[0] for t in read]
    blocks = [max(1, round(block_s * t.rate_hz)) for t in read]
    return bootstrap(result, motions, n=n, block_samples=blocks, block_s=block_s, seed=seed,
                     workers=workers, executor=executor)
