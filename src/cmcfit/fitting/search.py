"""Search over the two axis directions: the tilt parameterisation, the paper and global searches.

The search domain is four numbers: each axis is a *tilt* (x, y), the x and y components of an
axis-angle rotation that carries the reference direction (see :mod:`cmcfit.presets`) to the
candidate. A tilt of length π/2 reaches the reference's equator, so the disc of radius π/2 is one
hemisphere, which holds every line once.

The ``paper`` search (Chang & Pollard 2008, §II-E): ten restarts, each axis drawn uniformly from that
disc, each polished by Nelder–Mead with MATLAB ``fminsearch`` defaults (initial simplex 5 % of each
non-zero coordinate, TolX = TolFun = 1e-4, at most 200·n evaluations); the best restart is kept.

The ``global`` search (the default) covers every pair of lines — a Fibonacci lattice of directions
on each axis's hemisphere, all pairs — evaluates the covering in one batch on a subsample, and
polishes the best few distinct cells on all samples. The anatomy cost is piecewise (ranges, 5°
modes) with several deep basins; covering first is what makes the answer the same from seed to
seed (benchmarks/bench_search.py measures it). The robust cost, about three plain evaluations'
worth each, polishes the cells on the subsample first and only the best two on all samples
(:func:`_robust_global_search`, docs/robust.md).

Both searches minimise over the admissible set (:class:`~cmcfit.fitting.costs.Admissible`, on by
default; docs/admissible.md): ranges are shortest arcs, and a candidate outside the set is ranked
above every admissible one by its violation (the cost inside the set is untouched). After an
admissible search, the literal published cost (mode-centred ranges, no constraint) is polished
from the best literal candidates the search saw and from the admissible answer; when that
literal minimum is lower, :attr:`SearchResult.literal` records it and why it was rejected.
``Admissible(enabled=False)`` runs the literal published problem exactly as before.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from cmcfit.errors import FitError
from cmcfit.fitting.costs import RobustOptions, robust_terms, robust_violation
from cmcfit.joint import rotation_with_z
from cmcfit.names import (
    BAD_COST,
    INFEASIBLE,
    METHODS,
    OBJECTIVES,
    SEARCHES,
    Objective,
)
from cmcfit.options import KernelWeights, Weights
from cmcfit.presets import DEFAULT, AxisReference
from cmcfit.results import (
    Admissible,
    Feasibility,
    LiteralMinimum,
    Optimum,
    Restart,
    SearchOptions,
    SearchResult,
)
from cmcfit.stats import line_angle_deg

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.fitting.motion import RelativeMotion

__all__ = [
    "AGREE_TOL",
    "METHODS",
    "SEARCHES",
    "WARM_STEP",
    "LiteralMinimum",
    "Optimum",
    "Restart",
    "RobustTiltObjective",
    "SearchOptions",
    "SearchResult",
    "apart",
    "axis_to_tilt",
    "feasibility_of",
    "hemisphere_tilts",
    "into_hemisphere",
    "line_of_tilt",
    "polish_tilt",
    "search_axes",
    "tilt_to_axis",
]

log = logging.getLogger(__name__)

#: Two restarts "agree" when their costs differ by at most this much.
AGREE_TOL = 1e-6


def tilt_to_axis(tilt: np.ndarray, R_ref: np.ndarray) -> np.ndarray:
    """Unit axis for a tilt (x, y) about a reference frame whose z is the reference direction.

    Parameters
    ----------
    tilt : ndarray, shape (2,) or (n, 2)
        x, y components of the rotation vector (radians) applied to the reference z.
    R_ref : ndarray, shape (3, 3)
        Frame whose third column is the reference direction.

    Returns
    -------
    ndarray, shape (3,) or (n, 3)

    Examples
    --------
    >>> import numpy as np
    >>> tilt_to_axis(np.array([0.0, np.pi / 2]), np.eye(3)).round(12).tolist()
    [1.0, 0.0, 0.0]
    """
    tilt = np.asarray(tilt, dtype=float)
    x, y = tilt[..., 0], tilt[..., 1]
    a = np.hypot(x, y)
    sinc = np.sinc(a / np.pi)  # sin(a) / a, 1 at a = 0
    v = np.stack([y * sinc, -x * sinc, np.cos(a)], axis=-1)
    return v @ np.asarray(R_ref, dtype=float).T


def axis_to_tilt(axis: np.ndarray, R_ref: np.ndarray) -> np.ndarray:
    """Inverse of :func:`tilt_to_axis` (the tilt of length at most π)."""
    v = R_ref.T @ (np.asarray(axis, dtype=float) / np.linalg.norm(axis))
    s = np.hypot(v[0], v[1])
    a = np.arctan2(s, v[2])  # accurate next to the reference and its opposite
    if s < 1e-15:
        return np.array([0.0, 0.0]) if v[2] > 0 else np.array([np.pi, 0.0])
    return a * np.array([-v[1], v[0]]) / s


def _disc(rng: np.random.Generator) -> np.ndarray:
    r = (np.pi / 2) * np.sqrt(rng.random())
    phi = 2 * np.pi * rng.random()
    return np.array([r * np.cos(phi), r * np.sin(phi)])


def _initial_simplex(x0: np.ndarray, step: float | None) -> np.ndarray:
    """The simplex scipy's Nelder–Mead starts from: edges ``step`` along the coordinates, or
    (``step`` None) its default of 5 % of each non-zero coordinate (0.00025 for a zero)."""
    if step is not None:
        return np.vstack([x0, x0 + step * np.eye(len(x0))])
    sim = np.empty((len(x0) + 1, len(x0)))
    sim[0] = x0
    for k in range(len(x0)):
        y = np.array(x0, copy=True)
        y[k] = (1 + 0.05) * y[k] if y[k] != 0 else 0.00025
        sim[k + 1] = y
    return sim


def _nelder_mead(f, x0, *, tol_x, tol_f, max_evals, step=None):
    """Nelder–Mead from ``x0``: by the objective's compiled loop when it has one (the same
    points and answer as scipy's, tests/test_simplex.py), else by ``scipy.optimize``."""
    x0 = np.asarray(x0, dtype=float)
    compiled = getattr(f, "nelder_mead", None)
    if compiled is not None:
        res = compiled(_initial_simplex(x0, step), tol_x=tol_x, tol_f=tol_f,
                       max_evals=max_evals)
        if res is not None:
            return res
    from scipy.optimize import minimize  # ~0.2 s to import: paid by a fit, not by `import cmcfit`

    options = {"xatol": tol_x, "fatol": tol_f, "maxiter": max_evals, "maxfev": max_evals}
    if step is not None:
        options["initial_simplex"] = _initial_simplex(x0, step)
    return minimize(f, x0, method="Nelder-Mead", options=options)


