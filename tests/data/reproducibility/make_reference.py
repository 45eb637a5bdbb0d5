"""Write the reference model files of tests/test_reproducibility.py: every search method on a
small phantom cohort, with the default settings (the global search over the admissible set, the
verdict), as this machine computes them.

Run from the repository root: ``python tests/data/reproducibility/make_reference.py``. The
test fits the same cases and compares them with these files within the cross-machine
reproducibility contract (docs/reproducibility.md): on the machine that wrote them the files come
out byte for byte, on another machine or under ``NUMBA_CPU_NAME=generic`` within the tolerances,
with the same verdicts and reason codes. Trial paths in the files are written as ``<data>``.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import cmcfit
from cmcfit.simulate import PhantomOptions

HERE = Path(__file__).resolve().parent
#: (subject index, side, method, repetitions mode or None for the method's default)
CASES = [
    (0, "right", "anatomy", None),
    (0, "left", "anatomy", None),
    (1, "right", "anatomy", None),
    (1, "left", "anatomy", None),
    (0, "right", "hybrid", None),
    (1, "left", "hybrid", None),
    (0, "left", "recon2", None),
    (1, "right", "recon3", None),
    (1, "right", "anatomy-robust", None),
    (0, "right", "anatomy", "joint"),
]
SEED = 3


def phantom(folder: Path) -> dict:
    """The cohort: two subjects, both hands, two repetitions of 1500 samples each."""
    return cmcfit.simulate_cohort(folder, n_subjects=2, seed=21,
                                  options=PhantomOptions(n_samples=1500))


def name(case) -> str:
    i, side, method, reps = case
    return f"S{i + 1:02d}_{side}_{method}" + (f"_{reps}" if reps else "")


def fit(folder: Path, cohort: dict, case) -> dict:
    """The model dict of one case, with ``folder`` written as ``<data>``."""
    i, side, method, reps = case
    hand = next(h for h in cohort["hands"]
                if h["subject"] == f"S{i + 1:02d}" and h["side"] == side)
    result = cmcfit.fit_hand([folder / t for t in hand["trials"]],
                             marker_map=folder / f"protocol_{side}.toml", method=method,
                             seed=SEED, repetitions=reps)
    text = json.dumps(result.to_dict()).replace(str(folder), "<data>")
    return json.loads(text)


def main(out: Path = HERE) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp).resolve()
        cohort = phantom(folder)
        for case in CASES:
            data = fit(folder, cohort, case)
            (out / f"{name(case)}.json").write_text(json.dumps(data, indent=1) + "\n")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE)
