"""One hand from one or two repetitions: each fitted alone, two-fold cross-validation, the final
model on all repetitions together (Chang & Pollard 2008, §II-E)."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, replace

import numpy as np

from cmcfit.fitting.advice import with_next_step
from cmcfit.fitting.costs import Evaluation
from cmcfit.fitting.kernels import cost_terms
from cmcfit.fitting.locate import residuals
from cmcfit.fitting.motion import RelativeMotion
from cmcfit.fitting.refit import (
    Start,
    cost_of,
    hand_seed,
    refit,
    repetition_seeds,
    signed_evaluation,
)
from cmcfit.fitting.search import SearchOptions, SearchResult
from cmcfit.fitting.spec import FitSpec
from cmcfit.fitting.verdict import QualityThresholds, assess_fit
from cmcfit.model import FitResult, JointModel, angle_ranges
from cmcfit.names import DEFAULT_METHOD, SIDES, Method, Repetitions, Side
from cmcfit.options import KernelWeights, Weights
from cmcfit.presets import DEFAULT, AxisReference
from cmcfit.results import (
    CrossValidation,
    HybridChecks,
    JointFit,
    Objective,
    RangeOfMotion,
    RepetitionFit,
    SearchDiagnostics,
)

#: ``hand_seed``, ``repetition_seeds`` and ``signed_evaluation`` live in :mod:`cmcfit.fitting.refit`.
__all__ = ["fit_hand", "hand_seed", "repetition_seeds", "signed_evaluation"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class _Measured:
    """Every number a fit reports about one pair of axes on one data set."""

    ev: Evaluation
    rms_mm: float
    rms_2dof_mm: float
    objective: float


def _measure(motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray, reference: AxisReference,
             w: KernelWeights, objective: str, *, whole: bool, arc: bool) -> _Measured:
    """The one evaluation path of a fit's result: axes signed into the reference hemispheres,
    angles, locations and anatomy terms (numpy); with ``whole`` (the final model), also the
    explicit-residual RMS, the 2-DOF RMS and the objective by the kernel. A repetition reports
    the normal-equation RMS of its location solve instead (``whole=False``). ``arc``: ranges as
    shortest arcs (the admissible problem) or mode-centred (the literal one)."""
    ev = signed_evaluation(motion, zh, zt, reference, w, arc=arc)
    if not whole:
        return _Measured(ev, ev.rms_mm, float("nan"), float("nan"))
    return _whole(ev, motion, w, objective, arc)


def _whole(ev: Evaluation, motion: RelativeMotion, w: KernelWeights, objective: str,
           arc: bool) -> _Measured:
    """The final model's numbers beyond the evaluation: the explicit-residual RMS, the 2-DOF RMS
    and the objective by the kernel."""
    res = residuals(motion, ev.R_h, ev.theta[:, 0], ev.loc)
    rms = float(np.sqrt(np.sum(res**2) / (3 * motion.n)))
    sse2 = cost_terms(motion, ev.zh, ev.zt, w, two_dof=True)["sse_2dof"]
    rms2 = float(np.sqrt(max(sse2, 0.0) / (3 * motion.n)))
    return _Measured(ev, rms, rms2, cost_of(objective, motion, ev.zh, ev.zt, w, arc))


def _repetition(m: RelativeMotion, s: SearchResult, measured: _Measured,
                constant: bool = False) -> RepetitionFit:
    ev = measured.ev
    # the constant method does not search: its repetition's facts (arcs, θ2) are those of the
    # given axes, for the verdict's range checks
    feasibility = ev.feasibility if constant and s.feasibility is None else s.feasibility
    return RepetitionFit(
        source=m.source,
        n_samples=m.n,
        n_dropped=m.n_dropped,
        fe_axis=tuple(float(v) for v in ev.zh),
        aa_axis=tuple(float(v) for v in ev.zt),
        d_mm=float(ev.loc.d_physical),
        skew_deg=float(np.rad2deg(ev.theta[:, 1].mean())),
        cost={k: float(v) for k, v in ev.terms.items()},
        search_cost=float(s.cost),
        rms_mm=float(measured.rms_mm),
        seed=int(s.seed),
        evaluations=int(s.n_evals),
        restarts_agreeing=int(s.n_agree),
        basins_within_1pct=int(s.n_basins),
        search_time_s=float(s.elapsed_s),
        restarts=tuple(s.restarts),
        feasibility=feasibility,
        literal_minimum=s.literal,
        optima=tuple(s.optima),
    )


def fit_hand(
    motions: list[RelativeMotion],
    spec: FitSpec | None = None,
    *,
    side: Side = "right",
    method: Method = DEFAULT_METHOD,
    weights: Weights | None = None,
    reference: AxisReference = DEFAULT,
    options: SearchOptions | None = None,
    seed: int | np.random.Generator = 0,
    constant_axes: AxisReference | None = None,
    thresholds: QualityThresholds | None = None,
    repetitions: Repetitions | None = None,
) -> FitResult:
    """Fit one hand from one or two repetitions (docs/method.md, "Two repetitions").

    With ``repetitions`` ``cross-validate`` (the published methods' default) each repetition
    is fitted alone; with two, each solution's cost is evaluated on the other repetition and the
    solution with the lower cross-validation cost is kept. With ``joint`` (the default of
    ``hybrid``, the default method) one search runs over the joined samples. The final angles,
    locations, cost terms and rms are computed on all repetitions together.

    Parameters
    ----------
    motions : list of RelativeMotion
        One or two prepared repetitions of the same hand (mirrored already for a left hand).
    spec : FitSpec, optional
        The fit's settings (:class:`cmcfit.fitting.spec.FitSpec`); without it, one is built
        from the keyword arguments below (:meth:`FitSpec.build`).
    side : {"right", "left"}
    method : {"anatomy", "constant", "recon3", "recon2", "anatomy-robust", "hybrid"}
        Default :data:`cmcfit.names.DEFAULT_METHOD` (``hybrid``). ``anatomy``: minimise the
        anatomy cost (the published estimator); ``constant``: no search, the axes of
        ``constant_axes``; ``recon3`` / ``recon2``: minimise the marker reconstruction RMS of the
        3-DOF model / of the 2-DOF model (θ2 fixed to its mean); ``anatomy-robust``: the anatomy
        cost with trimmed ranges, a MAD scale of θ2 and a Huber location fit (docs/robust.md);
        ``hybrid``: the two-stage estimator, the FE axis of the anatomy cost and the AA axis of
        the 2-DOF reconstruction at it (docs/hybrid.md). Whatever the method, the reported
        angles, RoM, locations and cost terms are those of the 3-DOF model at the axes found.
    weights : Weights, optional
    reference : AxisReference
        Hemisphere centres of the search and of the reported axis signs.
    options : SearchOptions, optional
        The search (default ``SearchOptions()``, the ``global`` search); see :func:`search_axes`.
    seed : int or numpy.random.Generator
        An int ``s``: repetition i searches with the seed sequence (s, i)
        (:func:`repetition_seeds`). A Generator: ``s`` is one draw from it (:func:`hand_seed`),
        recorded as the fit's seed, so a fit is repeated exactly from that int.
    constant_axes : AxisReference, optional
        The axes of the ``constant`` method (default: the Cooney et al. 1981 preset).
    thresholds : QualityThresholds, optional
        Thresholds of the verdict (:func:`cmcfit.fitting.verdict.assess_fit`, docs/verdict.md).
    repetitions : {"cross-validate", "joint"}, optional
        How the repetitions are combined (:func:`cmcfit.fitting.refit.refit`): default
        ``cross-validate`` for the published methods (their numbers as published), ``joint``
        for ``hybrid``. With ``joint`` the model comes from one search over the joined samples
        (:attr:`~cmcfit.model.FitResult.joint`) and ``repetitions`` holds each repetition's own
        fit as a diagnostic.

    Returns
    -------
    FitResult
        With :attr:`~cmcfit.model.FitResult.quality`, the verdict on the fit, computed from
        the repetitions' search facts, the cross-validation and ``motions`` (the near-identity
        check of two repetitions), and :attr:`~cmcfit.model.FitResult.spec`.
    """
    if spec is None:
        spec = FitSpec.build(method=method, weights=weights, reference=reference,
                             options=options, seed=seed, constant_axes=constant_axes,
                             thresholds=thresholds, repetitions=repetitions)
    if not 1 <= len(motions) <= 2:
        raise ValueError(f"Expected one or two repetitions, got {len(motions)}")
    if side not in SIDES:
        raise ValueError(f"Expected `side` 'right' or 'left', got {side!r}")
    how = spec.method
    w = spec.kernel_weights
    reference = spec.reference_axes
    opts = spec.options
    arc = opts.admissible.enabled
    t0 = time.perf_counter()
    seeds = tuple(repetition_seeds(spec.seed, len(motions)))
    start = Start(seeds=seeds) if how.searches else Start(seeds=seeds, axes=spec.constant_axes)
    found = refit(motions, start, spec)
    fits, cv, choice, objective = found.answers, found.cv, found.choice, found.objective
    everything = found.motion
    final = _whole(found.evaluation, everything, w, objective, arc)
    ev = final.ev
    model = JointModel.from_evaluation(ev, side=side, mirrored=everything.mirrored,
                                       method=how.name)
    reps = tuple(_repetition(m, s, _measure(m, s.zh, s.zt, reference, w, objective, whole=False,
                                            arc=arc), constant=not how.searches)
                 for m, s in zip(motions, fits))
    result = FitResult(
        model=model,
        rms_mm=final.rms_mm,
        rms_2dof_mm=final.rms_2dof_mm,
        skew_deg=float(np.rad2deg(ev.theta[:, 1].mean())),
        rom_deg=RangeOfMotion.of_ranges(ev.ranges),
        cost={k: float(v) for k, v in ev.terms.items()},
        objective=Objective(name=objective, value=final.objective),
        weights=spec.weights,
        reference=reference,
        n_samples=everything.n,
        n_dropped=sum(m.n_dropped for m in motions),
        optimizer=SearchDiagnostics(
            options=opts, seed=spec.seed,
            evaluations=int(sum(s.n_evals for s in fits)
                            + (found.joint.n_evals if found.joint is not None else 0)),
            restarts_agreeing=tuple(s.n_agree for s in fits),
            basins_within_1pct=tuple(s.n_basins for s in fits),
            coarse_candidates=tuple(s.n_coarse for s in fits) if opts.kind == "global" else ()),
        repetitions=reps,
        cross_validation=CrossValidation(cost=tuple(tuple(float(v) for v in row) for row in cv),
                                         choice=choice, cost_function=objective),
        elapsed_s=time.perf_counter() - t0,
        evaluation=ev,
        angle_range_deg=angle_ranges(ev.theta),
        joint=_joint_fit(found, reference, w, objective, arc),
        spec=spec,
    )
    from cmcfit.fitting.cone import cone_of_fit  # the calibrated cone first: the verdict reads it

    result = replace(result, cone=cone_of_fit(result, everything))
    result = replace(result, quality=assess_fit(result, list(motions), spec.thresholds))
    return with_next_step(result, spec.thresholds)


def _joint_fit(found, reference: AxisReference, w: KernelWeights, objective: str,
               arc: bool) -> JointFit | None:
    """The model file's record of a joint search (and of a two-stage fit's stages and checks)."""
    if found.joint is None:
        return None
    everything = found.motion
    search = _repetition(everything, found.joint, _measure(everything, found.joint.zh,
                                                           found.joint.zt, reference, w,
                                                           objective, whole=False, arc=arc))
    st = found.stages
    c = found.checks
    checks = None if c is None else HybridChecks(
        two_dof_fe_axis=tuple(float(v) for v in c.recon2.zh),
        two_dof_aa_axis=tuple(float(v) for v in c.recon2.zt),
        aa_to_two_dof_deg=c.aa_to_recon2_deg, fe_to_two_dof_deg=c.fe_to_recon2_deg,
        fe_apart_deg=c.fe_apart_deg, aa_apart_deg=c.aa_apart_deg, mode="warm")
    return JointFit(
        search=search,
        stage1_fe_axis=None if st is None else tuple(float(v) for v in st.stage1.zh),
        stage1_aa_axis=None if st is None else tuple(float(v) for v in st.stage1.zt),
        stage1_cost=None if st is None else float(st.stage1.cost), checks=checks)