def _paper_search(f, rng, *, restarts, tol_x, tol_f, max_evals) -> list[Restart]:
    runs = []
    for _ in range(restarts):
        x0 = np.concatenate([_disc(rng), _disc(rng)])
        res = _nelder_mead(f, x0, tol_x=tol_x, tol_f=tol_f, max_evals=max_evals)
        runs.append(Restart(x0, np.asarray(res.x), float(res.fun), int(res.nfev),
                            bool(res.success)))
    return runs


def hemisphere_tilts(n: int, rng: np.random.Generator | None = None) -> np.ndarray:
    """Tilts of ``n`` nearly uniform directions covering one hemisphere (a Fibonacci lattice).

    With ``rng``, the lattice is turned by a random angle about the pole and shifted by a random
    fraction of a ring, so that different seeds cover the hemisphere differently.

    Returns
    -------
    ndarray, shape (n, 2)
    """
    u = 0.5 if rng is None else rng.random()
    phi0 = 0.0 if rng is None else 2 * np.pi * rng.random()
    i = np.arange(n)
    cos_a = 1.0 - (i + u) / n  # equal-area rings from the pole to the equator
    a = np.arccos(cos_a)
    phi = phi0 + i * np.pi * (3.0 - np.sqrt(5.0))
    return np.column_stack([a * np.cos(phi), a * np.sin(phi)])


