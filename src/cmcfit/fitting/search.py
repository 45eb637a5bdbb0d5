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
seed (benchmarks/bench_search.py measures it).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from cmcfit.errors import FitError
from cmcfit.joint import rotation_with_z
from cmcfit.names import BAD_COST, METHODS, OBJECTIVES, SEARCHES, Objective, SearchKind
from cmcfit.presets import DEFAULT, AxisReference

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.fitting.costs import Weights
    from cmcfit.fitting.motion import RelativeMotion

__all__ = [
    "AGREE_TOL",
    "METHODS",
    "SEARCHES",
    "Restart",
    "SearchOptions",
    "SearchResult",
    "axis_to_tilt",
    "hemisphere_tilts",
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

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Restart:
        """Inverse of :meth:`to_dict`."""
        return cls(start=np.asarray(data["start"], dtype=float),
                   tilt=np.asarray(data["tilt"], dtype=float), cost=_float(data["cost"]),
                   n_evals=int(data["evaluations"]), converged=bool(data["converged"]))


def _float(v: Any) -> float:
    """A JSON number back to float (a model file writes NaN and infinities as null)."""
    return float("nan") if v is None else float(v)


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
        Restarts (or polished cells) within ``AGREE_TOL`` of the best cost.
    search : str
        Which search ran.
    seed : int
    n_coarse : int
        Candidates of the ``global`` search's covering (on the subsample).
    n_basins : int
        Distinct optima found within 1 % of the best cost.
    """

    zh: np.ndarray
    zt: np.ndarray
    cost: float
    restarts: tuple[Restart, ...]
    n_evals: int
    n_agree: int
    search: str
    seed: int
    n_coarse: int = 0
    n_basins: int = 1
    elapsed_s: float = field(default=0.0, compare=False)


def _disc(rng: np.random.Generator) -> np.ndarray:
    r = (np.pi / 2) * np.sqrt(rng.random())
    phi = 2 * np.pi * rng.random()
    return np.array([r * np.cos(phi), r * np.sin(phi)])


def _nelder_mead(f, x0, *, tol_x, tol_f, max_evals, step=None):
    from scipy.optimize import minimize  # ~0.2 s to import: paid by a fit, not by `import cmcfit`

    options = {"xatol": tol_x, "fatol": tol_f, "maxiter": max_evals, "maxfev": max_evals}
    if step is not None:
        options["initial_simplex"] = np.vstack([x0, x0 + step * np.eye(len(x0))])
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


def _line_angle(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle between lines (sign-free), radians; u (..., 3), v (3,)."""
    return np.arccos(np.clip(np.abs(u @ v), 0.0, 1.0))


def _axes_of(tilts: np.ndarray, R_ref_h, R_ref_t) -> tuple[np.ndarray, np.ndarray]:
    tilts = np.asarray(tilts, dtype=float).reshape(-1, 4)
    return tilt_to_axis(tilts[:, :2], R_ref_h), tilt_to_axis(tilts[:, 2:], R_ref_t)


def _apart(tilts, order, R_ref_h, R_ref_t, min_angle: float, k: int | None = None) -> list[int]:
    """Indices taken greedily from ``order``, each more than ``min_angle`` (radians, on either
    axis) from every index already taken; at most ``k``."""
    zh, zt = _axes_of(tilts, R_ref_h, R_ref_t)
    chosen: list[int] = []
    for i in order:
        if all(_line_angle(zh[j], zh[i]) > min_angle or _line_angle(zt[j], zt[i]) > min_angle
               for j in chosen):
            chosen.append(int(i))
            if len(chosen) == k:
                break
    return chosen


def _distinct(tilts, costs, R_ref_h, R_ref_t, k: int, min_angle: float) -> list[int]:
    """Indices of the ``k`` best candidates that are pairwise ``min_angle`` apart (either axis)."""
    order = np.argsort(costs, kind="stable")
    return _apart(tilts, order[np.isfinite(costs[order])], R_ref_h, R_ref_t, min_angle, k)


#: Defaults of the global search (measured in benchmarks/bench_search.py).
GLOBAL_GRID = 80  # directions per axis, 80² pairs
GLOBAL_SUBSAMPLE = 750  # samples the covering is evaluated on
GLOBAL_POLISH = 6  # distinct cells polished on all samples
BASIN_ANGLE = np.deg2rad(2.0)  # polished optima closer than this on both axes are one basin


def _global_search(f, coarse, rng, R_ref_h, R_ref_t, *, grid, polish, tol_x, tol_f,
                   max_evals) -> tuple[list[Restart], int]:
    th = hemisphere_tilts(grid, rng)
    tt = hemisphere_tilts(grid, rng)
    pairs = np.hstack([np.repeat(th, grid, axis=0), np.tile(tt, (grid, 1))])
    costs = coarse.batch(pairs)
    spacing = float(np.sqrt(2 * np.pi / grid))
    cells = _distinct(pairs, costs, R_ref_h, R_ref_t, polish, 1.5 * spacing)
    runs = [_polish(f, pairs[i], spacing / 2, tol_x=tol_x, tol_f=tol_f, max_evals=max_evals)
            for i in cells]
    return runs, int(pairs.shape[0])


#: Restarts of a polish: Nelder–Mead stalls on the kinks of the range terms, and a fresh simplex
#: at the point it stopped at lets it move on along the kink.
POLISH_ROUNDS = 2
POLISH_RESTART_STEP = 0.05


def _polish(f, x0, step, *, tol_x, tol_f, max_evals) -> Restart:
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


def _basins(runs: list[Restart], best: float, R_ref_h, R_ref_t, rel: float = 0.01) -> int:
    """Distinct optima (more than BASIN_ANGLE apart) with a cost within ``rel`` of the best."""
    good = [r for r in runs if r.cost <= best + rel * abs(best)]
    tilts = np.array([r.tilt for r in good])
    return len(_apart(tilts, range(len(good)), R_ref_h, R_ref_t, BASIN_ANGLE))


@dataclass(frozen=True)
class SearchOptions:
    """How the axis directions are searched: the one record of it, run and written as is.

    The model file's ``optimizer`` section is :meth:`to_dict` (with the search's diagnostics),
    so what is written is what ran.

    Parameters
    ----------
    kind : {"global", "paper", "none"}
        ``global``: cover all axis pairs, polish the best distinct cells; ``paper``: random
        Nelder–Mead restarts as published (Chang & Pollard 2008, §II-E); ``none``: no search (what
        the ``constant`` method records).
    restarts : int
        Random restarts of the ``paper`` search (>= 1).
    grid_per_axis : int
        Directions per axis of the ``global`` covering (``grid_per_axis``² pairs).
    coarse_samples : int
        Most samples the covering is evaluated on (an even subsample).
    polish : int
        Distinct cells of the covering polished on all samples (``global``).
    tol_x, tol_f : float, optional
        Nelder–Mead tolerances (radians of tilt; cost). Default: 1e-4 and 1e-4 (``fminsearch``)
        for ``paper``, 1e-6 and 1e-9 for ``global``.
    max_evals : int, optional
        Evaluations per Nelder–Mead run. Default: 200 · 4 (``fminsearch``) for ``paper``, 2000
        for ``global``.

    The defaults of ``tol_x``, ``tol_f`` and ``max_evals`` are filled in at construction from
    ``kind``; :func:`dataclasses.replace` keeps them, so change ``kind`` by building anew.
    """

    kind: SearchKind = "global"
    restarts: int = 10
    grid_per_axis: int = GLOBAL_GRID
    coarse_samples: int = GLOBAL_SUBSAMPLE
    polish: int = GLOBAL_POLISH
    tol_x: float | None = None
    tol_f: float | None = None
    max_evals: int | None = None

    def __post_init__(self) -> None:
        if self.kind not in (*SEARCHES, "none"):
            raise ValueError(f"Expected `search` in {SEARCHES}, got {self.kind!r}")
        for name in ("restarts", "grid_per_axis", "coarse_samples", "polish"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"Expected `{name}` >= 1, got {getattr(self, name)}")
        defaults = _TOLERANCES.get(self.kind)
        if defaults is not None:
            for name, value in zip(("tol_x", "tol_f", "max_evals"), defaults):
                if getattr(self, name) is None:
                    object.__setattr__(self, name, value)
        for name in ("tol_x", "tol_f", "max_evals"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise ValueError(f"Expected `{name}` > 0, got {v}")

    def to_dict(self) -> dict[str, Any]:
        """The options that the search of this kind uses (model file ``optimizer`` keys)."""
        if self.kind == "none":
            return {"search": "none", "restarts": 0}
        if self.kind == "paper":
            return {"search": "paper", "restarts": int(self.restarts),
                    "tol_x": float(self.tol_x or 0), "tol_f": float(self.tol_f or 0),
                    "max_evals": int(self.max_evals or 0)}
        return {"search": "global", "restarts": int(self.polish),
                "grid_per_axis": int(self.grid_per_axis),
                "coarse_samples": int(self.coarse_samples), "tol_x": float(self.tol_x or 0),
                "tol_f": float(self.tol_f or 0), "max_evals": int(self.max_evals or 0)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SearchOptions:
        """Inverse of :meth:`to_dict` (the keys another kind does not use get their defaults)."""
        kind = data.get("search", "global")
        if kind == "none":
            return cls(kind="none")
        common = {k: data[k] for k in ("tol_x", "tol_f", "max_evals") if k in data}
        if kind == "paper":
            return cls(kind="paper", restarts=int(data.get("restarts", 10)), **common)
        return cls(kind=kind, polish=int(data.get("restarts", GLOBAL_POLISH)),
                   grid_per_axis=int(data.get("grid_per_axis", GLOBAL_GRID)),
                   coarse_samples=int(data.get("coarse_samples", GLOBAL_SUBSAMPLE)), **common)


#: Default (tol_x, tol_f, max_evals) of each search: ``fminsearch``'s for ``paper``.
_TOLERANCES: dict[str, tuple[float, float, int]] = {"paper": (1e-4, 1e-4, 200 * 4),
                                                     "global": (1e-6, 1e-9, 2000)}


def search_axes(
    motion: RelativeMotion,
    *,
    method: Objective = "anatomy",
    weights: Weights | None = None,
    reference: AxisReference = DEFAULT,
    options: SearchOptions | None = None,
    seed: int = 0,
) -> SearchResult:
    """Find the axis pair that minimises a cost on one data set.

    Parameters
    ----------
    motion : RelativeMotion
        Prepared data.
    method : {"anatomy", "recon3", "recon2"}
        Cost name, a key of :data:`cmcfit.fitting.costs.COSTS`.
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

    Returns
    -------
    SearchResult
    """
    from cmcfit.fitting.costs import Weights
    from cmcfit.fitting.kernels import TiltObjective

    if method not in OBJECTIVES:
        raise ValueError(f"Expected `method` in {OBJECTIVES}, got {method!r}")
    opts = options or SearchOptions()
    if opts.kind not in SEARCHES:
        raise ValueError(f"Expected `search` in {SEARCHES}, got {opts.kind!r}")
    w = weights or Weights()
    t0 = time.perf_counter()
    R_ref_h = rotation_with_z(reference.fe_hand)
    R_ref_t = rotation_with_z(reference.aa_thumb)
    f = TiltObjective(motion, R_ref_h, R_ref_t, w, method)
    rng = np.random.default_rng(seed)
    n_coarse = 0
    if opts.kind == "paper":
        runs = _paper_search(f, rng, restarts=opts.restarts, tol_x=opts.tol_x, tol_f=opts.tol_f,
                             max_evals=opts.max_evals)
    else:
        coarse = TiltObjective(motion.subsample(opts.coarse_samples), R_ref_h, R_ref_t, w, method)
        runs, n_coarse = _global_search(f, coarse, rng, R_ref_h, R_ref_t,
                                        grid=opts.grid_per_axis, polish=opts.polish,
                                        tol_x=opts.tol_x, tol_f=opts.tol_f,
                                        max_evals=opts.max_evals)
    costs = np.array([r.cost for r in runs])
    best = runs[int(np.argmin(costs))]
    if not np.isfinite(best.cost) or best.cost >= BAD_COST:
        raise FitError(motion.source, "no candidate axes gave a finite cost (degenerate motion)")
    return SearchResult(
        zh=tilt_to_axis(best.tilt[:2], R_ref_h),
        zt=tilt_to_axis(best.tilt[2:], R_ref_t),
        cost=best.cost,
        restarts=tuple(runs),
        n_evals=int(f.n_evals),
        n_agree=int(np.sum(costs <= best.cost + AGREE_TOL)),
        search=opts.kind,
        seed=int(seed),
        n_coarse=n_coarse,
        n_basins=_basins(runs, best.cost, R_ref_h, R_ref_t),
        elapsed_s=time.perf_counter() - t0,
    )
