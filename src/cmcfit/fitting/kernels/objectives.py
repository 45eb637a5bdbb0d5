"""The Python side of the kernels: the objectives the searches call (:class:`TiltObjective`,
:class:`RobustTiltKernel`), the cost terms of one candidate (:func:`cost_terms`,
:func:`costs_of`, :func:`robust_cost_terms`) and the warm-up that compiles every entry point
(:func:`compile_all`)."""

from __future__ import annotations

import math

import numpy as np

from cmcfit.fitting import kernel_cache
from cmcfit.names import BAD_COST

from ._common import BLOCK, NBINS
from .anatomy import KERNEL_FIELDS, METHOD_CODES, batch_tilt_costs
from .robust import NO_ROBUST_FIELDS, ROBUST_FIELDS, batch_robust_tilt_costs, robust_scratch
from .simplex import SimplexResult, nelder_mead_tilt


def batch_costs(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, axes, sigma2, mu_d, sigma_d, method,
                arc=True) -> np.ndarray:
    """Costs of many candidates in one call (:func:`batch_tilt_costs` of the axes, without a
    constraint).

    Parameters
    ----------
    axes : ndarray, shape (M, 6)
        Rows ``(zh, zt)``: FE axis in the hand TCS, AA axis in the thumb TCS.
    method : int
        A value of :data:`METHOD_CODES`: 0 anatomy cost, 1 3-DOF reconstruction RMS (mm), 2 2-DOF
        reconstruction RMS (mm).
    arc : bool
        Ranges as shortest arcs (True) or mode-centred (False); see :func:`candidate_cost`.
    (others as :func:`candidate_cost`)

    Returns
    -------
    ndarray, shape (M,)
        The cost of each candidate (non-finite costs are returned as they are; no constraint).
    """
    axes = np.ascontiguousarray(axes, dtype=float).reshape(-1, 6)
    # with arc, the admissible branch of the objective with a set that admits everything
    return batch_tilt_costs(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, float(sum_pp), axes, _EYE, _EYE,
                            float(sigma2), float(mu_d), float(sigma_d), int(method),
                            np.empty((7, BLOCK)), np.zeros(NBINS, dtype=np.int64), bool(arc),
                            math.inf, -math.inf, np.empty(axes.shape[0]), _NO_FIELDS)


_EYE = np.eye(3)


#: ``fields`` of :func:`batch_tilt_costs` when they are not wanted.
_NO_FIELDS = np.empty((0, 15))


def motion_arrays(motion) -> tuple:
    """The arrays of a :class:`~cmcfit.fitting.motion.RelativeMotion` the kernels take, in order."""
    return (motion.R_soa, motion.p_sum_soa, motion.p_soa, motion.sum_R, motion.sum_p,
            motion.sum_Rtp, float(motion.sum_pp))


def cost_terms(motion, zh: np.ndarray, zt: np.ndarray, weights, *, two_dof: bool = False,
               arc: bool = True) -> dict:
    """Anatomy cost terms and feasibility facts of one candidate by the kernel.

    Keys are :data:`KERNEL_FIELDS` (ranges and θ2 extremes in radians); ``arc`` as in
    :func:`candidate_cost`.
    """
    ensure_compiled()
    axes = np.concatenate([np.asarray(zh, dtype=float), np.asarray(zt, dtype=float)])[None]
    fields = np.empty((1, len(KERNEL_FIELDS)))
    batch_tilt_costs(*motion_arrays(motion), axes, _EYE, _EYE, *weights.kernel,
                     2 if two_dof else 0,
                     np.empty((7, BLOCK)), np.zeros(NBINS, dtype=np.int64), bool(arc),
                     math.inf, -math.inf, np.empty(1), fields)
    return dict(zip(KERNEL_FIELDS, (float(v) for v in fields[0])))


def costs_of(motion, axes: np.ndarray, weights, method: str = "anatomy", *,
             arc: bool = True) -> np.ndarray:
    """Costs of candidates ``axes`` (M, 6) = rows (zh, zt), by the kernel; shape (M,).

    No constraint is applied (the cross-validation evaluates one repetition's answer on the
    other); ``arc`` chooses the ranges as in :func:`candidate_cost`.
    """
    ensure_compiled()
    axes = np.ascontiguousarray(axes, dtype=float).reshape(-1, 6)
    if method == "anatomy-robust":  # the trimmed arcs whatever ``arc`` says (docs/robust.md)
        return np.array([robust_cost_terms(motion, a[:3], a[3:], weights)["total"]
                         for a in axes])
    Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp = motion_arrays(motion)
    sigma2, mu_d, sigma_d = weights.kernel
    return batch_costs(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, axes, sigma2, mu_d, sigma_d,
                       METHOD_CODES[method], arc)