def _axes_of(tilts: np.ndarray, R_ref_h, R_ref_t) -> tuple[np.ndarray, np.ndarray]:
    tilts = np.asarray(tilts, dtype=float).reshape(-1, 4)
    return tilt_to_axis(tilts[:, :2], R_ref_h), tilt_to_axis(tilts[:, 2:], R_ref_t)


def into_hemisphere(z: np.ndarray, toward: np.ndarray) -> np.ndarray:
    """The axis ``z`` (a line; shape (3,) or (n, 3)) as the vector in the hemisphere of the
    direction ``toward`` (3,): ``z``, or ``-z`` where ``z · toward < 0``.

    Which of a line's two vectors a search or a fit reports must not depend on the route it took
    (a polish can end beyond the equator of the tilt disc: a tilt longer than π/2, the same line,
    the other vector), so that the facts that depend on the sign (θ2 = π − θ2 under a flip) are
    the same on every machine (docs/reproducibility.md).
    """
    z = np.asarray(z, dtype=float)
    s = np.where(z @ np.asarray(toward, dtype=float) < 0, -1.0, 1.0)
    return z * (s[..., None] if z.ndim > 1 else s)


def line_of_tilt(tilt: np.ndarray, R_ref: np.ndarray) -> np.ndarray:
    """The axis of a tilt (shape (2,) or (n, 2)) as :func:`tilt_to_axis` gives it, in the
    hemisphere of the reference direction (the third column of ``R_ref``): how searches report
    their axes."""
    return into_hemisphere(tilt_to_axis(tilt, R_ref), np.asarray(R_ref, dtype=float)[:, 2])


def apart(lines: Sequence[np.ndarray], order, min_angle: float,
          k: int | None = None) -> list[int]:
    """Indices taken greedily from ``order``, each more than ``min_angle`` (radians) from every
    index already taken on at least one of ``lines``; at most ``k``.

    Parameters
    ----------
    lines : sequence of ndarray, shape (n, 3)
        The candidates' axes, one array per axis (e.g. ``(zh, zt)``); sign-free (lines).
    order : iterable of int
        The candidates in the order they are taken (best first).
    min_angle : float
        Radians.
    k : int, optional
        Most indices taken.
    """
    chosen: list[int] = []
    for i in order:
        if all(any(np.deg2rad(line_angle_deg(z[j], z[i])) > min_angle for z in lines)
               for j in chosen):
            chosen.append(int(i))
            if len(chosen) == k:
                break
    return chosen


def _apart(tilts, order, R_ref_h, R_ref_t, min_angle: float, k: int | None = None) -> list[int]:
    """:func:`apart` of candidate tilts (4-D rows), on either axis."""
    return apart(_axes_of(tilts, R_ref_h, R_ref_t), order, min_angle, k)


def _distinct(tilts, costs, R_ref_h, R_ref_t, k: int, min_angle: float) -> list[int]:
    """Indices of the ``k`` best candidates that are pairwise ``min_angle`` apart (either axis)."""
    order = np.argsort(costs, kind="stable")
    return _apart(tilts, order[np.isfinite(costs[order])], R_ref_h, R_ref_t, min_angle, k)


BASIN_ANGLE = np.deg2rad(2.0)  # polished optima closer than this on both axes are one basin


def _global_search(f, coarse, rng, R_ref_h, R_ref_t, *, grid, polish, tol_x, tol_f,
                   max_evals) -> tuple[list[Restart], np.ndarray]:
    th = hemisphere_tilts(grid, rng)
    tt = hemisphere_tilts(grid, rng)
    pairs = np.hstack([np.repeat(th, grid, axis=0), np.tile(tt, (grid, 1))])
    costs = coarse.batch(pairs)
    spacing = float(np.sqrt(2 * np.pi / grid))
    cells = _distinct(pairs, costs, R_ref_h, R_ref_t, polish, 1.5 * spacing)
    runs = [polish_tilt(f, pairs[i], spacing / 2, tol_x=tol_x, tol_f=tol_f, max_evals=max_evals)
            for i in cells]
    return runs, pairs


