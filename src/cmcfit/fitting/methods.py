"""How the axes of a hand are found: one strategy object per method, in one registry.

Each method (:data:`cmcfit.names.METHODS`) is one :class:`FitMethod`: the objective it
minimises and cross-validates, the search it runs on one repetition or on the joined samples
(from seeds or warm starts), how it combines the repetitions by default, and what its verdict
checks. :func:`cmcfit.fitting.refit.refit` and the layers above ask the method, never its
name; adding a method is one class and one line of :data:`REGISTRY`.

The methods are those of Chang & Pollard (2008, §II-E and §III) and two of cmcfit's own
(docs/method.md, docs/robust.md, docs/hybrid.md).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from cmcfit.fitting.hybrid import (
    WARM_AA_GRID,
    WARM_AA_POLISH,
    WARM_TOL,
    HybridDiagnostics,
    TwoStage,
    hybrid_diagnostics,
    search_aa_axis,
    two_stage,
)
from cmcfit.fitting.kernels import TiltObjective, costs_of
from cmcfit.fitting.motion import RelativeMotion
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
from cmcfit.names import METHODS, Method, Objective, Repetitions
from cmcfit.presets import AxisReference

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.options import Admissible, KernelWeights, Weights

__all__ = [
    "REGISTRY",
    "WARM_STEP",
    "FitMethod",
    "Found",
    "cost_of",
    "method_of",
    "warm_polish",
]

class FitSpec(Protocol):
    """What a method reads of a fit's spec (:class:`cmcfit.fitting.spec.FitSpec`, which
    imports this module)."""

    @property
    def kernel_weights(self) -> KernelWeights: ...

    @property
    def reference_axes(self) -> AxisReference: ...

    @property
    def options(self) -> SearchOptions: ...

    @property
    def repetitions(self) -> str: ...


def cost_of(objective: str, motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray,
            w: Weights | KernelWeights, arc: bool = True) -> float:
    """An objective's cost of the axes ``zh`` (hand TCS) and ``zt`` (thumb TCS) on ``motion``,
    by the kernel: the search's own numbers, and single-threaded, so the same bits in any
    process (a threaded BLAS under the dense reference would not guarantee that).
    ``anatomy-robust``: its kernel (:func:`cmcfit.fitting.kernels.robust_cost_terms`; trimmed
    arcs whatever ``arc`` says), equal to the numpy reference to 1e-9."""
    return float(costs_of(motion, np.concatenate([zh, zt])[None], w, objective, arc=arc)[0])


def warm_polish(
    motion: RelativeMotion,
    starts: Sequence[tuple[np.ndarray, np.ndarray]],
    method: str,
    weights: Weights | KernelWeights,
    reference: AxisReference,
    options: SearchOptions,
) -> SearchResult:
    """Polish each start (zh in the hand TCS, zt in the thumb TCS) on ``motion`` with the
    objective ``method`` (a name of :data:`cmcfit.names.OBJECTIVES`) over
    ``options.admissible``; the best polish as a search result (``search="warm"``,
    ``restarts`` the polishes, ``feasibility`` of its axes on ``motion``)."""
    R_h = rotation_with_z(reference.fe_hand)
    R_t = rotation_with_z(reference.aa_thumb)
    f = method_of(method).tilt_objective(motion, R_h, R_t, weights, options.admissible)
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


@dataclass(frozen=True)
class Found:
    """What a method's search gave :func:`~cmcfit.fitting.refit.refit`: each repetition's
    answer and, when the repetitions were joined, the joint answer (for ``hybrid`` also its two
    stages and, from seeds, its diagnostics)."""

    answers: tuple[SearchResult, ...]
    joint: SearchResult | None = None
    stages: TwoStage | None = None
    checks: HybridDiagnostics | None = None


class FitMethod:
    """A method of finding the axes (the base: a search that minimises its own objective).

    Attributes
    ----------
    name : str
        Its name in :data:`cmcfit.names.METHODS` (CLI, manifests, model files).
    objective : str
        The cost cross-validated between the repetitions and reported as the fit's objective.
    search_objective : str
        The cost its (first) search minimises, and that a warm start polishes.
    repetitions : {"cross-validate", "joint"}
        How it combines the repetitions by default.
    searches : bool
        Whether it searches the axes (``constant`` does not: given axes, ``search: none``).
    checks_search : bool
        Whether the verdict's codes about a search apply (docs/verdict.md).
    checks_prior : bool
        Whether the verdict checks that d is not just the anatomy cost's prior µd (the methods
        whose minimised cost holds the d term).
    """

    name: str = ""
    objective: str = ""
    search_objective: str = ""
    repetitions: Repetitions = "cross-validate"
    searches: bool = True
    checks_search: bool = True
    checks_prior: bool = False

    def __repr__(self) -> str:
        return f"<method {self.name}>"

    def __reduce__(self) -> tuple:
        return (method_of, (self.name,))

    # ---- what the search minimises

    def tilt_objective(self, motion: RelativeMotion, R_h: np.ndarray, R_t: np.ndarray,
                       weights: Any, admissible: Admissible) -> Any:
        """The compiled objective of the tilts (x, y) of both axes about ``R_h`` / ``R_t``."""
        return TiltObjective(motion, R_h, R_t, weights, self.search_objective, admissible)

    def search_options(self, options: SearchOptions) -> SearchOptions:
        """The search that runs for this method from the options asked for (a model file read
        back records ``none`` only for a method that does not search)."""
        return options if options.kind != "none" else SearchOptions(
            admissible=options.admissible)

    # ---- the repetitions' answers

    def search_one(self, motion: RelativeMotion, seed: int, spec: FitSpec) -> SearchResult:
        """The full search of one data set from ``seed``."""
        return search_axes(motion, method=self.search_objective,  # type: ignore[arg-type]
                           weights=spec.kernel_weights, reference=spec.reference_axes,
                           options=spec.options, seed=seed)

    def polish(self, motion: RelativeMotion, starts: Sequence, spec: FitSpec) -> SearchResult:
        """A polish of ``starts`` on ``motion`` (warm start)."""
        return warm_polish(motion, starts, self.search_objective, spec.kernel_weights,
                           spec.reference_axes, spec.options)

    def from_seeds(self, motions: Sequence[RelativeMotion], everything: RelativeMotion,
                   seeds: Sequence[int], spec: FitSpec) -> Found:
        """Each repetition's answer by the full search (``cross-validate``), or one search
        over the joined samples ``everything`` with each repetition's own polish from its best
        distinct optima (``joint``)."""
        if spec.repetitions != "joint":
            return Found(tuple(self.search_one(m, s, spec) for m, s in zip(motions, seeds)))
        joint = self.search_one(everything, seeds[0], spec)
        warm = [(o.zh, o.zt) for o in joint.optima[:3]] or [(joint.zh, joint.zt)]
        answers = []
        for m, s in zip(motions, seeds):
            a = self.polish(m, warm, spec)
            answers.append(replace(a, seed=int(s), feasibility=feasibility_of(m, a.zh, a.zt)))
        return Found(tuple(answers), joint=joint)

    def from_warm(self, motions: Sequence[RelativeMotion], everything: RelativeMotion,
                  warm: Sequence, spec: FitSpec, *, answers: bool = True) -> Found:
        """Each repetition polished from its warm starts; with ``joint``, the joined samples
        polished from every repetition's starts too (and, with ``answers=False``, only they:
        the joint answer does not depend on the repetitions' own)."""
        joint = spec.repetitions == "joint"
        own = tuple(self.polish(m, st, spec) for m, st in zip(motions, warm)) \
            if answers or not joint else ()
        if not joint:
            return Found(own)
        return Found(own, joint=self.polish(everything, [s for rep in warm for s in rep], spec))

    def from_axes(self, motions: Sequence[RelativeMotion], axes: AxisReference,
                  seeds: Sequence[int], spec: FitSpec) -> Found:
        """Given axes, no search: only for a method that does not search."""
        raise ValueError("Expected given axes with the constant method, and only with it")


