"""The one pipeline of a hand's fit: search (or polish) each repetition, choose one answer by
two-fold cross-validation, evaluate the chosen axes on all repetitions together
(docs/method.md, "Two repetitions").

:func:`refit` is what :func:`cmcfit.fitting.fit.fit_hand`, the bootstrap
(:mod:`cmcfit.uncertainty`) and the sensitivity (:mod:`cmcfit.sensitivity`) all run, so a
replicate or a draw chooses between repetitions exactly as the fit does. How each repetition
starts is one of three :class:`Start` kinds: the full search from seeds, a polish from known
optima (warm starts), or given axes (the ``constant`` method). How the repetitions are combined
is ``repetitions``: ``"cross-validate"`` (each repetition fitted alone and the answer chosen by
two-fold cross-validation, the published procedure and the default of the published methods) or
``"joint"`` (one search over the joined samples, each repetition's own fit kept as a diagnostic;
the default of ``hybrid``, the two-stage estimator of :mod:`cmcfit.fitting.hybrid`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from cmcfit.fitting.costs import Admissible, Evaluation, evaluate
from cmcfit.fitting.hybrid import (
    HybridDiagnostics,
    TwoStage,
    hybrid_diagnostics,
    search_aa_axis,
    two_stage,
)
from cmcfit.fitting.kernels import TiltObjective, costs_of
from cmcfit.fitting.motion import RelativeMotion, concatenate
from cmcfit.fitting.search import (
    WARM_STEP,
    RobustTiltObjective,
    SearchOptions,
    SearchResult,
    axis_to_tilt,
    feasibility_of,
    into_hemisphere,
    line_of_tilt,
    polish_tilt,
    search_axes,
)
from cmcfit.joint import rotation_with_z
from cmcfit.names import REPETITIONS, Method, Repetitions, default_repetitions
from cmcfit.options import Weights
from cmcfit.presets import DEFAULT, AxisReference

__all__ = [
    "Refit",
    "Start",
    "choose_repetition",
    "cost_of",
    "hand_seed",
    "refit",
    "repetition_seeds",
    "signed_evaluation",
    "warm_polish",
]

log = logging.getLogger(__name__)




def signed_evaluation(
    motion: RelativeMotion,
    zh: np.ndarray,
    zt: np.ndarray,
    reference: AxisReference = DEFAULT,
    weights: Weights | None = None,
    *,
    arc: bool = True,
) -> Evaluation:
    """Evaluate axes after signing them into the reference hemispheres (docs/conventions.md);
    ``zh`` (3,) in the hand TCS, ``zt`` (3,) in the thumb TCS; ``arc`` as in
    :func:`cmcfit.fitting.costs.evaluate`."""
    zh = into_hemisphere(zh, reference.fe_hand)
    zt = into_hemisphere(zt, reference.aa_thumb)
    return evaluate(motion, zh, zt, weights, arc=arc)


def hand_seed(seed: int | np.random.Generator) -> int:
    """The integer seed of a fit: ``seed`` itself, or one draw from a Generator.

    A :class:`numpy.random.Generator` gives ``int(seed.integers(2**63))`` (one draw, so the
    Generator advances and the same Generator state gives the same fit).
    """
    if isinstance(seed, np.random.Generator):
        return int(seed.integers(2**63))
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"Expected `seed` an int or a numpy Generator, got {type(seed).__name__}")
    return int(seed)


def repetition_seeds(seed: int, n: int) -> list[int]:
    """Seeds of the searches of repetitions 0..n-1: the seed sequence (seed, i), one word each."""
    return [int(np.random.SeedSequence([seed, i]).generate_state(1)[0]) for i in range(n)]


def cost_of(method: str, motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray, w: Weights,
            arc: bool = True) -> float:
    """A method's cost of the axes ``zh`` (hand TCS) and ``zt`` (thumb TCS) on ``motion``, by the
    kernel: the search's own numbers, and single-threaded, so the same bits in any process (a
    threaded BLAS under the dense reference would not guarantee that). ``anatomy-robust``: its
    kernel (:func:`cmcfit.fitting.kernels.robust_cost_terms`; trimmed arcs whatever ``arc``
    says), equal to the numpy reference to 1e-9."""
    return float(costs_of(motion, np.concatenate([zh, zt])[None], w, method, arc=arc)[0])


def warm_polish(
    motion: RelativeMotion,
    starts: Sequence[tuple[np.ndarray, np.ndarray]],
    method: str,
    weights: Weights,
    reference: AxisReference,
    options: SearchOptions,
) -> SearchResult:
    """Polish each start (zh in the hand TCS, zt in the thumb TCS) on ``motion`` with the
    search's objective over ``options.admissible``; the best polish as a search result
    (``search="warm"``, ``restarts`` the polishes, ``feasibility`` of its axes on ``motion``)."""
    R_h = rotation_with_z(reference.fe_hand)
    R_t = rotation_with_z(reference.aa_thumb)
    f: TiltObjective | RobustTiltObjective
    if method == "anatomy-robust":
        f = RobustTiltObjective(motion, R_h, R_t, weights, options.admissible)
    else:
        f = TiltObjective(motion, R_h, R_t, weights, method, options.admissible)
    runs = []
    best = None
    for zh, zt in starts:
        zh = into_hemisphere(zh, reference.fe_hand)
        zt = into_hemisphere(zt, reference.aa_thumb)
        x0 = np.concatenate([axis_to_tilt(zh, R_h), axis_to_tilt(zt, R_t)])
        r = polish_tilt(f, x0, WARM_STEP, tol_x=options.tol_x, tol_f=options.tol_f,
                        max_evals=options.max_evals)
        runs.append(r)
        if best is None or r.cost < best.cost:
            best = r
    if best is None:
        raise ValueError("Expected at least one warm start per repetition, got none")
    zh_best = line_of_tilt(best.tilt[:2], R_h)
    zt_best = line_of_tilt(best.tilt[2:], R_t)
    return SearchResult(zh=zh_best, zt=zt_best, cost=float(best.cost), restarts=tuple(runs),
                        n_evals=int(f.n_evals), n_agree=1, search="warm", seed=-1,
                        admissible=options.admissible)


def _constant(motion: RelativeMotion, axes: AxisReference, w: Weights, seed: int,
              arc: bool) -> SearchResult:
    """The ``constant`` method's "search": the given axes, with their anatomy cost."""
    t0 = time.perf_counter()
    cost = cost_of("anatomy", motion, axes.fe_hand, axes.aa_thumb, w, arc)
    return SearchResult(zh=axes.fe_hand, zt=axes.aa_thumb, cost=cost, restarts=(), n_evals=1,
                        n_agree=1, search="none", seed=seed, elapsed_s=time.perf_counter() - t0)