#: Restarts of a polish: Nelder–Mead stalls on the kinks of the range terms, and a fresh simplex
#: at the point it stopped at lets it move on along the kink.
POLISH_ROUNDS = 2
POLISH_RESTART_STEP = 0.05
#: Step of a warm polish from a known answer (a fit's optimum, a joint search's), radians of tilt.
WARM_STEP = 0.05


def polish_tilt(f, x0, step, *, tol_x, tol_f, max_evals) -> Restart:
    """Nelder–Mead from the tilt ``x0`` (shape (4,), radians) with an initial simplex of edge
    ``step``, restarted once from where it stopped if that improved the cost (POLISH_ROUNDS);
    ``f`` maps a tilt to the cost. Returns the :class:`Restart` (start, best tilt, cost)."""
    x, fx, n_evals, ok = np.asarray(x0, dtype=float), np.inf, 0, True
    for _ in range(POLISH_ROUNDS):
        res = _nelder_mead(f, x, tol_x=tol_x, tol_f=tol_f, max_evals=max_evals, step=step)
        n_evals += int(res.nfev)
        ok = bool(res.success)
        improved = float(res.fun) < fx - tol_f
        if float(res.fun) < fx:
            x, fx = np.asarray(res.x), float(res.fun)
        if not improved:
            break
        step = POLISH_RESTART_STEP
    return Restart(np.asarray(x0, dtype=float), x, fx, n_evals, ok)


#: The robust cost's global search (docs/robust.md): the covering ranks the cells by the robust
#: cost without its Huber steps (an ordinary location fit; a third of the evaluation), the
#: distinct best cells are polished on the subsample by the robust cost to these tolerances
#: (radians of tilt, cost), and only the ROBUST_FINALISTS best distinct optima of those are
#: polished on all samples.
ROBUST_SUBSAMPLE_TOL = (1e-4, 1e-6)
ROBUST_FINALISTS = 2


def _robust_global_search(f, motion, make, rng, R_ref_h, R_ref_t,
                          opts: SearchOptions) -> tuple[list[Restart], np.ndarray]:
    """The global search of the robust cost: ``f`` is its objective on all samples, ``make(m,
    options)`` builds it on a motion ``m`` with :class:`RobustOptions` ``options``.

    One restart per polished cell: the finalists' polish on all samples (from their subsample
    optimum, with the cell-sized simplex of the first polish); the others' subsample optimum
    with its cost on all samples. When no finalist is admissible on all samples, every cell is
    polished there.
    """
    grid = opts.grid_per_axis
    sub = motion.subsample(opts.coarse_samples)
    cover = make(sub, RobustOptions(iterations=0))
    g = make(sub, None)
    th = hemisphere_tilts(grid, rng)
    tt = hemisphere_tilts(grid, rng)
    pairs = np.hstack([np.repeat(th, grid, axis=0), np.tile(tt, (grid, 1))])
    costs = cover.batch(pairs)
    spacing = float(np.sqrt(2 * np.pi / grid))
    cells = _distinct(pairs, costs, R_ref_h, R_ref_t, opts.polish, 1.5 * spacing)
    tol_x = max(ROBUST_SUBSAMPLE_TOL[0], float(opts.tol_x or 0.0))
    tol_f = max(ROBUST_SUBSAMPLE_TOL[1], float(opts.tol_f or 0.0))
    first = [polish_tilt(g, pairs[i], spacing / 2, tol_x=tol_x, tol_f=tol_f,
                         max_evals=opts.max_evals) for i in cells]
    order = np.argsort([r.cost for r in first], kind="stable")
    tilts = np.array([r.tilt for r in first])
    runs: list[Restart | None] = [None] * len(first)

    def on_all(j: int) -> Restart:
        r = first[j]
        p = polish_tilt(f, r.tilt, spacing / 2, tol_x=opts.tol_x, tol_f=opts.tol_f,
                        max_evals=opts.max_evals)
        return Restart(r.start, p.tilt, p.cost, r.n_evals + p.n_evals, p.converged)

    finalists = _apart(tilts, order, R_ref_h, R_ref_t, BASIN_ANGLE, ROBUST_FINALISTS)
    for j in finalists:
        runs[j] = on_all(j)
    if all(r is None or r.cost >= INFEASIBLE for r in runs):
        for j in range(len(first)):
            if runs[j] is None:
                runs[j] = on_all(j)
    out = [r if r is not None else
           Restart(first[j].start, first[j].tilt, float(f(first[j].tilt)), first[j].n_evals,
                   first[j].converged) for j, r in enumerate(runs)]
    return out, pairs


