"""The compiled Nelder–Mead loop against scipy.optimize's Nelder–Mead, bit for bit.

A polish by :meth:`cmcfit.fitting.kernels.TiltObjective.nelder_mead` must visit the points
scipy's would: the same answer, cost, evaluation count, convergence flag and lowest literal cost
seen. The cases cover the default and the edge-``step`` simplices, every compiled method with
and without the admissible set, the literal objective, the 2-D AA polish of the hybrid
estimator, evaluation budgets that run out in the middle of an iteration (a shrink, an
expansion), and equal costs at convergence, where numpy's sort order decides.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from cmcfit.fitting import kernels
from cmcfit.fitting.costs import Admissible
from cmcfit.fitting.hybrid import _FixedFE
from cmcfit.fitting.motion import relative_motion
from cmcfit.fitting.search import _initial_simplex, _nelder_mead, search_axes
from cmcfit.options import Weights
from cmcfit.simulate import PhantomOptions, random_hand, simulate_repetition


@pytest.fixture(scope="module")
def motion():
    rng = np.random.default_rng(7)
    hand = random_hand(rng)
    trial, _ = simulate_repetition(hand, rng, PhantomOptions(n_samples=600), source="nm")
    return relative_motion(trial.markers[:, :6], source="nm")


def _pair(motion, method="anatomy", adm=True, literal=False):
    make = lambda: kernels.TiltObjective(
        motion, np.eye(3), np.eye(3), Weights(), method, Admissible() if adm else None,
        literal=literal)
    return make(), make()


def _scipy(f, x0, sim, step, tol_x, tol_f, max_evals):
    options = {"xatol": tol_x, "fatol": tol_f, "maxiter": max_evals, "maxfev": max_evals}
    if step is not None:
        options["initial_simplex"] = sim
    return minimize(f, x0, method="Nelder-Mead", options=options)


def _assert_same(a, b, r1, r2):
    assert r1 is not None
    assert np.array_equal(r1.x, r2.x)
    assert r1.fun == r2.fun
    assert r1.nfev == r2.nfev
    assert r1.success == bool(r2.success)
    assert a.n_evals == b.n_evals
    assert a.best_literal == b.best_literal
    assert np.array_equal(a.best_literal_tilt, b.best_literal_tilt)


CASES = [
    ("anatomy", True, False, 0.3, 400),
    ("anatomy", True, True, 0.05, 400),
    ("anatomy", False, False, None, 400),
    ("recon3", True, False, 0.3, 400),
    ("recon3", False, True, 0.6, 400),
    ("recon2", True, False, 0.3, 400),
    ("recon2", False, False, None, 400),
    ("anatomy", True, False, 0.3, 7),  # the budget runs out inside the first iterations
    ("anatomy", True, False, 0.3, 23),
    ("recon3", True, False, 0.6, 41),
]


@pytest.mark.parametrize(("method", "adm", "literal", "step", "max_evals"), CASES)
def test_polish_equals_scipy(motion, method, adm, literal, step, max_evals):
    for seed in range(3):
        x0 = np.random.default_rng(seed).uniform(-1.2, 1.2, 4)
        sim = _initial_simplex(x0, step)
        a, b = _pair(motion, method, adm, literal)
        r1 = a.nelder_mead(sim, tol_x=1e-6, tol_f=1e-9, max_evals=max_evals)
        r2 = _scipy(b, x0, sim, step, 1e-6, 1e-9, max_evals)
        _assert_same(a, b, r1, r2)


def test_equal_costs_at_convergence_follow_numpy(motion):
    """recon3 near its optimum: the costs of different vertices agree to the last bit, and the
    order numpy's argsort gives them decides the next step."""
    a, b = _pair(motion, "recon3")
    x0 = np.random.default_rng(0).uniform(-1.2, 1.2, 4)
    vals = []

    def f(x):
        v = b(x)
        vals.append(v)
        return v

    sim = _initial_simplex(x0, 0.3)
    r2 = _scipy(f, x0, sim, 0.3, 1e-6, 1e-9, 400)
    assert len(vals) > len(set(vals))  # the case is there: some costs repeat exactly
    r1 = a.nelder_mead(sim, tol_x=1e-6, tol_f=1e-9, max_evals=400)
    _assert_same(a, b, r1, r2)


def test_aa_polish_with_the_fe_tilt_held(motion):
    fe = np.array([0.2, -0.1])
    a, b = _pair(motion, "recon2")
    fa, fb = _FixedFE(a, fe), _FixedFE(b, fe)
    x0 = np.array([0.4, 0.3])
    sim = _initial_simplex(x0, 0.2)
    r1 = fa.nelder_mead(sim, tol_x=1e-6, tol_f=1e-9, max_evals=400)
    r2 = _scipy(fb, x0, sim, 0.2, 1e-6, 1e-9, 400)
    _assert_same(a, b, r1, r2)


def test_objectives_without_a_loop_use_scipy(motion):
    """The robust objective has no compiled loop: the search falls back to scipy."""
    f = kernels.TiltObjective(motion, np.eye(3), np.eye(3), Weights(), "anatomy-robust",
                              Admissible())
    assert f.nelder_mead(_initial_simplex(np.zeros(4), 0.3), tol_x=1e-3, tol_f=1e-3,
                         max_evals=10) is None
    res = _nelder_mead(f, np.full(4, 0.1), tol_x=1e-3, tol_f=1e-3, max_evals=10, step=0.3)
    assert res.nfev == 10
    assert type(res).__name__ == "OptimizeResult"


@pytest.mark.parametrize("kind", ["global", "paper"])
def test_search_unchanged(motion, kind, monkeypatch):
    """A whole search with the compiled loop gives the search of scipy's loop."""
    from cmcfit.options import SearchOptions

    opts = SearchOptions(kind=kind, restarts=3) if kind == "paper" else SearchOptions(
        kind=kind, grid_per_axis=60, polish=3)
    fast = search_axes(motion, options=opts, seed=2)
    monkeypatch.setattr(kernels.TiltObjective, "nelder_mead", None)
    slow = search_axes(motion, options=opts, seed=2)
    assert fast.cost == slow.cost
    assert np.array_equal(fast.zh, slow.zh) and np.array_equal(fast.zt, slow.zt)
    assert fast.n_evals == slow.n_evals
    assert [r.cost for r in fast.restarts] == [r.cost for r in slow.restarts]
    assert (fast.literal is None) == (slow.literal is None)
    if fast.literal is not None:
        assert fast.literal.cost == slow.literal.cost
