"""Write published_search.json: search results of the literal published problem (mode-centred
ranges, no constraint) as computed by commit bbff66f, before the admissible set existed.

Run from the repository root with that commit checked out (or with ``admissible=Admissible(
enabled=False)`` in the search options on later commits, which must reproduce the file: the same
axes and counts, floats within 1e-12 relative, tests/test_admissible.py):
``python tests/data/published/make_published.py``. Floats are stored with float.hex().
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from cmcfit import simulate
from cmcfit.fitting.costs import evaluate
from cmcfit.fitting.motion import relative_motion
from cmcfit.fitting.search import search_axes


def motions():
    rng = np.random.default_rng(7)
    hand = simulate.random_hand(rng)
    out = []
    for i, (sta, noise) in enumerate([(0.5, 0.2), (1.5, 0.5)]):
        opt = simulate.PhantomOptions(n_samples=1200, sta_mm=sta, noise_mm=noise)
        trial, _ = simulate.simulate_repetition(hand, rng, opt)
        out.append(relative_motion(trial.markers[:, :6], source=f"rep{i + 1}"))
    return out


def _search(m, search: str, seed: int, kwargs: dict):
    """``search_axes`` with the search kind ``search``: keywords at bbff66f, a SearchOptions
    (which then holds ``kwargs``, e.g. the admissible set) on later commits."""
    try:
        from cmcfit.fitting.search import SearchOptions
    except ImportError:  # bbff66f
        return search_axes(m, search=search, seed=seed, **kwargs)
    return search_axes(m, options=SearchOptions(kind=search, **kwargs), seed=seed)


def main(kwargs=None, ev_kwargs=None) -> dict:
    """Rows of the file; ``kwargs`` go to search_axes and ``ev_kwargs`` to evaluate (on later
    commits: ``{"admissible": Admissible(enabled=False)}`` and ``{"arc": False}``)."""
    kwargs = kwargs or {}
    ev_kwargs = ev_kwargs or {}
    rows = []
    for i, m in enumerate(motions()):
        for search in ("global", "paper"):
            r = _search(m, search, 3 + i, kwargs)
            ev = evaluate(m, r.zh, r.zt, **ev_kwargs)
            rows.append({
                "repetition": i, "search": search,
                "zh": [float(v).hex() for v in r.zh], "zt": [float(v).hex() for v in r.zt],
                "cost": float(r.cost).hex(), "n_evals": r.n_evals, "n_basins": r.n_basins,
                "terms": {k: float(v).hex() for k, v in ev.terms.items()},
                "rom": [float(np.ptp(ev.theta[:, j])).hex() for j in range(3)],
            })
    return {"commit": "bbff66f", "rows": rows}


if __name__ == "__main__":
    out = Path(__file__).with_name("published_search.json")
    out.write_text(json.dumps(main(), indent=1) + "\n")