def _basins(runs: list[Restart], best: float, R_ref_h, R_ref_t, rel: float = 0.01) -> int:
    """Distinct optima (more than BASIN_ANGLE apart) with a cost within ``rel`` of the best."""
    good = [r for r in runs if r.cost <= best + rel * abs(best)]
    tilts = np.array([r.tilt for r in good])
    return len(_apart(tilts, range(len(good)), R_ref_h, R_ref_t, BASIN_ANGLE))


def feasibility_of(motion: RelativeMotion, zh: np.ndarray, zt: np.ndarray) -> Feasibility:
    """Arcs, mode-centred ranges and θ2 extremes of a candidate on all samples (by the kernel)."""
    from cmcfit.fitting.kernels import cost_terms

    t = cost_terms(motion, zh, zt, Weights())
    return Feasibility(fe_arc=t["fe_arc"], aa_arc=t["aa_arc"], fe_mode_range=t["fe_mode_range"],
                       aa_mode_range=t["aa_mode_range"], theta2_min=t["t2_min"],
                       theta2_max=t["t2_max"])


def _why(f: Feasibility, viol: dict, adm: Admissible) -> str:
    """One sentence: why a literal minimum is not admissible."""
    deg = np.rad2deg
    parts = []
    for key, name, mode, arc in (("fe_range", "FE", f.fe_mode_range, f.fe_arc),
                                 ("aa_range", "AA", f.aa_mode_range, f.aa_arc)):
        if key in viol:
            parts.append(f"its {name} range is {deg(mode):.1f}° as the published cost measures it"
                         f" (shortest arc {deg(arc):.1f}°), above {adm.max_range_deg:g}°")
        elif abs(mode - arc) > 1e-9:
            parts.append(f"its {name} range reads {deg(mode):.1f}° mode-centred where the samples"
                         f" span {deg(arc):.1f}°")
    if "theta2_low" in viol:
        parts.append(f"θ2 comes within {deg(f.theta2_min):.1f}° of 0° (margin "
                     f"{adm.singularity_margin_deg:g}°)")
    if "theta2_high" in viol:
        parts.append(f"θ2 comes within {180 - deg(f.theta2_max):.1f}° of 180° (margin "
                     f"{adm.singularity_margin_deg:g}°)")
    if not parts:
        return "admissible, but its published cost uses a different range than the shortest arc"
    return "; ".join(parts)


#: Distinct best cells of the covering (by the literal cost) the literal minimum is polished from.
LITERAL_CELLS = 2