def _inadmissible(answer: SearchResult, motion: RelativeMotion, adm: Admissible) -> bool:
    """Whether a repetition's answer lies outside the admissible set on its own data (a search
    that found no admissible axes). The constant method's given axes are never refused."""
    if not adm.enabled or answer.search == "none":
        return False
    f = answer.feasibility if answer.feasibility is not None else feasibility_of(
        motion, answer.zh, answer.zt)
    return not f.admissible(adm)


def choose_repetition(cv: np.ndarray, inadmissible: Sequence[bool]) -> int:
    """The repetition whose answer is kept: the lowest cross-validation cost ``cv[i, 1 - i]``
    (answer i on the other repetition's data), except that over the admissible set an
    inadmissible answer is never chosen over an admissible one. One repetition: 0."""
    n = len(inadmissible)
    if n == 1:
        return 0
    return min(range(n), key=lambda i: (bool(inadmissible[i]), cv[i, 1 - i]))


@dataclass(frozen=True)
class Start:
    """How each repetition's answer is found: ``seeds`` (the full search), ``warm`` (a polish
    from known optima) or ``axes`` (given axes; ``seeds`` may come with them, recorded only).

    Attributes
    ----------
    seeds : tuple of int, optional
        The full search of each repetition with its seed (:func:`repetition_seeds`).
    warm : tuple, optional
        Per repetition, the (zh, zt) pairs a polish starts from (:func:`warm_polish`; zh in
        the hand TCS, zt in the thumb TCS).
    axes : AxisReference, optional
        Given axes, no search (the ``constant`` method).
    """

    seeds: tuple[int, ...] | None = None
    warm: tuple[tuple[tuple[np.ndarray, np.ndarray], ...], ...] | None = None
    axes: AxisReference | None = None

    def __post_init__(self) -> None:
        kinds = (self.warm is not None) + (self.axes is not None)
        if kinds > 1 or (kinds == 0 and self.seeds is None) or (
                self.warm is not None and self.seeds is not None):
            raise ValueError("Expected one of `seeds`, `warm` or `axes` (with or without "
                             "`seeds`) in a Start")

    @classmethod
    def from_fit(cls, repetitions: Sequence) -> Start:
        """Warm starts from a fit's repetitions (:class:`~cmcfit.results.RepetitionFit`): each
        one's distinct search optima, its answer first, or its own axes when it kept none."""
        return cls(warm=tuple(
            tuple((o.zh, o.zt) for o in rep.optima)
            or ((np.asarray(rep.fe_axis), np.asarray(rep.aa_axis)),) for rep in repetitions))

    @classmethod
    def from_seed(cls, seed: int, n: int) -> Start:
        """The full search, repetition i with the seed sequence (seed, i)."""
        return cls(seeds=tuple(repetition_seeds(seed, n)))


