"""Search over the two axis directions, restarts, two-fold cross-validation, the final model.

The search domain is four numbers: each axis is a *tilt* (x, y), the x and y components of an
axis-angle rotation that carries the reference direction (see :mod:`cmcfit.presets`) to the
candidate. A tilt of length π/2 reaches the reference's equator, so the disc of radius π/2 is one
hemisphere, which holds every line once.

The ``paper`` search (Chang & Pollard 2008, §II-E): ten restarts, each axis drawn uniformly from that
disc, each polished by Nelder–Mead with MATLAB ``fminsearch`` defaults (initial simplex 5 % of each
non-zero coordinate, TolX = TolFun = 1e-4, at most 200·n evaluations); the best restart is kept.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from cmcfit.costs import COSTS, Evaluation, Weights, evaluate
from cmcfit.errors import FitError
from cmcfit.joint import rotation_with_z
from cmcfit.locate import residuals
from cmcfit.model import FitResult, JointModel
from cmcfit.motion import RelativeMotion, concatenate
from cmcfit.presets import PROTOCOL, AxisReference

__all__ = [
    "tilt_to_axis",
    "axis_to_tilt",
    "Restart",
    "SearchResult",
    "search_axes",
    "fit_hand",
    "signed_evaluation",
    "AGREE_TOL",
]

log = logging.getLogger(__name__)

#: Two restarts "agree" when their costs differ by at most this much.
AGREE_TOL = 1e-6
_BAD = 1e10


def tilt_to_axis(tilt: np.ndarray, R_ref: np.ndarray) -> np.ndarray:
    """Unit axis for a tilt (x, y) about a reference frame whose z is the reference direction.

    Parameters
    ----------
    tilt : ndarray, shape (2,)
        x, y components of the rotation vector (radians) applied to the reference z.
    R_ref : ndarray, shape (3, 3)
        Frame whose third column is the reference direction.

    Returns
    -------
    ndarray, shape (3,)

    Examples
    --------
    >>> import numpy as np
    >>> tilt_to_axis(np.array([0.0, np.pi / 2]), np.eye(3)).round(12).tolist()
    [1.0, 0.0, 0.0]
    """
    x, y = float(tilt[0]), float(tilt[1])
    a = np.hypot(x, y)
    sinc = np.sinc(a / np.pi)  # sin(a) / a, 1 at a = 0
    v = np.array([y * sinc, -x * sinc, np.cos(a)])
    return R_ref @ v


def axis_to_tilt(axis: np.ndarray, R_ref: np.ndarray) -> np.ndarray:
    """Inverse of :func:`tilt_to_axis` (the tilt of length at most π)."""
    v = R_ref.T @ (np.asarray(axis, dtype=float) / np.linalg.norm(axis))
    a = np.arccos(np.clip(v[2], -1.0, 1.0))
    s = np.hypot(v[0], v[1])
    if s < 1e-15:
        return np.array([0.0, 0.0]) if v[2] > 0 else np.array([np.pi, 0.0])
    return a * np.array([-v[1], v[0]]) / s


@dataclass(frozen=True)
class Restart:
    """One Nelder–Mead run: where it started, where it stopped, what it cost."""

    start: np.ndarray
    tilt: np.ndarray
    cost: float
    n_evals: int
    converged: bool

    def to_dict(self) -> dict:
        return {
            "start": [float(v) for v in self.start],
            "tilt": [float(v) for v in self.tilt],
            "cost": float(self.cost),
            "evaluations": int(self.n_evals),
            "converged": bool(self.converged),
        }


@dataclass(frozen=True)
class SearchResult:
    """Best axes of a search and its diagnostics.

    Attributes
    ----------
    zh : ndarray, shape (3,)
        FE axis in the hand TCS (unit; sign as found).
    zt : ndarray, shape (3,)
        AA axis in the thumb TCS (unit; sign as found).
    cost : float
        Best cost.
    restarts : tuple of Restart
    n_evals : int
        Cost evaluations over all restarts.
    n_agree : int
        Restarts within ``AGREE_TOL`` of the best cost.
    search : str
        Which search ran.
    seed : int
    """

    zh: np.ndarray
    zt: np.ndarray
    cost: float
    restarts: tuple[Restart, ...]
    n_evals: int
    n_agree: int
    search: str
    seed: int
    elapsed_s: float = field(default=0.0, compare=False)


def _objective(motion: RelativeMotion, method: str, weights: Weights, R_ref_h, R_ref_t):
    cost = COSTS[method]

    def f(x: np.ndarray) -> float:
        v = cost(motion, tilt_to_axis(x[:2], R_ref_h), tilt_to_axis(x[2:], R_ref_t), weights)
        return float(v) if np.isfinite(v) else _BAD

    return f


def _disc(rng: np.random.Generator) -> np.ndarray:
    r = (np.pi / 2) * np.sqrt(rng.random())
    phi = 2 * np.pi * rng.random()
    return np.array([r * np.cos(phi), r * np.sin(phi)])


def search_axes(
    motion: RelativeMotion,
    *,
    method: str = "anatomy",
    weights: Weights | None = None,
    reference: AxisReference = PROTOCOL,
    restarts: int = 10,
    seed: int = 0,
    tol_x: float = 1e-4,
    tol_f: float = 1e-4,
    max_evals: int | None = None,
) -> SearchResult:
    """Find the axis pair that minimises a cost on one data set (the ``paper`` search).

    Parameters
    ----------
    motion : RelativeMotion
        Prepared data.
    method : str
        Cost name, a key of :data:`cmcfit.costs.COSTS`.
    weights : Weights, optional
        Anatomy cost weights.
    reference : AxisReference
        Hemisphere centres for the restarts.
    restarts : int
        Number of random restarts (>= 1).
    seed : int
        Seed of the restart draws; the same seed gives the same result bit for bit.
    tol_x, tol_f : float
        Nelder–Mead tolerances on the simplex size (radians of tilt) and on the cost.
    max_evals : int, optional
        Evaluations per restart (default 200 · 4).

    Returns
    -------
    SearchResult
    """
    if method not in COSTS:
        raise ValueError(f"Expected `method` in {sorted(COSTS)}, got {method!r}")
    if restarts < 1:
        raise ValueError(f"Expected `restarts` >= 1, got {restarts}")
    w = weights or Weights()
    t0 = time.perf_counter()
    R_ref_h = rotation_with_z(reference.fe_hand)
    R_ref_t = rotation_with_z(reference.aa_thumb)
    f = _objective(motion, method, w, R_ref_h, R_ref_t)
    rng = np.random.default_rng(seed)
    max_evals = max_evals or 200 * 4
    runs = []
    for _ in range(restarts):
        x0 = np.concatenate([_disc(rng), _disc(rng)])
        res = minimize(
            f,
            x0,
            method="Nelder-Mead",
            options={"xatol": tol_x, "fatol": tol_f, "maxiter": max_evals, "maxfev": max_evals},
        )
        runs.append(Restart(x0, np.asarray(res.x), float(res.fun), int(res.nfev),
                            bool(res.success)))
    costs = np.array([r.cost for r in runs])
    best = runs[int(np.argmin(costs))]
    if not np.isfinite(best.cost) or best.cost >= _BAD:
        raise FitError(motion.source, "no candidate axes gave a finite cost (degenerate motion)")
    return SearchResult(
        zh=tilt_to_axis(best.tilt[:2], R_ref_h),
        zt=tilt_to_axis(best.tilt[2:], R_ref_t),
        cost=best.cost,
        restarts=tuple(runs),
        n_evals=int(sum(r.n_evals for r in runs)),
        n_agree=int(np.sum(costs <= best.cost + AGREE_TOL)),
        search="paper",
        seed=int(seed),
        elapsed_s=time.perf_counter() - t0,
    )


def signed_evaluation(
    motion: RelativeMotion,
    zh: np.ndarray,
    zt: np.ndarray,
    reference: AxisReference = PROTOCOL,
    weights: Weights | None = None,
) -> Evaluation:
    """Evaluate axes after signing them into the reference hemispheres (design.md §2)."""
    zh = np.asarray(zh, dtype=float)
    zt = np.asarray(zt, dtype=float)
    zh = zh if zh @ reference.fe_hand >= 0 else -zh
    zt = zt if zt @ reference.aa_thumb >= 0 else -zt
    return evaluate(motion, zh, zt, weights)


def _cost_of(method: str, motion: RelativeMotion, zh, zt, w: Weights) -> float:
    return float(COSTS[method](motion, zh, zt, w))


def fit_hand(
    motions: "list[RelativeMotion]",
    *,
    side: str = "right",
    method: str = "anatomy",
    weights: Weights | None = None,
    reference: AxisReference = PROTOCOL,
    restarts: int = 10,
    seed: int = 0,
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
    method : str
        Cost to minimise.
    weights : Weights, optional
    reference : AxisReference
        Hemisphere centres of the search and of the reported axis signs.
    restarts : int
    seed : int
        Repetition i uses the seed sequence (seed, i).

    Returns
    -------
    FitResult
    """
    if not 1 <= len(motions) <= 2:
        raise ValueError(f"Expected one or two repetitions, got {len(motions)}")
    if side not in ("right", "left"):
        raise ValueError(f"Expected `side` 'right' or 'left', got {side!r}")
    w = weights or Weights()
    t0 = time.perf_counter()
    fits = []
    for i, m in enumerate(motions):
        rep_seed = int(np.random.SeedSequence([seed, i]).generate_state(1)[0])
        fits.append(search_axes(m, method=method, weights=w, reference=reference,
                                restarts=restarts, seed=rep_seed))
        log.info("%s: repetition %d cost %.6g (%d of %d restarts agree)", m.source, i + 1,
                 fits[-1].cost, fits[-1].n_agree, restarts)
    n = len(motions)
    cv = np.array([[_cost_of(method, motions[j], s.zh, s.zt, w) for j in range(n)]
                   for s in fits])
    choice = int(np.argmin([cv[i, 1 - i] for i in range(2)])) if n == 2 else 0
    everything = concatenate(list(motions))
    final = signed_evaluation(everything, fits[choice].zh, fits[choice].zt, reference, w)
    res = residuals(everything, final.R_h, final.theta[:, 0], final.loc)
    rms = float(np.sqrt(np.sum(res**2) / (3 * everything.n)))
    model = JointModel.from_evaluation(final, side=side, mirrored=everything.mirrored,
                                       method=method)
    reps = []
    for i, (m, s) in enumerate(zip(motions, fits)):
        ev = signed_evaluation(m, s.zh, s.zt, reference, w)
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
            "restarts": [r.to_dict() for r in s.restarts],
        })
    return FitResult(
        model=model,
        evaluation=final,
        rms_mm=rms,
        weights=w,
        reference=reference,
        n_samples=everything.n,
        n_dropped=sum(m.n_dropped for m in motions),
        optimizer={
            "search": "paper",
            "restarts": restarts,
            "seed": int(seed),
            "evaluations": int(sum(s.n_evals for s in fits)),
            "restarts_agreeing": [s.n_agree for s in fits],
            "tol_x": 1e-4,
            "tol_f": 1e-4,
        },
        repetitions=reps,
        cross_validation={
            "cost": cv.tolist(),
            "rows": "solution of repetition i",
            "columns": "cost on repetition j",
            "choice": choice,
        },
        elapsed_s=time.perf_counter() - t0,
    )