def _constraint(admissible) -> tuple[bool, float, float]:
    """The batch kernels' constraint arguments: whether the admissible set applies, its largest
    arc and its θ2 margin, radians (an absent or disabled set: ``(False, 0, 0)``)."""
    if admissible is None or not admissible.enabled:
        return False, 0.0, 0.0
    return (True, math.radians(admissible.max_range_deg),
            math.radians(admissible.singularity_margin_deg))


class TiltObjective:
    """A search objective as a function of the 4-D tilt, with its arrays and scratch space bound
    once.

    Parameters
    ----------
    motion : RelativeMotion
    R_ref_h, R_ref_t : ndarray, shape (3, 3)
        Frames whose third columns are the reference directions.
    weights : Weights
    method : {"anatomy", "recon3", "recon2", "anatomy-robust"}
        ``anatomy-robust`` evaluates :class:`RobustTiltKernel` (no literal problem: the literal
        attributes stay None).
    admissible : Admissible, optional
        The admissible set (:class:`cmcfit.fitting.costs.Admissible`); None or disabled: the
        literal published cost, unconstrained.
    literal : bool
        Minimise the literal cost (mode-centred ranges, no constraint) whatever ``admissible``
        says (what the search of the literal minimum uses).

    Calling it with one tilt (4,) gives a float; :meth:`batch` takes (M, 4). ``n_evals`` counts
    every candidate evaluated; ``best_literal`` is the lowest literal cost seen and
    ``best_literal_tilt`` where (None before any evaluation); ``last_literal`` holds the literal
    costs of the last batch of more than one candidate (a covering).
    """

    def __init__(self, motion, R_ref_h, R_ref_t, weights, method: str = "anatomy",
                 admissible=None, *, literal: bool = False) -> None:
        ensure_compiled()
        self.robust = (RobustTiltKernel(motion, R_ref_h, R_ref_t, weights, admissible)
                       if method == "anatomy-robust" else None)
        if self.robust is not None:
            method = "anatomy"  # the fields below are unused
        self.arrays = motion_arrays(motion)
        self.R_ref_h = np.ascontiguousarray(R_ref_h, dtype=float)
        self.R_ref_t = np.ascontiguousarray(R_ref_t, dtype=float)
        on = bool(admissible is not None and admissible.enabled and not literal)
        self.admissible = on
        self.params = (*weights.kernel, METHOD_CODES[method])
        self.constraint = _constraint(admissible if on else None)
        self.work = np.empty((7, BLOCK))
        self.counts = np.zeros(NBINS, dtype=np.int64)
        self.n_evals = 0
        self.best_literal = math.inf
        self.best_literal_tilt: np.ndarray | None = None
        self.last_literal: np.ndarray | None = None

    def batch(self, tilts: np.ndarray) -> np.ndarray:
        tilts = np.ascontiguousarray(tilts, dtype=float).reshape(-1, 4)
        self.n_evals += tilts.shape[0]
        if self.robust is not None:
            return self.robust.batch(tilts)
        lit = np.empty(tilts.shape[0])
        out = batch_tilt_costs(*self.arrays, tilts, self.R_ref_h, self.R_ref_t, *self.params,
                               self.work, self.counts, *self.constraint, lit, _NO_FIELDS)
        if lit.shape[0] > 1:
            self.last_literal = lit
        i = 0 if lit.shape[0] == 1 else int(np.argmin(np.where(np.isfinite(lit), lit, np.inf)))
        if lit[i] < self.best_literal:
            self.best_literal = float(lit[i])
            self.best_literal_tilt = tilts[i].copy()
        return out

    def __call__(self, tilt: np.ndarray) -> float:
        v = float(self.batch(tilt)[0])
        return v if math.isfinite(v) else BAD_COST

    def nelder_mead(self, sim: np.ndarray, *, tol_x: float, tol_f: float, max_evals: int,
                    fixed: np.ndarray | None = None) -> SimplexResult | None:
        """Nelder–Mead from the simplex ``sim`` ((n + 1, n); n = 4, or n = 2 for the AA tilt
        with the FE tilt held at ``fixed``) in one compiled call (:func:`nelder_mead_tilt`):
        the points, the answer, ``n_evals`` and ``best_literal`` of scipy's Nelder–Mead over
        this objective. None for the robust cost (no compiled loop: the caller runs scipy).
        """
        if self.robust is not None:
            return None
        best = np.full(5, np.nan)
        best[0] = self.best_literal
        if self.best_literal_tilt is not None:
            best[1:] = self.best_literal_tilt
        hold = np.zeros(2) if fixed is None else np.ascontiguousarray(fixed, dtype=float)
        x, fun, nfev, status = nelder_mead_tilt(
            *self.arrays, np.ascontiguousarray(sim, dtype=float), hold, self.R_ref_h,
            self.R_ref_t, *self.params, self.work, self.counts, *self.constraint, float(tol_x),
            float(tol_f), int(max_evals), best)
        self.n_evals += int(nfev)
        if best[0] < self.best_literal:
            self.best_literal = float(best[0])
            self.best_literal_tilt = best[1:].copy()
        return SimplexResult(x, float(fun), int(nfev), status == 0)


