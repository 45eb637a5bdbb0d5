"""One hand from one or two repetitions: each fitted alone, two-fold cross-validation, the final
model on all repetitions together (Chang & Pollard 2008, §II-E)."""

from __future__ import annotations

import logging
import time

import numpy as np

from cmcfit.fitting.costs import Admissible, Evaluation, Weights, evaluate
from cmcfit.fitting.kernels import cost_terms, costs_of
from cmcfit.fitting.locate import residuals
from cmcfit.fitting.motion import RelativeMotion, concatenate
from cmcfit.fitting.search import (
    GLOBAL_GRID,
    GLOBAL_POLISH,
    GLOBAL_SUBSAMPLE,
    METHODS,
    SearchResult,
    search_axes,
)
from cmcfit.model import FitResult, JointModel
from cmcfit.presets import COONEY, DEFAULT, AxisReference

__all__ = ["fit_hand", "signed_evaluation"]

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
    ``arc`` as in :func:`cmcfit.fitting.costs.evaluate`."""
    zh = np.asarray(zh, dtype=float)
    zt = np.asarray(zt, dtype=float)
    zh = zh if zh @ reference.fe_hand >= 0 else -zh
    zt = zt if zt @ reference.aa_thumb >= 0 else -zt
    return evaluate(motion, zh, zt, weights, arc=arc)


def _optimizer_summary(search: str, restarts: int, seed: int, fits: list[SearchResult]) -> dict:
    out: dict = {
        "search": search,
        "seed": int(seed),
        "evaluations": int(sum(s.n_evals for s in fits)),
        "restarts_agreeing": [s.n_agree for s in fits],
        "basins_within_1pct": [s.n_basins for s in fits],
    }
    if search == "none":
        out.update(restarts=0)
    elif search == "paper":
        out.update(restarts=restarts, tol_x=1e-4, tol_f=1e-4, max_evals=200 * 4)
    else:
        out.update(restarts=GLOBAL_POLISH, grid_per_axis=GLOBAL_GRID,
                   coarse_candidates=[s.n_coarse for s in fits],
                   coarse_samples=GLOBAL_SUBSAMPLE, tol_x=1e-6, tol_f=1e-9, max_evals=2000)
    return out


def _cost_of(method: str, motion: RelativeMotion, zh, zt, w: Weights, arc: bool = True) -> float:
    """A method's cost by the kernel: the search's own numbers, and single-threaded, so the same
    bits in any process (a threaded BLAS under the dense reference would not guarantee that)."""
    return float(costs_of(motion, np.concatenate([zh, zt])[None], w, method, arc=arc)[0])


def fit_hand(
    motions: list[RelativeMotion],
    *,
    side: str = "right",
    method: str = "anatomy",
    weights: Weights | None = None,
    reference: AxisReference = DEFAULT,
    search: str = "global",
    restarts: int = 10,
    seed: int = 0,
    constant_axes: AxisReference = COONEY,
    admissible: Admissible | None = None,
) -> FitResult:
    """Fit one hand from one or two repetitions (design.md §1, "Two repetitions").

    Each repetition is fitted alone; with two, each solution's cost is evaluated on the other
    repetition and the solution with the lower cross-validation cost is kept. The final angles,
    locations, cost terms and rms are computed on all repetitions together.

    Parameters
    ----------
    motions : list of RelativeMotion
        One or two prepared repetitions of the same hand (mirrored already for a left hand).
    side : {"right", "left"}
    method : {"anatomy", "constant", "recon3", "recon2"}
        ``anatomy``: minimise the anatomy cost; ``constant``: no search, the axes of
        ``constant_axes``; ``recon3`` / ``recon2``: minimise the marker reconstruction RMS of the
        3-DOF model / of the 2-DOF model (θ2 fixed to its mean). Whatever the method, the reported
        angles, RoM, locations and cost terms are those of the 3-DOF model at the axes found.
    weights : Weights, optional
    reference : AxisReference
        Hemisphere centres of the search and of the reported axis signs.
    search : {"global", "paper"}
        See :func:`search_axes`.
    restarts : int
        Restarts of the ``paper`` search.
    seed : int
        Repetition i uses the seed sequence (seed, i).
    constant_axes : AxisReference
        The axes of the ``constant`` method (default: the Cooney et al. 1981 preset).
    admissible : Admissible, optional
        The admissible set of the searches (default ``Admissible()``; docs/admissible.md);
        disabled: the literal published problem (mode-centred ranges, no constraint).

    Returns
    -------
    FitResult
    """
    if method not in METHODS:
        raise ValueError(f"Expected `method` in {METHODS}, got {method!r}")
    if not 1 <= len(motions) <= 2:
        raise ValueError(f"Expected one or two repetitions, got {len(motions)}")
    if side not in ("right", "left"):
        raise ValueError(f"Expected `side` 'right' or 'left', got {side!r}")
    w = weights or Weights()
    adm = admissible if admissible is not None else Admissible()
    arc = adm.enabled
    t0 = time.perf_counter()
    fits = []
    objective = "anatomy" if method == "constant" else method
    for i, m in enumerate(motions):
        rep_seed = int(np.random.SeedSequence([seed, i]).generate_state(1)[0])
        if method == "constant":
            fits.append(_constant_solution(m, constant_axes, w, rep_seed, arc))
        else:
            fits.append(search_axes(m, method=method, weights=w, reference=reference,
                                    search=search, restarts=restarts, seed=rep_seed,
                                    admissible=adm))
        log.info("%s: repetition %d cost %.6g (%d of %d restarts agree)", m.source, i + 1,
                 fits[-1].cost, fits[-1].n_agree, len(fits[-1].restarts))
    n = len(motions)
    cv = np.array([[_cost_of(objective, motions[j], s.zh, s.zt, w, arc) for j in range(n)]
                   for s in fits])
    choice = 0
    if n == 2:
        # over the admissible set, a repetition's inadmissible answer (no admissible axes found
        # on its data) is not chosen over an admissible one
        bad = [bool(adm.enabled and s.feasibility is not None
                    and not s.feasibility.admissible(adm)) for s in fits]
        choice = min(range(2), key=lambda i: (bad[i], cv[i, 1 - i]))
    everything = concatenate(list(motions))
    final = signed_evaluation(everything, fits[choice].zh, fits[choice].zt, reference, w, arc=arc)
    res = residuals(everything, final.R_h, final.theta[:, 0], final.loc)
    rms = float(np.sqrt(np.sum(res**2) / (3 * everything.n)))
    sse2 = cost_terms(everything, final.zh, final.zt, w, two_dof=True)["sse_2dof"]
    rms2 = float(np.sqrt(max(sse2, 0.0) / (3 * everything.n)))
    model = JointModel.from_evaluation(final, side=side, mirrored=everything.mirrored,
                                       method=method)
    reps = []
    for i, (m, s) in enumerate(zip(motions, fits)):
        ev = signed_evaluation(m, s.zh, s.zt, reference, w, arc=arc)
        extra: dict = {}
        if s.feasibility is not None:
            extra["feasibility"] = s.feasibility.to_dict()
        if s.literal is not None:
            extra["literal_minimum"] = s.literal.to_dict()
        if s.optima:
            extra["optima"] = [o.to_dict() for o in s.optima]
        reps.append({
            "source": m.source,
            "n_samples": m.n,
            "n_dropped": m.n_dropped,
            "fe_axis": [float(v) for v in ev.zh],
            "aa_axis": [float(v) for v in ev.zt],
            "d_mm": ev.loc.d_physical,
            "skew_deg": float(np.rad2deg(ev.theta[:, 1].mean())),
            "cost": {k: float(v) for k, v in ev.terms.items()},
            "search_cost": s.cost,
            "rms_mm": ev.rms_mm,
            "seed": s.seed,
            "evaluations": s.n_evals,
            "restarts_agreeing": s.n_agree,
            "basins_within_1pct": s.n_basins,
            "search_time_s": s.elapsed_s,
            "restarts": [r.to_dict() for r in s.restarts],
            **extra,
        })
    return FitResult(
        model=model,
        evaluation=final,
        rms_mm=rms,
        weights=w,
        reference=reference,
        n_samples=everything.n,
        n_dropped=sum(m.n_dropped for m in motions),
        optimizer={**_optimizer_summary("none" if method == "constant" else search, restarts,
                                        seed, fits), "admissible": adm.to_dict()},
        repetitions=reps,
        cross_validation={
            "cost": cv.tolist(),
            "rows": "solution of repetition i",
            "columns": "cost on repetition j",
            "choice": choice,
            "cost_function": objective,
        },
        rms_2dof_mm=rms2,
        objective={"name": objective, "value": _cost_of(objective, everything, final.zh,
                                                        final.zt, w, arc)},
        elapsed_s=time.perf_counter() - t0,
    )


def _constant_solution(motion: RelativeMotion, axes: AxisReference, w: Weights,
                       seed: int, arc: bool = True) -> SearchResult:
    """The ``constant`` method's "search": the given axes, with their anatomy cost."""
    t0 = time.perf_counter()
    cost = _cost_of("anatomy", motion, axes.fe_hand, axes.aa_thumb, w, arc)
    return SearchResult(zh=axes.fe_hand, zt=axes.aa_thumb, cost=cost, restarts=(), n_evals=1,
                        n_agree=1, search="none", seed=seed, elapsed_s=time.perf_counter() - t0)