class Search(FitMethod):
    """Minimise one cost by the search: ``anatomy`` (the anatomy cost), ``recon3`` /
    ``recon2`` (the marker reconstruction RMS of the 3-DOF / 2-DOF model)."""

    def __init__(self, name: Objective, *, checks_prior: bool = False) -> None:
        self.name = self.objective = self.search_objective = name
        self.checks_prior = checks_prior


class AnatomyRobust(Search):
    """The anatomy cost with trimmed ranges, a MAD scale of θ2 and a Huber location fit, by its
    own compiled kernel (docs/robust.md)."""

    def __init__(self) -> None:
        super().__init__("anatomy-robust", checks_prior=True)

    def tilt_objective(self, motion: RelativeMotion, R_h: np.ndarray, R_t: np.ndarray,
                       weights: Any, admissible: Admissible) -> Any:
        return RobustTiltObjective(motion, R_h, R_t, weights, admissible)


class Constant(FitMethod):
    """Fixed axes from the in vitro literature (Cooney et al. 1981, or a user's): no search,
    the anatomy cost of the given axes cross-validated; the verdict comes from the ranges the
    axes give, the samples and the rms (docs/verdict.md)."""

    name = "constant"
    objective = "anatomy"
    search_objective = "anatomy"
    searches = False
    checks_search = False

    def search_options(self, options: SearchOptions) -> SearchOptions:
        return SearchOptions(kind="none", admissible=options.admissible)

    def from_seeds(self, motions: Sequence[RelativeMotion], everything: RelativeMotion,
                   seeds: Sequence[int], spec: FitSpec) -> Found:
        raise ValueError("Expected given axes with the constant method, and only with it")

    def from_warm(self, motions: Sequence[RelativeMotion], everything: RelativeMotion,
                  warm: Sequence, spec: FitSpec, *, answers: bool = True) -> Found:
        raise ValueError("Expected given axes with the constant method, and only with it")

    def from_axes(self, motions: Sequence[RelativeMotion], axes: AxisReference,
                  seeds: Sequence[int], spec: FitSpec) -> Found:
        arc = spec.options.admissible.enabled
        out = []
        for m, s in zip(motions, seeds):
            t0 = time.perf_counter()
            cost = cost_of(self.objective, m, axes.fe_hand, axes.aa_thumb, spec.kernel_weights,
                           arc)
            out.append(SearchResult(zh=axes.fe_hand, zt=axes.aa_thumb, cost=cost, restarts=(),
                                    n_evals=1, n_agree=1, search="none", seed=s,
                                    elapsed_s=time.perf_counter() - t0))
        return Found(tuple(out))


