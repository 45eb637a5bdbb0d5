"""The two-stage estimator: the FE axis of the anatomy cost, the AA axis of the 2-DOF
reconstruction (docs/hybrid.md).

The published anatomy cost pins the FE axis well but biases the AA axis: its range-ratio term
rewards turning the AA axis about the common perpendicular (on exact phantom data ~19°, almost
all of it in the skew). The 2-DOF reconstruction error (θ2 fixed to its mean) is the least
biased criterion for the AA axis once the FE axis is known. So:

Stage 1 (:func:`joint_search`)
    The anatomy search of :func:`cmcfit.fitting.search.search_axes` over the admissible set on
    both repetitions' samples together (one set of axes and locations for the joined samples);
    its FE axis is kept.
Stage 2 (:func:`search_aa_axis`)
    The FE axis fixed, the 2-DOF reconstruction RMS minimised over the AA axis alone: a covering
    of the AA hemisphere (a Fibonacci lattice, evaluated on a subsample), then Nelder–Mead
    polishes of its best distinct cells on all samples; same admissible set.

The diagnostics (:func:`hybrid_diagnostics`): the 2-DOF reconstruction searched over both axes
on the joined samples (the published ``recon2`` search), and each repetition's own two-stage
answer. Everything is built from the search machinery of :mod:`cmcfit.fitting.search` and the
compiled objectives of :mod:`cmcfit.fitting.kernels` (the ``recon2`` objective with the FE tilt
held fixed); no new kernel.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from cmcfit.errors import FitError
from cmcfit.fitting.motion import RelativeMotion, concatenate
from cmcfit.fitting.search import (
    AGREE_TOL,
    BASIN_ANGLE,
    WARM_STEP,
    Optimum,
    Restart,
    SearchOptions,
    SearchResult,
    apart,
    axis_to_tilt,
    feasibility_of,
    hemisphere_tilts,
    line_of_tilt,
    polish_tilt,
    search_axes,
    tilt_to_axis,
)
from cmcfit.joint import rotation_with_z
from cmcfit.names import BAD_COST, INFEASIBLE, Objective
from cmcfit.options import KernelWeights, Weights
from cmcfit.presets import DEFAULT, AxisReference
from cmcfit.stats import line_angle_deg

__all__ = [
    "AA_GRID",
    "AA_POLISH",
    "WARM_AA_GRID",
    "WARM_AA_POLISH",
    "WARM_TOL",
    "HybridDiagnostics",
    "TwoStage",
    "hybrid_diagnostics",
    "joint_search",
    "joint_starts",
    "search_aa_axis",
    "two_dof_polish",
    "two_stage",
]

#: Directions of the stage-2 covering of the AA hemisphere (spacing about 10°); measured in
#: benchmarks/bench_hybrid.py against a dense reference.
AA_GRID = 300
#: Distinct cells of the stage-2 covering polished on all samples.
AA_POLISH = 4


def joint_search(
    motions: Sequence[RelativeMotion],
    *,
    method: Objective = "anatomy",
    weights: Weights | KernelWeights | None = None,
    reference: AxisReference = DEFAULT,
    options: SearchOptions | None = None,
    seed: int = 0,
) -> SearchResult:
    """One search over the joined samples of all repetitions (one set of axes and locations).

    Exactly :func:`cmcfit.fitting.search.search_axes` on
    :func:`cmcfit.fitting.motion.concatenate` of ``motions``.

    Parameters
    ----------
    motions : sequence of RelativeMotion
        The repetitions of one hand (one or more).
    method, weights, reference, options, seed
        As for :func:`~cmcfit.fitting.search.search_axes`.

    Returns
    -------
    SearchResult
    """
    if not motions:
        raise ValueError("Expected at least one repetition, got none")
    return search_axes(concatenate(list(motions)), method=method, weights=weights,
                       reference=reference, options=options, seed=seed)


class _FixedFE:
    """A 4-D tilt objective seen as a function of the AA tilt alone (the FE tilt held)."""

    def __init__(self, f, tilt_h: np.ndarray) -> None:
        self.f = f
        self.tilt_h = np.asarray(tilt_h, dtype=float)

    def full(self, tilt_t: np.ndarray) -> np.ndarray:
        tilt_t = np.asarray(tilt_t, dtype=float).reshape(-1, 2)
        return np.hstack([np.broadcast_to(self.tilt_h, (tilt_t.shape[0], 2)), tilt_t])

    def batch(self, tilts_t: np.ndarray) -> np.ndarray:
        return self.f.batch(self.full(tilts_t))

    def __call__(self, tilt_t: np.ndarray) -> float:
        return self.f(self.full(tilt_t)[0])

    def nelder_mead(self, sim: np.ndarray, **kwargs):
        """The compiled Nelder–Mead over the AA tilt (:meth:`TiltObjective.nelder_mead`)."""
        return self.f.nelder_mead(sim, fixed=self.tilt_h, **kwargs)

    @property
    def n_evals(self) -> int:
        return int(self.f.n_evals)


def search_aa_axis(
    motion: RelativeMotion,
    zh: np.ndarray,
    *,
    weights: Weights | KernelWeights | None = None,
    reference: AxisReference = DEFAULT,
    options: SearchOptions | None = None,
    seed: int = 0,
    grid: int = AA_GRID,
    polish: int = AA_POLISH,
) -> SearchResult:
    """Stage 2: with the FE axis fixed, the AA axis minimising the 2-DOF reconstruction RMS.

    A covering of the AA hemisphere (``grid`` directions of a Fibonacci lattice placed by
    ``seed``) is evaluated on a subsample of at most ``options.coarse_samples`` samples; its
    ``polish`` best distinct cells are polished by Nelder–Mead in the 2-D AA tilt on all samples
    (``options.tol_x``, ``tol_f``, ``max_evals`` of the ``global`` search). The objective is the
    compiled ``recon2`` objective over ``options.admissible``: outside the set a candidate ranks
    above every admissible one by its violation.

    Parameters
    ----------
    motion : RelativeMotion
    zh : ndarray, shape (3,)
        The fixed FE axis, hand TCS.
    weights : Weights, optional
        Only the location solve's settings matter (the 2-DOF RMS has no weights).
    reference : AxisReference
        Hemisphere centre of the covering (``reference.aa_thumb``) and of the tilts.
    options : SearchOptions, optional
        Subsample, tolerances and admissible set (default ``SearchOptions()``); a ``paper``
        stage 1 still gets this covering in stage 2.
    seed : int
        Placement of the covering.
    grid, polish : int
        Directions of the covering; distinct cells polished.

    Returns
    -------
    SearchResult
        ``zh`` the given axis, ``zt`` the AA axis found, ``cost`` its 2-DOF RMS (mm; over the
        admissible set as for every search), ``restarts`` the polishes with 4-D tilts (the FE
        tilt fixed), ``n_coarse`` = ``grid``, ``search`` = ``"aa"``, ``literal`` None.

    Raises
    ------
    FitError
        When no AA axis gives a finite cost.
    """
    from cmcfit.fitting.kernels import TiltObjective

    if int(grid) < 1 or int(polish) < 1:
        raise ValueError(f"Expected `grid` and `polish` >= 1, got {grid} and {polish}")
    opts = options or SearchOptions()
    if opts.kind == "paper":  # stage 2 is always a covering; take the global tolerances
        opts = SearchOptions(kind="global", coarse_samples=opts.coarse_samples,
                             admissible=opts.admissible)
    w = weights or Weights()
    t0 = time.perf_counter()
    R_ref_h = rotation_with_z(reference.fe_hand)
    R_ref_t = rotation_with_z(reference.aa_thumb)
    zh = np.asarray(zh, dtype=float) / np.linalg.norm(zh)
    tilt_h = axis_to_tilt(zh, R_ref_h)
    adm = opts.admissible
    f = _FixedFE(TiltObjective(motion, R_ref_h, R_ref_t, w, "recon2", adm), tilt_h)
    coarse = _FixedFE(TiltObjective(motion.subsample(opts.coarse_samples), R_ref_h, R_ref_t, w,
                                    "recon2", adm), tilt_h)
    rng = np.random.default_rng(seed)
    tt = hemisphere_tilts(int(grid), rng)
    costs = coarse.batch(tt)
    pairs = f.full(tt)
    spacing = float(np.sqrt(2 * np.pi / grid))
    order = np.argsort(costs, kind="stable")
    cells = apart((tilt_to_axis(tt, R_ref_t),), order[np.isfinite(costs[order])], 1.5 * spacing,
                  int(polish))
    if not cells:
        raise FitError(motion.source, "no AA axis gave a finite 2-DOF cost (degenerate motion)")
    runs = []
    for i in cells:
        r = polish_tilt(f, tt[i], spacing / 2, tol_x=opts.tol_x, tol_f=opts.tol_f,
                    max_evals=opts.max_evals)
        runs.append(Restart(pairs[i], np.concatenate([tilt_h, r.tilt]), r.cost, r.n_evals,
                            r.converged))
    best = min(runs, key=lambda r: r.cost)
    if not np.isfinite(best.cost) or best.cost >= BAD_COST:
        raise FitError(motion.source, "no AA axis gave a finite 2-DOF cost (degenerate motion)")
    zt = line_of_tilt(best.tilt[2:], R_ref_t)
    costs_run = np.array([r.cost for r in runs])
    good = [r for r in sorted(runs, key=lambda r: r.cost)
            if np.isfinite(r.cost) and not (adm.enabled and r.cost >= INFEASIBLE)]
    optima: tuple[Optimum, ...] = ()
    n_basins = 1
    if good:
        keep = apart((tilt_to_axis(np.array([r.tilt[2:] for r in good]), R_ref_t),),
                     range(len(good)), BASIN_ANGLE)
        optima = tuple(Optimum(good[i].cost, zh,
                               line_of_tilt(good[i].tilt[2:], R_ref_t))
                       for i in keep)
        near = [i for i in keep if good[i].cost <= best.cost + 0.01 * abs(best.cost)]
        n_basins = max(1, len(near))
    return SearchResult(
        zh=zh, zt=zt, cost=float(best.cost), restarts=tuple(runs), n_evals=f.n_evals,
        n_agree=int(np.sum(costs_run <= best.cost + AGREE_TOL)), search="aa", seed=int(seed),
        n_coarse=int(grid), n_basins=n_basins, elapsed_s=time.perf_counter() - t0,
        admissible=adm, feasibility=feasibility_of(motion, zh, zt), optima=optima, literal=None)


@dataclass(frozen=True)
class TwoStage:
    """The two stages of one two-stage search.

    Attributes
    ----------
    stage1 : SearchResult
        The anatomy search (on the joined samples for a hand, on one repetition for its own
        answer); its ``zh`` is the answer's FE axis.
    stage2 : SearchResult
        The AA-axis search with that FE axis fixed (:func:`search_aa_axis`).
    """

    stage1: SearchResult
    stage2: SearchResult

    @property
    def zh(self) -> np.ndarray:
        """FE axis, hand TCS (sign as found)."""
        return self.stage2.zh

    @property
    def zt(self) -> np.ndarray:
        """AA axis, thumb TCS (sign as found)."""
        return self.stage2.zt

    @property
    def elapsed_s(self) -> float:
        return float(self.stage1.elapsed_s + self.stage2.elapsed_s)

    @property
    def n_evals(self) -> int:
        return int(self.stage1.n_evals + self.stage2.n_evals)

    def as_search(self) -> SearchResult:
        """One SearchResult for the pipeline: stage 2's axes and 2-DOF cost, both stages'
        evaluations and time, stage 1's restarts and literal minimum, feasibility at the
        answer."""
        s1, s2 = self.stage1, self.stage2
        return replace(s2, restarts=s1.restarts + s2.restarts, n_evals=self.n_evals,
                       elapsed_s=self.elapsed_s, search=f"{s1.search}+aa",
                       n_coarse=s1.n_coarse + s2.n_coarse, literal=s1.literal,
                       literal_time_s=s1.literal_time_s, seed=s1.seed)


def two_stage(
    motions: Sequence[RelativeMotion],
    *,
    weights: Weights | KernelWeights | None = None,
    reference: AxisReference = DEFAULT,
    options: SearchOptions | None = None,
    seed: int = 0,
    grid: int = AA_GRID,
    polish: int = AA_POLISH,
) -> TwoStage:
    """The two-stage search on the joined samples of ``motions`` (one repetition: on its own).

    Stage 1 is :func:`joint_search` with the anatomy cost (seed ``seed``); stage 2 is
    :func:`search_aa_axis` at its FE axis on the same samples (the covering placed by the seed
    sequence (``seed``, 2)).

    Parameters
    ----------
    motions : sequence of RelativeMotion
    weights, reference, options : as for :func:`~cmcfit.fitting.search.search_axes`
    seed : int
    grid, polish : int
        Stage 2's covering and polishes.

    Returns
    -------
    TwoStage
    """
    motion = concatenate(list(motions))
    s1 = search_axes(motion, method="anatomy", weights=weights, reference=reference,
                     options=options, seed=seed)
    s2 = search_aa_axis(motion, s1.zh, weights=weights, reference=reference, options=options,
                        seed=_stage2_seed(seed), grid=grid, polish=polish)
    return TwoStage(s1, s2)


def _stage2_seed(seed: int) -> int:
    return int(np.random.SeedSequence([int(seed), 2]).generate_state(1)[0])


@dataclass(frozen=True)
class HybridDiagnostics:
    """What checks a two-stage answer.

    Attributes
    ----------
    recon2 : SearchResult
        The 2-DOF reconstruction searched over both axes on the joined samples.
    aa_to_recon2_deg : float
        Angle between the two-stage AA axis and ``recon2``'s AA axis, degrees.
    fe_to_recon2_deg : float
        The same for the FE axes, degrees.
    repetitions : tuple of TwoStage
        Each repetition's own two-stage answer.
    fe_apart_deg, aa_apart_deg : float
        Angles between the repetitions' own FE axes and AA axes, degrees (NaN with one
        repetition).
    elapsed_s : float
        Time of the diagnostics, seconds.
    """

    recon2: SearchResult
    aa_to_recon2_deg: float
    fe_to_recon2_deg: float
    repetitions: tuple[TwoStage, ...]
    fe_apart_deg: float
    aa_apart_deg: float
    elapsed_s: float = 0.0


#: Distinct optima of the joint stage 1 a repetition's warm stage 1 is polished from.
WARM_STARTS = 3
#: Nelder–Mead tolerances (tilt radians, cost) of the warm diagnostics: they are read against
#: thresholds of 15° and more, so the answer's own tolerances are not needed.
WARM_TOL = (1e-4, 1e-6)
#: Covering and polishes of a repetition's own stage 2 in the warm diagnostics.
WARM_AA_GRID = 100
WARM_AA_POLISH = 2


def _warm(motion: RelativeMotion, starts: Sequence[tuple[np.ndarray, np.ndarray]], method: str,
          weights: Weights | KernelWeights, reference: AxisReference,
          options: SearchOptions) -> SearchResult:
    """Polish each start (zh, zt) on ``motion`` with the method's objective over the admissible
    set; the best as a SearchResult (``search="warm"``)."""
    from cmcfit.fitting.kernels import TiltObjective

    t0 = time.perf_counter()
    R_h = rotation_with_z(reference.fe_hand)
    R_t = rotation_with_z(reference.aa_thumb)
    f = TiltObjective(motion, R_h, R_t, weights, method, options.admissible)
    runs = []
    for zh, zt in starts:
        x0 = np.concatenate([axis_to_tilt(zh, R_h), axis_to_tilt(zt, R_t)])
        runs.append(polish_tilt(f, x0, WARM_STEP, tol_x=options.tol_x or 1e-6,
                            tol_f=options.tol_f or 1e-9, max_evals=options.max_evals or 2000))
    best = min(runs, key=lambda r: r.cost)
    zh = line_of_tilt(best.tilt[:2], R_h)
    zt = line_of_tilt(best.tilt[2:], R_t)
    return SearchResult(zh=zh, zt=zt, cost=float(best.cost), restarts=tuple(runs),
                        n_evals=int(f.n_evals), n_agree=1, search="warm", seed=-1,
                        elapsed_s=time.perf_counter() - t0, admissible=options.admissible,
                        feasibility=feasibility_of(motion, zh, zt))


def two_dof_polish(motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray, *,
                   weights: Weights | KernelWeights | None = None,
                   reference: AxisReference = DEFAULT,
                   options: SearchOptions | None = None) -> SearchResult:
    """The 2-DOF reconstruction over both axes polished from ``(zh, zt)`` on ``motion``, with
    the tolerances ``WARM_TOL``: the second criterion a fit's answer is held against (a
    ``hybrid`` fit's check, and every search method's calibrated cone, docs/validation.md)."""
    opts = replace(options or SearchOptions(), tol_x=WARM_TOL[0], tol_f=WARM_TOL[1])
    return _warm(motion, [(np.asarray(zh, float), np.asarray(zt, float))], "recon2",
                 weights or Weights(), reference, opts)


def hybrid_diagnostics(
    motions: Sequence[RelativeMotion],
    answer: TwoStage,
    *,
    weights: Weights | KernelWeights | None = None,
    reference: AxisReference = DEFAULT,
    options: SearchOptions | None = None,
    seeds: Sequence[int] = (),
    recon2_seed: int = 0,
    grid: int = AA_GRID,
    polish: int = AA_POLISH,
    repetition_stage1: Sequence[SearchResult] = (),
    mode: str = "search",
) -> HybridDiagnostics:
    """The diagnostics of a two-stage answer (see :class:`HybridDiagnostics`).

    Parameters
    ----------
    motions : sequence of RelativeMotion
        The repetitions the answer was found on.
    answer : TwoStage
    seeds : sequence of int
        Seed of each repetition's own two-stage search (default: 0, 1, ...).
    recon2_seed : int
        Seed of the 2-DOF search over both axes.
    repetition_stage1 : sequence of SearchResult, optional
        Each repetition's anatomy search if already run (e.g. by a cross-validated anatomy fit
        with the same seeds): reused as its stage 1.
    mode : {"search", "warm"}
        ``search``: the 2-DOF reconstruction is the full ``recon2`` search over both axes on
        the joined samples, and each repetition's stage 1 the full anatomy search on it.
        ``warm`` (cheaper, what a ``hybrid`` fit runs): the 2-DOF reconstruction over both axes
        is polished from the two-stage answer; each repetition's stage 1 is polished from the
        joint stage 1's ``WARM_STARTS`` best distinct optima, and its stage 2 covers the AA
        hemisphere with ``WARM_AA_GRID`` directions and ``WARM_AA_POLISH`` polishes; all with
        the tolerances ``WARM_TOL``.
    (others as for :func:`two_stage`)
    """
    if mode not in ("search", "warm"):
        raise ValueError(f"Expected `mode` 'search' or 'warm', got {mode!r}")
    t0 = time.perf_counter()
    w = weights or Weights()
    opts = options or SearchOptions()
    motions = list(motions)
    seeds = list(seeds) or list(range(len(motions)))
    joined = concatenate(motions)
    s1 = answer.stage1
    if mode == "search":
        r2 = search_axes(joined, method="recon2", weights=w, reference=reference, options=opts,
                         seed=recon2_seed)
    else:
        grid, polish = min(grid, WARM_AA_GRID), min(polish, WARM_AA_POLISH)
        r2 = two_dof_polish(joined, answer.zh, answer.zt, weights=w, reference=reference,
                            options=opts)
        opts = replace(opts, tol_x=WARM_TOL[0], tol_f=WARM_TOL[1])
    starts = [(o.zh, o.zt) for o in s1.optima[:WARM_STARTS]] or [(s1.zh, s1.zt)]
    reps = []
    for i, (m, s) in enumerate(zip(motions, seeds)):
        if i < len(repetition_stage1):
            r1 = repetition_stage1[i]
        elif mode == "search":
            r1 = search_axes(m, method="anatomy", weights=w, reference=reference, options=opts,
                             seed=s)
        else:
            r1 = _warm(m, starts, "anatomy", w, reference, opts)
        r2_own = search_aa_axis(m, r1.zh, weights=w, reference=reference, options=opts,
                                seed=_stage2_seed(s), grid=grid, polish=polish)
        reps.append(TwoStage(r1, r2_own))
    nan = float("nan")
    fe_apart = float(line_angle_deg(reps[0].zh, reps[1].zh)) if len(reps) == 2 else nan
    aa_apart = float(line_angle_deg(reps[0].zt, reps[1].zt)) if len(reps) == 2 else nan
    return HybridDiagnostics(
        recon2=r2, aa_to_recon2_deg=float(line_angle_deg(answer.zt, r2.zt)),
        fe_to_recon2_deg=float(line_angle_deg(answer.zh, r2.zh)), repetitions=tuple(reps),
        fe_apart_deg=fe_apart, aa_apart_deg=aa_apart, elapsed_s=time.perf_counter() - t0)


def joint_starts(joint, starts: tuple) -> tuple:
    """Warm starts for refitting a joint fit (:class:`cmcfit.results.JointFit`): per repetition,
    the joint answer's stage-1 axes (a two-stage fit: the anatomy optimum its FE axis came from)
    or its axes first, then ``starts`` (that repetition's own (zh, zt) pairs)."""
    if joint.stage1_fe_axis is not None and joint.stage1_aa_axis is not None:
        own = (np.asarray(joint.stage1_fe_axis), np.asarray(joint.stage1_aa_axis))
    else:
        own = (np.asarray(joint.search.fe_axis), np.asarray(joint.search.aa_axis))
    return tuple((own, *st) for st in starts)