@dataclass(frozen=True)
class Refit:
    """What :func:`refit` found.

    Attributes
    ----------
    answers : tuple of SearchResult
        Each repetition's own answer (its axes in the hand / thumb TCS, cost, search facts); with
        ``repetitions="joint"`` a diagnostic (for ``hybrid``: each repetition's own two-stage
        answer).
    cv : ndarray, shape (n, n)
        ``cv[i, j]``: the objective of answer i on repetition j.
    choice : int
        The answer kept (:func:`choose_repetition`); with ``joint`` the answer that
        cross-validates better, recorded only (the model is the joint answer's).
    objective : str
        The cost minimised and cross-validated (``anatomy`` for the constant method, ``recon2``
        for ``hybrid``, whose last stage minimises the 2-DOF reconstruction RMS).
    repetitions : {"cross-validate", "joint"}
        How the repetitions were combined.
    motion : RelativeMotion
        All repetitions together.
    evaluation : Evaluation
        The final axes, signed into the reference hemispheres, evaluated on ``motion``.
    joint : SearchResult or None
        With ``joint``: the search over the joined samples, the answer (for ``hybrid``: both
        stages as one, :meth:`cmcfit.fitting.hybrid.TwoStage.as_search`).
    stages : TwoStage or None
        ``hybrid``: the two stages of the answer.
    checks : HybridDiagnostics or None
        ``hybrid`` from seeds: the diagnostics of the answer (warm mode).
    """

    answers: tuple[SearchResult, ...]
    cv: np.ndarray
    choice: int
    objective: str
    repetitions: str
    motion: RelativeMotion
    evaluation: Evaluation
    joint: SearchResult | None = None
    stages: TwoStage | None = None
    checks: HybridDiagnostics | None = None


def _warm_joint(everything: RelativeMotion, start: Start, method: str, w: Weights,
                reference: AxisReference, opts: SearchOptions) -> SearchResult:
    """A warm refit over the joined samples: polished from every repetition's warm starts."""
    assert start.warm is not None
    starts = [st for rep in start.warm for st in rep]
    return warm_polish(everything, starts, method, w, reference, opts)