def _robust_params(weights, options) -> tuple:
    from cmcfit.fitting.costs import RobustOptions
    from cmcfit.options import Weights

    weights = weights or Weights()
    o = options or RobustOptions()
    return (*weights.kernel, float(o.trim), float(1 - o.trim), o.scale == "mad",
            float(o.huber_k), int(o.iterations))


def robust_cost_terms(motion, zh: np.ndarray, zt: np.ndarray, weights, options=None) -> dict:
    """Robust anatomy cost terms of one candidate by the kernel; the keys of
    :func:`cmcfit.fitting.costs.robust_terms` (``theta2_min``/``theta2_max``: the trimmed
    quantiles of θ2)."""
    ensure_compiled()
    axes = np.concatenate([_unit(zh), _unit(zt)])[None]
    fields = np.empty((1, len(ROBUST_FIELDS)))
    batch_robust_tilt_costs(*_robust_arrays(motion), axes, _EYE, _EYE,
                            *_robust_params(weights, options), False, 0.0, 0.0,
                            *robust_scratch(motion.n), fields)
    return dict(zip(ROBUST_FIELDS, (float(v) for v in fields[0])))


def _robust_arrays(motion) -> tuple:
    return (motion.R_soa, motion.p_sum_soa, motion.p_soa, motion.sum_R, motion.sum_p,
            motion.sum_Rtp)


def _unit(z) -> np.ndarray:
    z = np.asarray(z, dtype=float)
    return np.ascontiguousarray(z / np.linalg.norm(z))


class RobustTiltKernel:
    """The robust anatomy cost as a search objective of the 4-D tilt (the compiled form of
    :class:`cmcfit.fitting.search.RobustTiltObjective`; same interface as
    :class:`TiltObjective`, no literal problem).

    Parameters
    ----------
    motion : RelativeMotion
    R_ref_h, R_ref_t : ndarray, shape (3, 3)
    weights : Weights
    admissible : Admissible, optional
        Enabled: candidates whose trimmed facts lie outside the set rank above every admissible
        one (``INFEASIBLE`` plus the violation).
    options : RobustOptions, optional
    """

    def __init__(self, motion, R_ref_h, R_ref_t, weights, admissible=None, options=None) -> None:
        ensure_compiled()
        self.arrays = _robust_arrays(motion)
        self.R_ref_h = np.ascontiguousarray(R_ref_h, dtype=float)
        self.R_ref_t = np.ascontiguousarray(R_ref_t, dtype=float)
        self.params = _robust_params(weights, options)
        self.constraint = _constraint(admissible)
        self.scratch = robust_scratch(motion.n)
        self.n_evals = 0
        self.best_literal = math.inf
        self.best_literal_tilt: np.ndarray | None = None
        self.last_literal: np.ndarray | None = None

    def batch(self, tilts: np.ndarray) -> np.ndarray:
        tilts = np.ascontiguousarray(tilts, dtype=float).reshape(-1, 4)
        self.n_evals += tilts.shape[0]
        return batch_robust_tilt_costs(*self.arrays, tilts, self.R_ref_h, self.R_ref_t,
                                       *self.params, *self.constraint, *self.scratch,
                                       NO_ROBUST_FIELDS)

    def __call__(self, tilt: np.ndarray) -> float:
        return float(self.batch(tilt)[0])


