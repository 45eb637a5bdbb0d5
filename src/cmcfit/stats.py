"""Population statistics of axis directions and joint ranges.

* :func:`spherical_mean`: the spherical (Karcher) mean of unit vectors by the fixed-point algorithm
  of Buss & Fillmore (ACM TOG 2001): move to the weighted mean of the points' logarithms in the
  tangent plane, until the step is below tolerance.
* Axes are lines: :func:`fold_to_hemisphere` signs them into the hemisphere of a reference first.
* :func:`line_angle_deg`: sign-free angle between axes; :func:`describe`: mean, SD, min, max.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "describe",
    "fold_to_hemisphere",
    "line_angle_deg",
    "mean_interval",
    "spherical_mean",
    "vector_angle_deg",
]


def _unit_rows(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] == 0:
        raise ValueError(f"Expected `vectors` with shape (n, 3), n >= 1, got {v.shape}")
    n = np.linalg.norm(v, axis=1, keepdims=True)
    if not np.all(np.isfinite(v)) or np.any(n == 0):
        raise ValueError("Expected finite, non-zero vectors")
    return v / n


def fold_to_hemisphere(vectors: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Flip each vector into the hemisphere of ``reference`` (dot >= 0); shape (n, 3)."""
    v = _unit_rows(vectors)
    ref = np.asarray(reference, dtype=float)
    return np.where((v @ ref)[:, None] < 0, -v, v)


def spherical_mean(
    vectors: np.ndarray,
    weights: np.ndarray | None = None,
    *,
    tol: float = 1e-13,
    max_iter: int = 200,
) -> np.ndarray:
    """Spherical mean of unit vectors (Buss & Fillmore 2001).

    Parameters
    ----------
    vectors : ndarray, shape (n, 3)
        Directions (normalised here). For axes, fold them into one hemisphere first.
    weights : ndarray, shape (n,), optional
        Non-negative weights (equal by default).
    tol : float
        Stop when the tangent step is below this (radians).
    max_iter : int

    Returns
    -------
    ndarray, shape (3,)
        The unit vector minimising the weighted sum of squared arc lengths.

    Examples
    --------
    >>> import numpy as np
    >>> spherical_mean(np.array([[1.0, 0, 0], [0, 1.0, 0]])).round(6).tolist()
    [0.707107, 0.707107, 0.0]
    """
    p = _unit_rows(vectors)
    w = np.ones(len(p)) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (len(p),) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError(f"Expected {len(p)} non-negative weights with a positive sum")
    w = w / w.sum()
    q = (w[:, None] * p).sum(axis=0)
    if np.linalg.norm(q) < 1e-12:
        raise ValueError("The vectors have no defined mean (they cancel out)")
    q /= np.linalg.norm(q)
    for _ in range(max_iter):
        c = np.clip(p @ q, -1.0, 1.0)
        theta = np.arccos(c)
        perp = p - c[:, None] * q
        s = np.linalg.norm(perp, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            logs = np.where(s[:, None] > 1e-15, perp * (theta / s)[:, None], 0.0)
        u = (w[:, None] * logs).sum(axis=0)
        step = np.linalg.norm(u)
        if step < tol:
            break
        q = np.cos(step) * q + np.sin(step) * u / step
        q /= np.linalg.norm(q)
    return q


def vector_angle_deg(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle between directions, degrees; u (..., 3), v (3,) or (..., 3)."""
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    c = np.sum(u * v, axis=-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def line_angle_deg(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle between lines (sign-free, in [0°, 90°]), degrees; u (..., 3), v (3,) or (..., 3)."""
    a = vector_angle_deg(u, v)
    return np.minimum(a, 180.0 - a)


def mean_interval(d: np.ndarray, n_boot: int = 10000, seed: int = 0) -> tuple[float, float]:
    """95 % bootstrap interval of the mean of ``d`` (its entries resampled ``n_boot`` times
    from ``numpy.random.default_rng(seed)``)."""
    d = np.asarray(d, dtype=float)
    idx = np.random.default_rng(seed).integers(0, d.size, (n_boot, d.size))
    lo, hi = np.percentile(d[idx].mean(axis=1), [2.5, 97.5])
    return float(lo), float(hi)


def describe(x: np.ndarray) -> dict[str, float]:
    """Mean, sample SD, min and max of finite values (NaN where there are none)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"mean": np.nan, "sd": np.nan, "min": np.nan, "max": np.nan, "n": 0}
    return {
        "mean": float(x.mean()),
        "sd": float(x.std(ddof=1)) if x.size > 1 else 0.0,
        "min": float(x.min()),
        "max": float(x.max()),
        "n": int(x.size),
    }