def refit(
    motions: Sequence[RelativeMotion],
    start: Start,
    *,
    method: Method = "anatomy",
    weights: Weights | None = None,
    reference: AxisReference = DEFAULT,
    options: SearchOptions | None = None,
    repetitions: Repetitions | str | None = None,
) -> Refit:
    """Fit or refit the repetitions of one hand and evaluate the final axes on all of them.

    Parameters
    ----------
    motions : sequence of RelativeMotion
        One or two prepared repetitions of the same hand (mirrored already for a left hand).
    start : Start
        Seeds of the full search, warm starts, or given axes (one entry per repetition).
    method : {"anatomy", "constant", "recon3", "recon2", "anatomy-robust", "hybrid"}
        The objective (``constant``: ``start.axes``, with the anatomy cost cross-validated;
        ``hybrid``: the two-stage estimator, docs/hybrid.md).
    weights : Weights, optional
    reference : AxisReference
        Hemisphere centres of the search and of the signs of the evaluated axes.
    options : SearchOptions, optional
        The search and its admissible set (default ``SearchOptions()``).
    repetitions : {"cross-validate", "joint"}, optional
        ``cross-validate``: each repetition fitted alone, then two-fold cross-validation.
        ``joint``: one search over the joined samples (seeded with repetition 0's seed, or
        polished from every repetition's warm starts); each repetition's own fit is polished
        from the joint search's best distinct optima and kept as a diagnostic. Default:
        :func:`cmcfit.names.default_repetitions` (``joint`` for ``hybrid`` only). ``"each"``
        is read as ``cross-validate``.

    Returns
    -------
    Refit

    Raises
    ------
    ValueError
        If ``start`` does not fit the method or the number of repetitions, or ``repetitions``
        is unknown or ``joint`` for the constant method.
    FitError
        If a search finds no finite cost.
    """
    mode = default_repetitions(method) if repetitions is None else (
        "cross-validate" if repetitions == "each" else repetitions)
    if mode not in REPETITIONS:
        raise ValueError(f"Expected `repetitions` in {REPETITIONS}, got {repetitions!r}")
    n = len(motions)
    if not 1 <= n <= 2:
        raise ValueError(f"Expected one or two repetitions, got {n}")
    w = weights or Weights()
    opts = options or SearchOptions()
    arc = opts.admissible.enabled
    objective = {"constant": "anatomy", "hybrid": "recon2"}.get(method, method)
    search_objective = "anatomy" if method == "hybrid" else method
    answers: list[SearchResult] = []
    everything = concatenate(list(motions))
    joint: SearchResult | None = None
    stages: TwoStage | None = None
    checks: HybridDiagnostics | None = None
    if method == "constant" or start.axes is not None:
        if start.axes is None or method != "constant":
            raise ValueError("Expected given axes with the constant method, and only with it")
        if mode == "joint":
            raise ValueError("Expected `repetitions` 'cross-validate' with the constant method "
                             "(it does not search), got 'joint'")
        seeds = list(start.seeds) if start.seeds is not None else [-1] * n
        answers = [_constant(m, start.axes, w, s, arc) for m, s in zip(motions, seeds)]
    elif start.seeds is not None:
        if len(start.seeds) != n:
            raise ValueError(f"Expected {n} seeds, got {len(start.seeds)}")
        if mode == "joint":
            if method == "hybrid":
                stages = two_stage(list(motions), weights=w, reference=reference, options=opts,
                                   seed=start.seeds[0])
                checks = hybrid_diagnostics(list(motions), stages, weights=w,
                                            reference=reference, options=opts,
                                            seeds=start.seeds, mode="warm")
                joint = stages.as_search()
                answers = [r.as_search() for r in checks.repetitions]
            else:
                joint = search_axes(everything, method=method, weights=w, reference=reference,
                                    options=opts, seed=start.seeds[0])
                warm = [(o.zh, o.zt) for o in joint.optima[:3]] or [(joint.zh, joint.zt)]
                for m, s in zip(motions, start.seeds):
                    a = warm_polish(m, warm, method, w, reference, opts)
                    answers.append(replace(a, seed=int(s),
                                           feasibility=feasibility_of(m, a.zh, a.zt)))
        else:
            for m, s in zip(motions, start.seeds):
                if method == "hybrid":
                    answers.append(two_stage([m], weights=w, reference=reference, options=opts,
                                             seed=s).as_search())
                else:
                    answers.append(search_axes(m, method=method, weights=w,
                                               reference=reference, options=opts, seed=s))
                log.info("%s: repetition %d cost %.6g (%d of %d restarts agree)", m.source,
                         len(answers), answers[-1].cost, answers[-1].n_agree,
                         len(answers[-1].restarts))
    else:
        assert start.warm is not None
        if len(start.warm) != n:
            raise ValueError(f"Expected warm starts for {n} repetitions, got {len(start.warm)}")
        answers = [warm_polish(m, st, search_objective, w, reference, opts)
                   for m, st in zip(motions, start.warm)]
        if method == "hybrid":
            answers = [replace(search_aa_axis(m, a.zh, weights=w, reference=reference,
                                              options=opts), seed=-1)
                       for m, a in zip(motions, answers)]
        if mode == "joint":
            s1 = _warm_joint(everything, start, search_objective, w, reference, opts)
            if method == "hybrid":
                stages = TwoStage(s1, search_aa_axis(everything, s1.zh, weights=w,
                                                     reference=reference, options=opts))
                joint = stages.as_search()
            else:
                joint = s1
    cv = np.array([[cost_of(objective, motions[j], s.zh, s.zt, w, arc) for j in range(n)]
                   for s in answers])
    bad = [_inadmissible(s, m, opts.admissible) for s, m in zip(answers, motions)] \
        if n == 2 else [False]
    choice = choose_repetition(cv, bad)
    final = joint if joint is not None else answers[choice]
    ev = signed_evaluation(everything, final.zh, final.zt, reference, w, arc=arc)
    return Refit(answers=tuple(answers), cv=cv, choice=choice, objective=objective,
                 repetitions=mode, motion=everything, evaluation=ev, joint=joint,
                 stages=stages, checks=checks)
