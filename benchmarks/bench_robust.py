"""The robust anatomy cost (``--method anatomy-robust``) against the plain one on corrupted
phantoms: how far each moves the axes from the truth, and what the robust cost costs on clean data.

Each phantom hand (one repetition) is fitted clean and with three corruptions of its thumb markers
(:func:`corrupt`): spikes, a burst of swapped labels, and a dropped-out marker whose gap a
recorder filled by holding its last position. Both costs use the same global search (a coarser
covering than the default so that the numpy robust cost runs in minutes). Prints a table of the
FE and AA axis errors against the truth (degrees; mean and max over hands) per corruption and
cost, and the time per evaluation of each cost.

    .venv/bin/python benchmarks/bench_robust.py [--hands 4] [--samples 1500]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from cmcfit.fitting.costs import Weights, evaluate, robust_terms
from cmcfit.fitting.kernels import costs_of
from cmcfit.fitting.motion import relative_motion
from cmcfit.fitting.search import SearchOptions, search_axes
from cmcfit.simulate import PhantomOptions, random_hand, simulate_repetition

CORRUPTIONS = ("clean", "spikes", "swap", "dropout")


def corrupt(markers: np.ndarray, kind: str, rng: np.random.Generator) -> np.ndarray:
    """A copy of (n, 6, 3) protocol markers (lab, mm) with one kind of corruption.

    ``spikes``: 2 % of the samples, one random thumb marker each displaced by 30 mm in a random
    direction. ``swap``: the labels of T2 and T3 exchanged over one contiguous burst of 3 % of the
    samples. ``dropout``: T3 lost over a contiguous 8 % of the samples and the gap filled by
    holding its last seen position (what a naive gap fill does).
    """
    m = np.array(markers, dtype=float)
    n = m.shape[0]
    if kind == "spikes":
        k = rng.choice(n, size=max(1, n // 50), replace=False)
        i = rng.integers(3, 6, size=k.size)
        v = rng.normal(size=(k.size, 3))
        m[k, i] += 30.0 * v / np.linalg.norm(v, axis=1, keepdims=True)
    elif kind == "swap":
        length = max(1, int(0.03 * n))
        s = int(rng.integers(n // 5, n - length))
        m[s:s + length, [4, 5]] = m[s:s + length, [5, 4]]
    elif kind == "dropout":
        length = max(1, int(0.08 * n))
        s = int(rng.integers(n // 5, n - length))
        m[s:s + length, 5] = m[s - 1, 5]
    elif kind != "clean":
        raise ValueError(f"Expected a corruption in {CORRUPTIONS}, got {kind!r}")
    return m


def _line_deg(u: np.ndarray, v: np.ndarray) -> float:
    c = abs(float(u @ v)) / (np.linalg.norm(u) * np.linalg.norm(v))
    return float(np.degrees(np.arccos(min(1.0, c))))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--hands", type=int, default=4)
    ap.add_argument("--samples", type=int, default=1500)
    ap.add_argument("--grid", type=int, default=40)
    ap.add_argument("--polish", type=int, default=3)
    args = ap.parse_args()
    opts = SearchOptions(grid_per_axis=args.grid, polish=args.polish, coarse_samples=500)
    rows: dict[tuple[str, str], list[tuple[float, float]]] = {}
    times: dict[str, float] = {"anatomy": 0.0, "anatomy-robust": 0.0}
    motion_for_timing = None
    for h in range(args.hands):
        rng = np.random.default_rng(1000 + h)
        hand = random_hand(rng)
        trial, _ = simulate_repetition(hand, rng, PhantomOptions(n_samples=args.samples),
                                       source=f"hand{h}")
        zh_true, zt_true = hand.model.fe_axis, hand.model.aa_axis
        for kind in CORRUPTIONS:
            markers = corrupt(trial.markers[:, :6], kind, np.random.default_rng(77 + h))
            motion = relative_motion(markers, source=f"hand{h}-{kind}")
            motion_for_timing = motion_for_timing or motion
            for method in ("anatomy", "anatomy-robust"):
                t0 = time.perf_counter()
                s = search_axes(motion, method=method, options=opts, seed=h)  # type: ignore[arg-type]
                times[method] += time.perf_counter() - t0
                rows.setdefault((kind, method), []).append(
                    (_line_deg(s.zh, zh_true), _line_deg(s.zt, zt_true)))
    print(f"phantom hands: {args.hands}, samples per repetition: {args.samples}, "
          f"search: global {args.grid}² covering, {args.polish} polished cells")
    print(f"{'data':<9} {'cost':<15} {'FE err mean':>11} {'FE max':>7} {'AA err mean':>11} "
          f"{'AA max':>7}")
    for kind in CORRUPTIONS:
        for method in ("anatomy", "anatomy-robust"):
            e = np.array(rows[(kind, method)])
            print(f"{kind:<9} {method:<15} {e[:, 0].mean():11.1f} {e[:, 0].max():7.1f} "
                  f"{e[:, 1].mean():11.1f} {e[:, 1].max():7.1f}")
    n_fits = args.hands * len(CORRUPTIONS)
    for method, t in times.items():
        print(f"search time per repetition, {method}: {t / n_fits:.1f} s")
    m = motion_for_timing
    assert m is not None
    zh = np.array([0.1, 0.2, 0.97])
    zt = np.array([0.3, -0.1, 0.9])
    w = Weights()
    reps = 50
    t0 = time.perf_counter()
    for _ in range(reps):
        costs_of(m, np.concatenate([zh, zt])[None], w)
    t_k = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(reps):
        evaluate(m, zh, zt, w)
    t_n = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(reps):
        robust_terms(m, zh, zt, w)
    t_r = (time.perf_counter() - t0) / reps
    print(f"per evaluation on {m.n} samples: anatomy kernel {t_k * 1e3:.3f} ms, anatomy numpy "
          f"{t_n * 1e3:.2f} ms, anatomy-robust numpy {t_r * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