class Hybrid(FitMethod):
    """The two-stage estimator: the FE axis of the anatomy cost, then the AA axis of the 2-DOF
    reconstruction at that FE axis; joint by default (its stage 1 is the joint search;
    docs/hybrid.md)."""

    name = "hybrid"
    objective = "recon2"
    search_objective = "anatomy"
    repetitions = "joint"

    def _stage2(self, motion: RelativeMotion, stage1: SearchResult,
                spec: FitSpec) -> SearchResult:
        return search_aa_axis(motion, stage1.zh, weights=spec.kernel_weights,
                              reference=spec.reference_axes, options=spec.options)

    def from_seeds(self, motions: Sequence[RelativeMotion], everything: RelativeMotion,
                   seeds: Sequence[int], spec: FitSpec) -> Found:
        kw: dict[str, Any] = {"weights": spec.kernel_weights, "reference": spec.reference_axes,
              "options": spec.options}
        if spec.repetitions != "joint":
            return Found(tuple(two_stage([m], seed=s, **kw).as_search()
                               for m, s in zip(motions, seeds)))
        stages = two_stage(list(motions), seed=seeds[0], **kw)
        checks = hybrid_diagnostics(list(motions), stages, seeds=seeds, mode="warm", **kw)
        return Found(tuple(r.as_search() for r in checks.repetitions), joint=stages.as_search(),
                     stages=stages, checks=checks)

    def from_warm(self, motions: Sequence[RelativeMotion], everything: RelativeMotion,
                  warm: Sequence, spec: FitSpec, *, answers: bool = True) -> Found:
        """Each repetition polished from its warm starts, then its stage 2; with ``joint``
        (the answer is the joined samples'), each repetition's stage 2 is a diagnostic and runs
        as a fit's own diagnostics run it (``WARM_AA_GRID`` directions, ``WARM_AA_POLISH``
        polishes, tolerances ``WARM_TOL``: :func:`cmcfit.fitting.hybrid.hybrid_diagnostics`),
        and with ``answers=False`` it does not run (the joint answer does not depend on it)."""
        joint = spec.repetitions == "joint"

        def stage2(m: RelativeMotion, s1: SearchResult) -> SearchResult:
            if not joint:
                return self._stage2(m, s1, spec)
            return search_aa_axis(m, s1.zh, weights=spec.kernel_weights,
                                  reference=spec.reference_axes,
                                  options=replace(spec.options, tol_x=WARM_TOL[0],
                                                  tol_f=WARM_TOL[1]),
                                  grid=WARM_AA_GRID, polish=WARM_AA_POLISH)

        own = tuple(replace(stage2(m, self.polish(m, st, spec)), seed=-1)
                    for m, st in zip(motions, warm)) if answers or not joint else ()
        if not joint:
            return Found(own)
        s1 = self.polish(everything, [s for rep in warm for s in rep], spec)
        stages = TwoStage(s1, self._stage2(everything, s1, spec))
        return Found(own, joint=stages.as_search(), stages=stages)


#: Every method by its name, in the order of :data:`cmcfit.names.METHODS`.
REGISTRY: dict[str, FitMethod] = {m.name: m for m in (
    Search("anatomy", checks_prior=True),
    Constant(),
    Search("recon3"),
    Search("recon2"),
    AnatomyRobust(),
    Hybrid(),
)}
assert tuple(REGISTRY) == METHODS, "the registry and cmcfit.names.METHODS must agree"


def method_of(method: Method | str | FitMethod) -> FitMethod:
    """The strategy of a method (its name, or the strategy itself).

    Raises
    ------
    ValueError
        If ``method`` names no method.
    """
    if isinstance(method, FitMethod):
        return method
    try:
        return REGISTRY[method]
    except (KeyError, TypeError):
        raise ValueError(f"Expected `method` in {METHODS}, got {method!r}") from None