def _literal_minimum(motion, f, coarse, best: Restart, best_cost: float, R_ref_h, R_ref_t,
                     w: Weights | KernelWeights, method: str, adm: Admissible, spacing: float,
                     pairs: np.ndarray | None) -> tuple[LiteralMinimum | None, list[Restart]]:
    """Polish the literal cost from the best literal cells of the covering, the best literal
    candidate the polishes saw and the search's answer; returns the literal minimum if below
    ``best_cost`` (the answer's cost) and any polished point that turned out admissible and
    better than the answer (to be added to the search's runs)."""
    from cmcfit.fitting.kernels import TiltObjective

    lit = TiltObjective(motion, R_ref_h, R_ref_t, w, method, literal=True)
    starts = []
    if coarse is not None and coarse.last_literal is not None and pairs is not None:
        for i in _distinct(pairs, coarse.last_literal, R_ref_h, R_ref_t, LITERAL_CELLS,
                           1.5 * spacing):
            starts.append((pairs[i], spacing / 2))
    elif coarse is not None and coarse.best_literal_tilt is not None:
        starts.append((coarse.best_literal_tilt, spacing / 2))
    if f.best_literal_tilt is not None:
        starts.append((f.best_literal_tilt, POLISH_RESTART_STEP))
    starts.append((best.tilt, POLISH_RESTART_STEP))
    runs = [polish_tilt(lit, x0, step, tol_x=1e-6, tol_f=1e-9, max_evals=2000) for x0, step in starts]
    found = min(runs, key=lambda r: r.cost)
    extra = []
    again = f(found.tilt)
    if again < best.cost:
        extra.append(Restart(found.start, found.tilt, again, found.n_evals, found.converged))
    if not found.cost < best_cost - 1e-9 * max(1.0, abs(best_cost)):
        return None, extra
    zh = line_of_tilt(found.tilt[:2], R_ref_h)
    zt = line_of_tilt(found.tilt[2:], R_ref_t)
    fz = feasibility_of(motion, zh, zt)
    viol = {k: float(np.rad2deg(v)) for k, v in fz.violations(adm).items()}
    return LiteralMinimum(cost=found.cost, zh=zh, zt=zt, rom_deg=fz.rom(mode_centred=True),
                          feasibility=fz,
                          violations=viol, below_by=float(best_cost - found.cost),
                          reason=_why(fz, viol, adm)), extra


def _optima(runs: list[Restart], R_ref_h, R_ref_t, admissible: bool) -> tuple[Optimum, ...]:
    good = sorted((r for r in runs if np.isfinite(r.cost) and r.cost < BAD_COST
                   and not (admissible and r.cost >= INFEASIBLE)), key=lambda r: r.cost)
    if not good:
        return ()
    tilts = np.array([r.tilt for r in good])
    keep = _apart(tilts, range(len(good)), R_ref_h, R_ref_t, BASIN_ANGLE)
    zh, zt = line_of_tilt(tilts[keep, :2], R_ref_h), line_of_tilt(tilts[keep, 2:], R_ref_t)
    return tuple(Optimum(good[i].cost, zh[j], zt[j]) for j, i in enumerate(keep))


def _plain_cost(motion, tilt, R_ref_h, R_ref_t, w: Weights | KernelWeights,
                method: str) -> float:
    """The method's cost (shortest-arc ranges, no constraint) at a tilt."""
    from cmcfit.fitting.kernels import costs_of

    axes = np.concatenate([tilt_to_axis(tilt[:2], R_ref_h), tilt_to_axis(tilt[2:], R_ref_t)])
    return float(costs_of(motion, axes[None], w, method)[0])


