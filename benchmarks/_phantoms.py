"""Phantom repetitions shared by the benchmarks (deterministic)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from cmcfit.fitting.motion import RelativeMotion, relative_motion
from cmcfit.simulate import PhantomHand, PhantomOptions, random_hand, simulate_repetition

#: The benchmark phantom sets: soft-tissue artifact and noise, mm (default: the phantom's own).
PHANTOM_SETS: dict[str, dict[str, float]] = {
    "default": {},
    "moderate": {"sta_mm": 0.8, "noise_mm": 0.3},
    "hard": {"sta_mm": 1.5, "noise_mm": 0.5},
}


def phantom_hand(seed: int) -> PhantomHand:
    return random_hand(np.random.default_rng(seed))


def phantom_repetitions(hand_seed: int, n_samples: int, reps: int = 2,
                        **options: float) -> list[RelativeMotion]:
    """Noisy phantom repetitions of one hand (default phantom options unless given), prepared."""
    rng = np.random.default_rng(hand_seed)
    hand = random_hand(rng)
    out = []
    for r in range(reps):
        opts = PhantomOptions(n_samples=n_samples, **options)  # type: ignore[arg-type]
        trial, _ = simulate_repetition(hand, rng, opts,
                                       source=f"hand{hand_seed}-rep{r + 1}")
        out.append(relative_motion(trial.markers[:, :6], source=trial.source))
    return out


def phantom_case(generator: str, level: str, i: int, seed: int, n_samples: int,
                 repetitions: int = 2):
    """(trials, marker map or None, truth) of hand ``i`` at ``level``: ``cmcfit`` is the
    package's phantom with the hands of ``cmcfit validate``; ``b`` the independent generator of
    tests/phantom_b.py (hand i from the seed sequence (seed, 1000 + i); the caller puts tests/
    on ``sys.path``). Repetitions beyond two are new draws of the artifact on the same hand,
    after the two of the validation."""
    if generator == "cmcfit":
        from cmcfit.validation import LEVELS, phantom_hand

        ph = phantom_hand({x.name: x for x in LEVELS}[level], i, seed=seed, n_samples=n_samples,
                          repetitions=repetitions)
        return ph.trials, ph.marker_map, ph.truth
    from dataclasses import replace

    from phantom_b import LEVELS_B, random_case, trials_of

    opt = replace(LEVELS_B[level], n_samples=n_samples)
    c = random_case(np.random.default_rng(np.random.SeedSequence([seed, 1000 + i])), opt,
                    repetitions)
    return trials_of(c, f"b-{level}-{i}"), None, c.truth


def write_rows(path: Path, rows: list[dict]) -> None:
    """Per-hand rows as CSV, the columns in the order they first appear."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
