"""The public Heidelberg thumb trials (tests/data/heidelberg/, CC BY 4.0) fitted one at a time and
as pairs, over the admissible set and as the literal published problem: a Markdown table.

Run: ``python benchmarks/real_trials.py`` (about 10 s). Columns: trial(s); the verdict and its
reason codes; FE/AA/PS range of motion (degrees, shortest arcs), skew (degrees) and d (mm) of the
final model; the rejected literal minimum of each repetition (its cost against the admissible
one, and its FE range as the published cost measures it); and the literal published problem's
answer (``Admissible(enabled=False)``: FE range, cost).
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))

from heidelberg import HEIDELBERG_MAP, TRIALS, heidelberg_trial

from cmcfit import api
from cmcfit.fitting.costs import Admissible
from cmcfit.fitting.quality import assess_fit
from cmcfit.fitting.search import SearchOptions

SHORT = {"Thumb_abduction_trial0": "abduction 0", "Thumb_abduction_trial1": "abduction 1",
         "Thumb_flexion_trial0": "flexion 0", "Thumb_flexion_trial1": "flexion 1"}


def main() -> None:
    cases = [(n,) for n in TRIALS] + [TRIALS[:2], TRIALS[2:]]
    print("| trial | verdict | reasons | FE/AA/PS RoM ° | skew ° | d mm | rejected literal "
          "minimum | literal problem: FE RoM °, cost |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for names in cases:
        trials = [heidelberg_trial(n) for n in names]
        motions = [api.prepare(t, marker_map=HEIDELBERG_MAP).motion for t in trials]
        res = api.fit_hand(trials, marker_map=HEIDELBERG_MAP)
        q = assess_fit(res, motions)
        off = api.fit_hand(trials, marker_map=HEIDELBERG_MAP,
                           options=SearchOptions(admissible=Admissible(enabled=False)))
        lits = []
        for i, rep in enumerate(res.repetitions):
            lit = rep.literal_minimum
            tag = f"rep {i + 1}: " if len(names) == 2 else ""
            if lit is None:
                lits.append(f"{tag}none found")
            else:
                lits.append(f"{tag}{lit.cost:.3f} vs {rep.search_cost:.3f}, FE "
                            f"{lit.rom_deg['fe']:.0f}°")
        rom = res.rom_deg
        codes = ", ".join(dict.fromkeys(q.codes)) or "-"
        print(f"| {' + '.join(SHORT[n] for n in names)} | {q.verdict} | {codes} | "
              f"{rom.fe:.1f} / {rom.aa:.1f} / {rom.ps:.1f} | {res.skew_deg:.1f} | "
              f"{res.model.d_mm:.2f} | {'; '.join(lits)} | {off.rom_deg.fe:.1f}, "
              f"{off.objective.value:.3f} |", flush=True)


if __name__ == "__main__":
    main()
