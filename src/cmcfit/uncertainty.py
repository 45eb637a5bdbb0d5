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
by the fit's own rule (:func:`cmcfit.fitting.refit.refit`, which
:func:`cmcfit.fitting.fit.fit_hand` runs too), and the final numbers are computed on the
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
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, cast

import numpy as np

from cmcfit.executors import map_jobs
from cmcfit.options import BootstrapOptions
from cmcfit.results import LEVEL, AxisCone, Uncertainty
from cmcfit.stats import line_angle_deg

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.fitting.motion import RelativeMotion
    from cmcfit.model import FitResult
    from cmcfit.names import Side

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
class _Job:
    """What a chunk of replicates needs (pickled to the workers)."""

    motions: tuple  # of RelativeMotion
    blocks: tuple[int, ...]
    seed: int
    replicates: tuple[int, ...]
    spec: Any  # the fit's FitSpec (a constant fit's: its model's axes)
    starts: tuple  # per repetition: ((zh, zt), ...) warm starts
    start: str


def _resample(m: RelativeMotion, block: int, rng: np.random.Generator) -> RelativeMotion:
    from cmcfit.fitting.motion import RelativeMotion

    idx = block_indices(m.n, block, rng)
    return RelativeMotion.from_arrays(m.R[idx], m.p[idx], source=m.source, mirrored=m.mirrored)


def _replicate(job: _Job, b: int) -> np.ndarray:
    """One replicate: row of 12 numbers (zh 3, zt 3, d mm, skew deg, RoM fe aa ps deg, ok)."""
    from cmcfit.errors import FitError
    from cmcfit.fitting.refit import Start, refit, repetition_seeds

    rng = np.random.default_rng(np.random.SeedSequence([job.seed, b]))
    motions = [_resample(m, k, rng) for m, k in zip(job.motions, job.blocks)]
    try:
        if not job.spec.method.searches:
            start = Start(axes=job.spec.constant_axes)
        elif job.start == "cold":
            start = Start(seeds=tuple(repetition_seeds(int(rng.integers(2**63)), len(motions))))
        else:
            start = Start(warm=job.starts)
        # a replicate reads only the final axes: a joint fit's repetitions' own answers
        # (diagnostics the joint answer does not depend on) are not sought
        ev = refit(motions, start, job.spec, answers=False).evaluation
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
    d_est = np.maximum(line_angle_deg(zh, est_h), line_angle_deg(zt, est_t))
    out = d_est > 3 * SAME_BASIN_DEG
    for oh, ot in optima:
        if max(line_angle_deg(oh, est_h), line_angle_deg(ot, est_t)) <= SAME_BASIN_DEG:
            continue  # the estimate's own basin
        d = np.maximum(line_angle_deg(zh, oh), line_angle_deg(zt, ot))
        out |= d < d_est
    return out


def bootstrap(
    result: FitResult,
    motions: Sequence[RelativeMotion],
    *,
    n: int = 200,
    block_samples: Sequence[int],
    block_s: float = BootstrapOptions.block_s,
    seed: int = 0,
    start: Start = "warm",
    executor: cf.Executor | None = None,
    workers: int | None = 1,
    level: float = LEVEL,
    on_done: Callable[[int, int], None] | None = None,
) -> Uncertainty:
    """Moving-block bootstrap of a fit (see the module docstring).

    Parameters
    ----------
    result : FitResult
        The fit of ``motions``: its spec (:attr:`~cmcfit.model.FitResult.spec`, else what its
        model file records, :meth:`cmcfit.fitting.spec.FitSpec.from_result`) and its optima
        are reused.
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
    on_done : callable, optional
        ``on_done(n_done, n_total)`` in replicates, as each chunk of replicates is refitted
        (for progress).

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
    from cmcfit.fitting.refit import Start

    t0 = time.perf_counter()
    spec = _spec_of(result)
    starts = Start.from_fit(result.repetitions).warm or ()
    if result.joint is not None:  # a joint fit: its answer first in every repetition's starts
        from cmcfit.fitting.hybrid import joint_starts

        starts = joint_starts(result.joint, starts)
    m = result.model
    chunks = [tuple(range(i, min(i + CHUNK, n))) for i in range(0, n, CHUNK)]
    jobs = [_Job(tuple(motions), tuple(int(k) for k in block_samples), int(seed), c, spec,
                 starts, start) for c in chunks]
    replicates = None if on_done is None else _replicates_done(on_done, n)
    rows = map_jobs(_run_chunk, jobs, executor=executor, workers=workers,
                    on_done=replicates)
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


def _spec_of(result: FitResult) -> Any:
    """The spec a replicate is refitted by: the fit's, with a ``constant`` fit's axes those of
    its model (signed as reported); a result read from a file: what its file records."""
    from dataclasses import replace

    from cmcfit.fitting.spec import FitSpec
    from cmcfit.presets import AxisReference

    spec = result.spec if result.spec is not None else FitSpec.from_result(result)
    if spec.method.searches:
        return spec
    m = result.model
    return replace(spec, constant_axes=AxisReference(m.fe_axis, m.aa_axis, name="fit"))


def bootstrap_trials(
    result: FitResult,
    trials: Sequence[Any],
    *,
    marker_map: Any = None,
    conditioning: Any = None,
    n: int = 200,
    block_s: float = BootstrapOptions.block_s,
    seed: int = 0,
    workers: int | None = None,
    executor: cf.Executor | None = None,
    on_done: Callable[[int, int], None] | None = None,
) -> Uncertainty:
    """:func:`bootstrap` of a fit of trial files (or :class:`~cmcfit.io.Trial` objects).

    The trials are prepared again exactly as :func:`cmcfit.api.fit_hand` prepared them: the same
    marker map and side, and the fit's spec (:attr:`~cmcfit.model.FitResult.spec`: its
    conditioning and the thresholds of the turns it dropped), so that the replicates resample
    the fit's own samples. ``conditioning`` is only for a result read from a file (which
    records neither), with the default thresholds. Each repetition's block is ``round(block_s ·
    rate_hz)`` samples (at least 1).

    Raises
    ------
    ValueError
        If ``block_s`` is not positive or ``n`` < 2, or ``conditioning`` is given for a result
        that has its spec.
    """
    from cmcfit.api import prepare
    from cmcfit.fitting.spec import FitSpec

    BootstrapOptions(block_s=block_s)  # checked
    if result.spec is not None and conditioning is not None:
        raise ValueError("Expected no `conditioning` for a fit that has its spec (the "
                         "bootstrap prepares the trials by the fit's own)")
    spec = result.spec if result.spec is not None else FitSpec.from_result(
        result, conditioning=conditioning)
    prepared = [prepare(t, marker_map=marker_map, side=cast("Side", result.model.side),
                        spec=spec) for t in trials]
    motions = [p.motion for p in prepared]
    blocks = [max(1, round(block_s * p.report.rate_hz)) for p in prepared]
    return bootstrap(result, motions, n=n, block_samples=blocks, block_s=block_s, seed=seed,
                     workers=workers, executor=executor, on_done=on_done)


def _replicates_done(on_done: Callable[[int, int], None], n: int) -> Callable[[int, int], None]:
    """A chunk-count callback that reports replicates (every chunk but the last holds
    :data:`CHUNK`)."""
    def report(chunks_done: int, n_chunks: int) -> None:
        on_done(n if chunks_done >= n_chunks else min(n, chunks_done * CHUNK), n)

    return report
