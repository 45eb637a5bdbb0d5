"""Write the golden model files of tests/test_golden.py (run once, with the code to pin).

    PYTHONPATH=<checkout>/src python tests/data/golden/make_golden.py tests/data/golden

Uses only calls that the pre-change and the current API share.
"""

import sys
import tempfile
from pathlib import Path

import cmcfit
from cmcfit.simulate import PhantomOptions

CASES = (("anatomy", "global"), ("constant", "global"), ("recon3", "global"),
         ("anatomy", "paper"))


def main(out: Path) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp)
        truth = cmcfit.simulate_cohort(data, n_subjects=1, seed=5,
                                       options=PhantomOptions(n_samples=1200))
        for hand in truth["hands"]:
            trials = [data / t for t in hand["trials"]]
            for method, search in CASES:
                result = cmcfit.fit_hand(trials, marker_map=data / f"protocol_{hand['side']}.toml",
                                         method=method, search=search, restarts=3, seed=11)
                name = f"{hand['side']}_{method}_{search}.json"
                cmcfit.save_model(result, out / name)
                print("wrote", out / name)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
