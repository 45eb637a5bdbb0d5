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
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cmcfit.fitting.costs import Admissible, Evaluation, evaluate
from cmcfit.fitting.hybrid import HybridDiagnostics, TwoStage
from cmcfit.fitting.methods import cost_of, warm_polish
from cmcfit.fitting.motion import RelativeMotion, concatenate
from cmcfit.fitting.search import SearchOptions, SearchResult, feasibility_of, into_hemisphere
from cmcfit.fitting.spec import FitSpec, hand_seed
from cmcfit.names import DEFAULT_METHOD, Method, Repetitions
from cmcfit.options import KernelWeights, Weights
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
    weights: Weights | KernelWeights | None = None,
    *,
    arc: bool = True,
) -> Evaluation:
    """Evaluate axes after signing them into the reference hemispheres (docs/conventions.md);
    ``zh`` (3,) in the hand TCS, ``zt`` (3,) in the thumb TCS; ``arc`` as in
    :func:`cmcfit.fitting.costs.evaluate`."""
    zh = into_hemisphere(zh, reference.fe_hand)
    zt = into_hemisphere(zt, reference.aa_thumb)
    return evaluate(motion, zh, zt, weights, arc=arc)


def repetition_seeds(seed: int, n: int) -> list[int]:
    """Seeds of the searches of repetitions 0..n-1: the seed sequence (seed, i), one word each."""
    return [int(np.random.SeedSequence([seed, i]).generate_state(1)[0]) for i in range(n)]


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
        answer), empty when :func:`refit` was asked for the joint answer alone.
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


def refit(
    motions: Sequence[RelativeMotion],
    start: Start,
    spec: FitSpec | None = None,
    *,
    method: Method = DEFAULT_METHOD,
    weights: Weights | None = None,
    reference: AxisReference = DEFAULT,
    options: SearchOptions | None = None,
    repetitions: Repetitions | str | None = None,
    answers: bool = True,
) -> Refit:
    """Fit or refit the repetitions of one hand and evaluate the final axes on all of them.

    Parameters
    ----------
    motions : sequence of RelativeMotion
        One or two prepared repetitions of the same hand (mirrored already for a left hand).
    start : Start
        Seeds of the full search, warm starts, or given axes (one entry per repetition).
    spec : FitSpec, optional
        The fit's settings: its method (:mod:`cmcfit.fitting.methods`; ``constant``:
        ``start.axes``, with the anatomy cost cross-validated; ``hybrid``: the two-stage
        estimator, docs/hybrid.md), weights, reference (hemisphere centres of the search and of
        the signs of the evaluated axes), search options and admissible set, and how the
        repetitions are combined: ``cross-validate`` (each repetition fitted alone, then
        two-fold cross-validation) or ``joint`` (one search over the joined samples, seeded
        with repetition 0's seed or polished from every repetition's warm starts; each
        repetition's own fit polished from the joint search's best distinct optima and kept as
        a diagnostic).
    method, weights, reference, options, repetitions : optional
        Without ``spec``: its arguments (:meth:`FitSpec.build`; ``method`` default
        :data:`cmcfit.names.DEFAULT_METHOD`, ``hybrid``).
    answers : bool
        False: from warm starts with ``joint``, the joint answer alone (each repetition's own
        answer is a diagnostic the joint answer does not depend on; ``Refit.answers`` is then
        empty, ``cv`` 0 × 0): for a caller that reads only the evaluation, the bootstrap's
        replicates. Ignored otherwise.

    Returns
    -------
    Refit

    Raises
    ------
    ValueError
        If ``start`` does not fit the method or the number of repetitions, or the arguments
        make no spec (:meth:`FitSpec.build`).
    FitError
        If a search finds no finite cost.
    """
    if spec is None:
        spec = FitSpec.build(method=method, weights=weights, options=options,
                             repetitions=repetitions, reference=reference)
    n = len(motions)
    if not 1 <= n <= 2:
        raise ValueError(f"Expected one or two repetitions, got {n}")
    how = spec.method
    opts = spec.options
    arc = opts.admissible.enabled
    everything = concatenate(list(motions))
    if start.axes is not None or not how.searches:
        if start.axes is None:
            raise ValueError("Expected given axes with the constant method, and only with it")
        seeds = list(start.seeds) if start.seeds is not None else [-1] * n
        found = how.from_axes(motions, start.axes, seeds, spec)
    elif start.seeds is not None:
        if len(start.seeds) != n:
            raise ValueError(f"Expected {n} seeds, got {len(start.seeds)}")
        found = how.from_seeds(motions, everything, start.seeds, spec)
        if spec.repetitions != "joint":
            for i, (m, a) in enumerate(zip(motions, found.answers)):
                log.info("%s: repetition %d cost %.6g (%d of %d restarts agree)", m.source,
                         i + 1, a.cost, a.n_agree, len(a.restarts))
    else:
        assert start.warm is not None
        if len(start.warm) != n:
            raise ValueError(f"Expected warm starts for {n} repetitions, got {len(start.warm)}")
        found = how.from_warm(motions, everything, start.warm, spec, answers=answers)
    own = found.answers
    if own:
        cv = np.array([[cost_of(how.objective, motions[j], s.zh, s.zt, spec.kernel_weights,
                                arc) for j in range(n)] for s in own])
        bad = [_inadmissible(s, m, opts.admissible) for s, m in zip(own, motions)] \
            if n == 2 else [False]
        choice = choose_repetition(cv, bad)
    else:  # the joint answer alone (answers=False)
        cv, choice = np.zeros((0, 0)), 0
    final = found.joint if found.joint is not None else own[choice]
    ev = signed_evaluation(everything, final.zh, final.zt, spec.reference_axes,
                           spec.kernel_weights, arc=arc)
    return Refit(answers=tuple(own), cv=cv, choice=choice, objective=how.objective,
                 repetitions=spec.repetitions, motion=everything, evaluation=ev,
                 joint=found.joint, stages=found.stages, checks=found.checks)
