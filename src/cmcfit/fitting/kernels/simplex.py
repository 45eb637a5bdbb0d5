"""The compiled Nelder–Mead loop of the searches (:func:`nelder_mead_tilt`): scipy's
non-adaptive method in the same operations, over the anatomy batch kernel."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numba as nb
import numpy as np

from cmcfit.names import BAD_COST

from .anatomy import batch_tilt_costs

#: The Nelder–Mead loop's own arithmetic without fastmath: the operations of scipy.optimize's
#: (non-adaptive, unbounded) Nelder–Mead in the same order, so that a compiled polish visits the
#: same points and ends where scipy's would (tests/test_simplex.py compares them bit for bit).
_JIT_EXACT: dict[str, Any] = {"cache": True, "error_model": "numpy", "nogil": True}


class SimplexResult(NamedTuple):
    """The attributes of a ``scipy.optimize`` result that the search reads."""

    x: np.ndarray
    fun: float
    nfev: int
    success: bool


@nb.njit(cache=True)
def _argsort_like_numpy(fsim):
    """``np.argsort(fsim)`` (equal costs in numpy's order, which its sorting network decides)."""
    with nb.objmode(order="intp[:]"):
        order = np.argsort(fsim)
    return order


@nb.njit(inline="always", **_JIT_EXACT)
def _take_rows(sim, fsim, order) -> None:
    """``sim[:] = sim[order]``, ``fsim[:] = fsim[order]`` as loops (an array assigned to a
    slice would compile numba's shape-mismatch message formatting into the loop)."""
    s0 = sim.copy()
    f0 = fsim.copy()
    for i in range(fsim.shape[0]):
        fsim[i] = f0[order[i]]
        for j in range(sim.shape[1]):
            sim[i, j] = s0[order[i], j]


@nb.njit(inline="always", **_JIT_EXACT)
def _sort_simplex(sim, fsim, times) -> None:
    """Sort the vertices by cost, lowest first, as scipy does (``times`` argsorts in a row):
    an insertion sort when the costs are distinct, numpy's own argsort when two are equal."""
    n = fsim.shape[0]
    order = np.arange(n)
    for i in range(1, n):
        j = i
        while j > 0 and fsim[order[j - 1]] > fsim[order[j]]:
            order[j - 1], order[j] = order[j], order[j - 1]
            j -= 1
    distinct = True
    for i in range(1, n):
        if not fsim[order[i - 1]] < fsim[order[i]]:
            distinct = False
    for t in range(times if not distinct else 1):
        if not distinct:
            order = _argsort_like_numpy(fsim)
        _take_rows(sim, fsim, order)


@nb.njit(inline="always", **_JIT_EXACT)
def _simplex_eval(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, x, fixed, R_ref_h, R_ref_t, sigma2,
                  mu_d, sigma_d, method, work, counts, admissible, max_range, margin, tilt, lit,
                  best):
    """What ``TiltObjective.__call__`` gives at ``x`` (the whole tilt, or the AA tilt after the
    FE tilt ``fixed``), non-finite as ``BAD_COST``: :func:`batch_tilt_costs` of one candidate
    (``tilt`` (1, 4) and ``lit`` (1,) scratch); ``best`` = (lowest literal cost, its tilt)
    updated as :meth:`TiltObjective.batch` updates ``best_literal``. Inlined (numba) into the
    loop: the kernel it calls is compiled once, into :func:`batch_tilt_costs`."""
    if x.shape[0] == 4:
        for j in range(4):
            tilt[0, j] = x[j]
    else:
        tilt[0, 0], tilt[0, 1], tilt[0, 2], tilt[0, 3] = fixed[0], fixed[1], x[0], x[1]
    value = batch_tilt_costs(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, tilt, R_ref_h, R_ref_t,
                             sigma2, mu_d, sigma_d, method, work, counts, admissible, max_range,
                             margin, lit, np.empty((0, 15)))[0]
    if lit[0] < best[0]:
        best[0] = lit[0]
        for j in range(4):
            best[1 + j] = tilt[0, j]
    return value if math.isfinite(value) else BAD_COST


@nb.njit(**_JIT_EXACT)
def nelder_mead_tilt(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, sim0, fixed, R_ref_h, R_ref_t,
                     sigma2, mu_d, sigma_d, method, work, counts, admissible, max_range, margin,
                     tol_x, tol_f, max_evals, best):
    """Nelder–Mead over the search objective of :func:`batch_tilt_costs`, in one compiled call.

    The algorithm and its stopping rules are those of ``scipy.optimize.minimize(...,
    method="Nelder-Mead", options={"xatol": tol_x, "fatol": tol_f, "maxiter": max_evals,
    "maxfev": max_evals, "initial_simplex": sim0})`` (reflection 1, expansion 2, contraction
    and shrink 0.5), operation for operation.

    Parameters
    ----------
    sim0 : ndarray, shape (n + 1, n)
        Initial simplex: n = 4 (the whole tilt) or n = 2 (the AA tilt, the FE tilt held at
        ``fixed``).
    fixed : ndarray, shape (2,)
        The FE tilt when n = 2 (unused otherwise).
    best : ndarray, shape (5,)
        In and out: the lowest literal cost seen and its tilt (4,).
    (others as :func:`batch_tilt_costs`)

    Returns
    -------
    x : ndarray, shape (n,)
    fun : float
    nfev : int
    status : int
        0 converged, 1 ``max_evals`` evaluations, 2 ``max_evals`` iterations.
    """
    n = sim0.shape[1]
    sim = sim0.copy()
    fsim = np.full(n + 1, np.inf)
    tilt = np.empty((1, 4))
    lit = np.empty(1)
    xbar = np.empty(n)
    xr = np.empty(n)
    xt = np.empty(n)
    nfev = 0
    for k in range(n + 1):
        if nfev >= max_evals:
            break
        nfev += 1
        fsim[k] = _simplex_eval(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, sim[k], fixed,
                                R_ref_h, R_ref_t, sigma2, mu_d, sigma_d, method, work, counts,
                                admissible, max_range, margin, tilt, lit, best)
    _sort_simplex(sim, fsim, np.int64(2))
    iterations = 1
    while nfev < max_evals and iterations < max_evals:
        dx = 0.0
        df = 0.0
        for i in range(1, n + 1):
            df = max(df, abs(fsim[0] - fsim[i]))
            for j in range(n):
                dx = max(dx, abs(sim[i, j] - sim[0, j]))
        if dx <= tol_x and df <= tol_f:
            break
        for j in range(n):
            xbar[j] = sim[0, j]
        for i in range(1, n):
            for j in range(n):
                xbar[j] = xbar[j] + sim[i, j]
        for j in range(n):
            xbar[j] = xbar[j] / n
            xr[j] = 2.0 * xbar[j] - sim[n, j]
        if nfev >= max_evals:
            break
        nfev += 1
        fxr = _simplex_eval(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, xr, fixed, R_ref_h,
                            R_ref_t, sigma2, mu_d, sigma_d, method, work, counts, admissible,
                            max_range, margin, tilt, lit, best)
        aborted = False
        if fxr < fsim[0]:
            for j in range(n):
                xt[j] = 3.0 * xbar[j] - 2.0 * sim[n, j]
            if nfev >= max_evals:
                aborted = True
            else:
                nfev += 1
                fxe = _simplex_eval(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, xt, fixed,
                                    R_ref_h, R_ref_t, sigma2, mu_d, sigma_d, method, work,
                                    counts, admissible, max_range, margin, tilt, lit, best)
                if fxe < fxr:
                    for j in range(n):
                        sim[n, j] = xt[j]
                    fsim[n] = fxe
                else:
                    for j in range(n):
                        sim[n, j] = xr[j]
                    fsim[n] = fxr
        elif fxr < fsim[n - 1]:
            for j in range(n):
                sim[n, j] = xr[j]
            fsim[n] = fxr
        else:
            outside = fxr < fsim[n]
            for j in range(n):
                if outside:
                    xt[j] = 1.5 * xbar[j] - 0.5 * sim[n, j]
                else:
                    xt[j] = 0.5 * xbar[j] + 0.5 * sim[n, j]
            shrink = False
            if nfev >= max_evals:
                aborted = True
            else:
                nfev += 1
                fxc = _simplex_eval(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, xt, fixed,
                                    R_ref_h, R_ref_t, sigma2, mu_d, sigma_d, method, work,
                                    counts, admissible, max_range, margin, tilt, lit, best)
                if (fxc <= fxr) if outside else (fxc < fsim[n]):
                    for j in range(n):
                        sim[n, j] = xt[j]
                    fsim[n] = fxc
                else:
                    shrink = True
            if shrink:
                for i in range(1, n + 1):
                    for j in range(n):
                        sim[i, j] = sim[0, j] + 0.5 * (sim[i, j] - sim[0, j])
                    if nfev >= max_evals:
                        aborted = True
                        break
                    nfev += 1
                    fsim[i] = _simplex_eval(Rs, Ps, P9, sum_R, sum_p, sum_Rtp, sum_pp, sim[i],
                                            fixed, R_ref_h, R_ref_t, sigma2, mu_d, sigma_d,
                                            method, work, counts, admissible, max_range, margin,
                                            tilt, lit, best)
        if not aborted:
            iterations += 1
        _sort_simplex(sim, fsim, np.int64(1))
    status = 1 if nfev >= max_evals else (2 if iterations >= max_evals else 0)
    return sim[0].copy(), fsim.min(), nfev, status