class RobustTiltObjective:
    """The robust anatomy cost (docs/robust.md) as a search objective of the 4-D tilt, with the
    interface of :class:`cmcfit.fitting.kernels.TiltObjective`.

    By default the compiled kernel (:class:`cmcfit.fitting.kernels.RobustTiltKernel`) evaluates
    it; ``compiled=False`` runs the numpy reference (:func:`cmcfit.fitting.costs.robust_terms`),
    which it equals to 1e-9 (tests/test_robust.py).

    With an enabled :class:`Admissible`, a candidate whose trimmed facts (trimmed FE and AA arcs,
    the ``trim`` quantiles of θ2) lie outside the set gets ``INFEASIBLE`` plus its violation, as
    for the plain cost. There is no literal problem for this cost: ``best_literal_tilt`` and
    ``last_literal`` stay None.
    """

    def __init__(self, motion, R_ref_h, R_ref_t, weights, admissible=None,
                 options: RobustOptions | None = None, *, compiled: bool = True) -> None:
        self.motion = motion
        self.R_ref_h = np.asarray(R_ref_h, dtype=float)
        self.R_ref_t = np.asarray(R_ref_t, dtype=float)
        self.weights = weights
        self.admissible = admissible or Admissible(enabled=False)
        self.options = options or RobustOptions()
        self.n_evals = 0
        self.best_literal = np.inf
        self.best_literal_tilt: np.ndarray | None = None
        self.last_literal: np.ndarray | None = None
        self._kernel = None
        if compiled:
            from cmcfit.fitting.kernels import RobustTiltKernel

            self._kernel = RobustTiltKernel(motion, self.R_ref_h, self.R_ref_t, weights,
                                            self.admissible, self.options)

    def _one(self, tilt: np.ndarray) -> float:
        zh = tilt_to_axis(tilt[:2], self.R_ref_h)
        zt = tilt_to_axis(tilt[2:], self.R_ref_t)
        try:
            t = robust_terms(self.motion, zh, zt, self.weights, self.options)
        except (FloatingPointError, np.linalg.LinAlgError, ValueError):
            return BAD_COST
        v = robust_violation(t, self.admissible)
        if v > 0:
            return INFEASIBLE + v
        return float(t["total"]) if np.isfinite(t["total"]) else BAD_COST

    def batch(self, tilts: np.ndarray) -> np.ndarray:
        tilts = np.asarray(tilts, dtype=float).reshape(-1, 4)
        self.n_evals += tilts.shape[0]
        if self._kernel is not None:
            return self._kernel.batch(tilts)
        return np.array([self._one(t) for t in tilts])

    def __call__(self, tilt: np.ndarray) -> float:
        return float(self.batch(tilt)[0])