def _tiny_motion():
    from cmcfit.fitting.motion import RelativeMotion

    k = np.arange(60.0)
    a = 0.02 * k
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((60, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    p = np.stack([np.stack([c, s, 0 * k], -1) * (10.0 + i) for i in range(3)], axis=1)
    return RelativeMotion.from_arrays(R, p + np.array([1.0, 2.0, 3.0]))


def _entry_calls() -> dict:
    """Per kernel entry point, a call of it with every specialization the library uses."""
    from cmcfit.fitting.costs import Admissible
    from cmcfit.options import Weights

    m = _tiny_motion()
    sub = m.subsample(30)
    w = Weights()
    eye = np.eye(3)
    tilts = np.array([[0.1, 0.2, 0.3, 0.4], [0.0, 0.0, 0.0, 0.0]])
    axes = np.array([[0.1, 0.2, 0.97, 0.3, -0.1, 0.9]])
    return {
        "batch_tilt_costs": lambda: [
            TiltObjective(mm, eye, eye, w, method, adm, literal=lit).batch(tilts)
            for mm in (m, sub) for method in METHOD_CODES
            for adm in (None, Admissible()) for lit in (False, True)],
        "batch_costs": lambda: [costs_of(m, axes, w, method, arc=arc)
                                for method in METHOD_CODES for arc in (False, True)],
        "cost_terms": lambda: [cost_terms(m, axes[0, :3], axes[0, 3:], w, two_dof=t, arc=a)
                               for t in (False, True) for a in (False, True)],
        "nelder_mead_tilt": lambda: [
            TiltObjective(m, eye, eye, w, "anatomy", Admissible()).nelder_mead(
                sim, tol_x=1e-3, tol_f=1e-3, max_evals=20, fixed=fixed)
            for sim, fixed in ((np.vstack([tilts[0], tilts[0] + 0.1 * np.eye(4)]), None),
                               (np.vstack([tilts[0, 2:], tilts[0, 2:] + 0.1 * np.eye(2)]),
                                tilts[0, :2]))],
        "batch_robust_tilt_costs": lambda: [
            RobustTiltKernel(mm, eye, eye, w, adm).batch(tilts)
            for mm in (m, sub) for adm in (None, Admissible())],
        "robust_cost_terms": lambda: robust_cost_terms(m, axes[0, :3], axes[0, 3:], w),
    }


#: The entry points a second process compiles on a cold cache (:func:`compile_all`): the robust
#: cost shares no compiled code with the anatomy cost's entry points but the small helpers, and
#: takes about as long to compile.
_SECOND_PROCESS = ("batch_robust_tilt_costs", "robust_cost_terms")


#: How many processes a cold compile may use (``1``: this one alone); the second process gets
#: ``1``, so it never starts another.
COMPILE_PROCESSES_ENV = "CMCFIT_COMPILE_PROCESSES"


def compile_entries(names) -> None:
    """Call the named entry points (:func:`_entry_calls`): what the second process of a cold
    :func:`compile_all` runs (it starts no warm-up of its own, nor a process)."""
    kernel_cache._checked = True
    calls = _entry_calls()
    for name in names:
        calls[name]()


def _compile_processes() -> int:
    """``CMCFIT_COMPILE_PROCESSES`` (default 2; not a positive integer: 1)."""
    import os

    value = os.environ.get(COMPILE_PROCESSES_ENV, "2")
    return int(value) if value.isdigit() and int(value) > 0 else 1


def _start_second_process():
    """A process that compiles the :data:`_SECOND_PROCESS` entry points into the same cache, or
    None when this machine has one core, ``CMCFIT_COMPILE_PROCESSES`` is 1 or the process cannot
    be started. Its environment is this one's (cache folder, ``NUMBA_CPU_NAME``), with this
    package first on its path."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    if min(cores, _compile_processes()) < 2:
        return None
    root = str(Path(__file__).resolve().parents[3])  # the folder holding cmcfit
    env = {**os.environ, COMPILE_PROCESSES_ENV: "1", "PYTHONPATH": os.pathsep.join(
        [root, *filter(None, [os.environ.get("PYTHONPATH")])])}
    code = f"from cmcfit.fitting import kernels; kernels.compile_entries({_SECOND_PROCESS!r})"
    try:
        return subprocess.Popen([sys.executable, "-c", code], env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    except OSError:
        return None


def compile_all() -> dict[str, float]:
    """Call every entry point with every specialization the library uses (compiling them, or
    loading them from the cache); seconds per entry point.

    On a cold cache and a machine with two cores or more, the robust cost's entry points are
    compiled by a second process meanwhile (:func:`_start_second_process`) and then loaded here
    from the cache; whatever that process did not leave there (it failed, or could not start)
    is compiled here as usual.
    """
    import logging
    import time

    helper = None if kernel_cache.is_warm() else _start_second_process()
    entries = {}
    calls = _entry_calls()
    order = [n for n in calls if helper is None or n not in _SECOND_PROCESS]
    for name in [*order, *(n for n in calls if n not in order)]:
        t = time.perf_counter()
        if helper is not None and name in _SECOND_PROCESS:
            _, err = helper.communicate()
            if helper.returncode != 0:
                logging.getLogger(__name__).debug(
                    "the second compiling process failed (%s): %s", helper.returncode,
                    err.decode(errors="replace").strip().splitlines()[-1:])
            helper = None
        calls[name]()
        entries[name] = time.perf_counter() - t
    return entries


def ensure_compiled() -> None:
    """The first kernel call of a process compiles everything when the cache is cold, with
    notice (:func:`cmcfit.fitting.kernel_cache.ensure_compiled`)."""
    kernel_cache.ensure_compiled(_warm_up)


def _warm_up() -> None:
    import time

    t0 = time.perf_counter()
    entries = compile_all()
    kernel_cache.mark_warm(time.perf_counter() - t0, entries)