def search_axes(
    motion: RelativeMotion,
    *,
    method: Objective = "anatomy",
    weights: Weights | KernelWeights | None = None,
    reference: AxisReference = DEFAULT,
    options: SearchOptions | None = None,
    seed: int = 0,
) -> SearchResult:
    """Find the axis pair that minimises a cost on one data set, over the admissible set.

    Parameters
    ----------
    motion : RelativeMotion
        Prepared data.
    method : {"anatomy", "recon3", "recon2", "anatomy-robust"}
        Cost name, a key of :data:`cmcfit.fitting.costs.COSTS`. ``anatomy-robust`` runs its
        compiled kernel (:class:`RobustTiltObjective`, docs/robust.md) and has no literal
        minimum; its ``global`` search covers with the robust cost without its Huber steps,
        polishes the ``options.polish`` cells on the subsample and the best
        :data:`ROBUST_FINALISTS` of them on all samples (:data:`ROBUST_SUBSAMPLE_TOL`).
    weights : Weights, optional
        Anatomy cost weights.
    reference : AxisReference
        Hemisphere centres of the restarts and of the covering.
    options : SearchOptions, optional
        Which search and its settings (default ``SearchOptions()``, the ``global`` search).
        ``paper``: ``options.restarts`` random Nelder–Mead restarts from one hemisphere with
        ``fminsearch`` tolerances, as published. ``global``: the cost of
        ``options.grid_per_axis``² axis pairs covering both hemispheres is evaluated in one batch
        on a subsample of at most ``options.coarse_samples`` samples; the ``options.polish`` best
        distinct cells are polished by Nelder–Mead on all samples.
    seed : int
        Seed of the restart draws (``paper``) or of the covering's placement (``global``); the
        same seed gives the same result bit for bit.
    admissible : Admissible
        Set in ``options.admissible`` (default ``Admissible()``: ranges as shortest arcs, FE and
        AA ranges at most 180°, θ2 at least 10° from 0° and 180°). ``Admissible(enabled=False)``:
        the literal published problem, bit for bit as before the set existed, and no literal
        minimum search.

    Returns
    -------
    SearchResult

    Raises
    ------
    FitError
        When no candidate has a finite cost, or none is admissible.
    """
    from cmcfit.fitting.kernels import TiltObjective

    if method not in OBJECTIVES:
        raise ValueError(f"Expected `method` in {OBJECTIVES}, got {method!r}")
    opts = options or SearchOptions()
    if opts.kind not in SEARCHES:
        raise ValueError(f"Expected `search` in {SEARCHES}, got {opts.kind!r}")
    w = weights or Weights()
    adm = opts.admissible
    t0 = time.perf_counter()
    R_ref_h = rotation_with_z(reference.fe_hand)
    R_ref_t = rotation_with_z(reference.aa_thumb)
    robust = method == "anatomy-robust"

    def objective(m: RelativeMotion, robust_options: RobustOptions | None = None) -> Any:
        if robust:
            return RobustTiltObjective(m, R_ref_h, R_ref_t, w, adm, robust_options)
        return TiltObjective(m, R_ref_h, R_ref_t, w, method, adm)

    f = objective(motion)
    rng = np.random.default_rng(seed)
    n_coarse = 0
    coarse = None
    pairs = None
    if opts.kind == "paper":
        runs = _paper_search(f, rng, restarts=opts.restarts, tol_x=opts.tol_x, tol_f=opts.tol_f,
                             max_evals=opts.max_evals)
    elif robust:
        runs, pairs = _robust_global_search(f, motion, objective, rng, R_ref_h, R_ref_t, opts)
        n_coarse = int(pairs.shape[0])
    else:
        coarse = objective(motion.subsample(opts.coarse_samples))
        runs, pairs = _global_search(f, coarse, rng, R_ref_h, R_ref_t, grid=opts.grid_per_axis,
                                     polish=opts.polish, tol_x=opts.tol_x, tol_f=opts.tol_f,
                                     max_evals=opts.max_evals)
        n_coarse = int(pairs.shape[0])
    costs = np.array([r.cost for r in runs])
    best = runs[int(np.argmin(costs))]
    if not np.isfinite(best.cost) or best.cost >= BAD_COST:
        raise FitError(motion.source, "no candidate axes gave a finite cost (degenerate motion)")
    literal = None
    t_lit = 0.0
    cost = best.cost
    if adm.enabled and robust and best.cost >= INFEASIBLE:
        log.info("%s: no admissible axes found for the robust cost; the answer is the least "
                    "inadmissible candidate", motion.source)
        cost = f.__class__(motion, R_ref_h, R_ref_t, w, Admissible(enabled=False))(best.tilt)
    elif adm.enabled and not robust:
        t1 = time.perf_counter()
        inadmissible = best.cost >= INFEASIBLE
        if inadmissible:
            cost = _plain_cost(motion, best.tilt, R_ref_h, R_ref_t, w, method)
            # the verdict says it (inadmissible): a log record would repeat the reason
            log.info("%s: no admissible axes found; the answer is the least inadmissible "
                        "candidate (violation %.3g°)", motion.source,
                        np.rad2deg(best.cost - INFEASIBLE))
        literal, extra = _literal_minimum(motion, f, coarse, best, cost, R_ref_h, R_ref_t, w,
                                          method, adm, float(np.sqrt(2 * np.pi / opts.grid_per_axis)),
                                          pairs)
        t_lit = time.perf_counter() - t1
        if extra and opts.kind == "global":  # the published search keeps its own restarts
            runs = runs + extra
            costs = np.array([r.cost for r in runs])
            best = runs[int(np.argmin(costs))]
            cost = best.cost
            if literal is not None and literal.cost >= cost:
                literal = None
    zh_best = line_of_tilt(best.tilt[:2], R_ref_h)
    zt_best = line_of_tilt(best.tilt[2:], R_ref_t)
    return SearchResult(
        zh=zh_best,
        zt=zt_best,
        cost=cost,
        restarts=tuple(runs),
        n_evals=int(f.n_evals),
        n_agree=int(np.sum(costs <= best.cost + AGREE_TOL)),
        search=opts.kind,
        seed=int(seed),
        n_coarse=n_coarse,
        n_basins=_basins(runs, best.cost, R_ref_h, R_ref_t),
        elapsed_s=time.perf_counter() - t0,
        admissible=adm,
        feasibility=feasibility_of(motion, zh_best, zt_best),
        optima=_optima(runs, R_ref_h, R_ref_t, adm.enabled),
        literal=literal,
        literal_time_s=t_lit,
    )
