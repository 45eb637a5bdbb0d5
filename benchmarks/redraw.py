"""How much of a fit's error belongs to the hand, and how much to the artifact of its recordings
(docs/validation.md, "Verdict against error").

Every hand of the calibration (both generators, ``--seeds`` × ``--hands`` hands at ``--level``)
is recorded four times: the validation's two repetitions (draw A) and two more of the same hand
with the artifact and noise drawn anew (draw B). Each draw is fitted as ``cmcfit fit`` fits two
files; then the four are fitted as two repetitions of twice the samples (repetition 1 + 3 and
2 + 4 joined in time). Printed per generator and axis:

* the correlation of the errors of A and B across hands: the share of the error a second
  recording of the same hand repeats (what an observable of the hand could predict);
* the errors' medians and 90th percentiles with two and with four recordings, the hands within
  10° FE / 20° AA, and how many of those are ``ok``;
* per draw, how many calibrated cones hold the true axis and how many ``ok`` fits are beyond the
  bounds: draw B and the four recordings are hands the cone's constants and the verdict's
  thresholds were not chosen on.

Run: ``python benchmarks/redraw.py`` (hybrid, the default level, seeds 0–2, 12 hands: 72 hands,
about 4 minutes on 2 cores); ``--csv ROWS`` keeps the per-fit rows.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from cmcfit.executors import map_jobs

DRAWS = ("A", "B", "A+B")


def _beyond(r: dict) -> bool:
    """Whether a fit is further from the truth than the bounds an ``ok`` is held to
    (:data:`cmcfit.trust.BOUNDS_DEG`)."""
    from cmcfit.trust import BOUNDS_DEG

    return r["fe_err_deg"] > BOUNDS_DEG["fe"] or r["aa_err_deg"] > BOUNDS_DEG["aa"]


def _joined(trials):
    """Repetitions 1 + 3 and 2 + 4 as two trials of twice the samples."""
    from cmcfit.io.trial import Trial

    return [Trial(markers=np.concatenate([trials[k].markers, trials[k + 2].markers]),
                  labels=trials[k].labels, rate_hz=trials[k].rate_hz,
                  source=f"{trials[k].source}+{trials[k + 2].source}", format="memory")
            for k in (0, 1)]


def hand_rows(args: tuple) -> list[dict]:
    generator, level, seed, i, n_samples, method = args
    from _phantoms import phantom_case

    from cmcfit.api import fit_hand
    from cmcfit.validation import fit_row

    trials, mm, truth = phantom_case(generator, level, i, seed, n_samples, repetitions=4)
    rows = []
    for draw, tr in zip(DRAWS, (trials[:2], trials[2:], _joined(trials))):
        fit = fit_hand(tr, side="right", marker_map=mm, method=method, seed=i)
        rows.append({"generator": generator, "level": level, "seed": seed, "hand": i,
                     "approach": method, "draw": draw, **fit_row(fit, truth)})
    return rows


def summary(rows: list[dict]) -> list[str]:
    """Three markdown tables: the errors per generator and axis; the fits within the bounds
    that are ``ok``, per generator; the cones and the ``ok`` fits per generator and draw."""
    errors = [("| generator | axis | hands | errors of A and B: correlation | median / p90 "
               "error, A; B (deg) | median / p90 error, four recordings (deg) |"),
              "|---|---|---|---|---|---|"]
    oks = ["| generator | within 10° / 20° and ok: A | B | four recordings |", "|---|---|---|---|"]
    cones = [("| generator | draw | truth in the calibrated cone FE / AA | FE cone / error, "
              "median deg | AA cone / error, median deg | ok | ok beyond 10° / 20° |"),
             "|---|---|---|---|---|---|---|"]
    for g in dict.fromkeys(r["generator"] for r in rows):
        by = {d: sorted((r for r in rows if r["generator"] == g and r["draw"] == d),
                        key=lambda r: (r["seed"], r["hand"])) for d in DRAWS}
        for ax in ("fe", "aa"):
            e = {d: np.array([r[f"{ax}_err_deg"] for r in by[d]]) for d in DRAWS}
            mp = {d: f"{np.median(x):.1f} / {np.percentile(x, 90):.1f}" for d, x in e.items()}
            corr = float(np.corrcoef(e["A"], e["B"])[0, 1])
            errors.append(f"| {g} | {ax.upper()} | {len(e['A'])} | {corr:.2f} | {mp['A']}; "
                          f"{mp['B']} | {mp['A+B']} |")
        cells = []
        for d in DRAWS:
            within = [r for r in by[d] if not _beyond(r)]
            ok = sum(r["verdict"] == "ok" for r in within)
            cells.append(f"{ok} of {len(within)} ({100 * ok / max(len(within), 1):.0f} %)")
        oks.append(f"| {g} | " + " | ".join(cells) + " |")
        for d in DRAWS:
            rs = by[d]
            inside = [sum(r[f"{ax}_err_deg"] <= r[f"cone_{ax}_deg"] for r in rs)
                      for ax in ("fe", "aa")]
            med = [f"{np.median([r[f'cone_{ax}_deg'] for r in rs]):.1f} / "
                   f"{np.median([r[f'{ax}_err_deg'] for r in rs]):.1f}" for ax in ("fe", "aa")]
            ok = [r for r in rs if r["verdict"] == "ok"]
            out_of = sum(_beyond(r) for r in ok)
            cones.append(f"| {g} | {d} | {inside[0]} / {inside[1]} of {len(rs)} | {med[0]} | "
                         f"{med[1]} | {len(ok)} | {out_of} |")
    return errors + [""] + oks + [""] + cones


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="hybrid")
    ap.add_argument("--level", default="default", choices=["exact", "default", "moderate"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--hands", type=int, default=12)
    ap.add_argument("--samples", type=int, default=4500)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--csv", type=Path, help="write the per-fit rows here")
    ap.add_argument("--from-csv", type=Path, help="print the tables of rows written before")
    a = ap.parse_args()
    if a.from_csv:
        from cmcfit.trust import read_rows

        print("\n".join(summary(read_rows(a.from_csv))))
        return
    jobs = [(g, a.level, s, i, a.samples, a.method) for g in ("cmcfit", "b") for s in a.seeds
            for i in range(a.hands)]
    t0 = time.perf_counter()
    rows = [r for part in map_jobs(hand_rows, jobs, workers=a.workers) for r in part]
    wall = time.perf_counter() - t0
    if a.csv:
        from _phantoms import write_rows

        write_rows(a.csv, rows)
    print(f"{a.method}, level {a.level}, seeds {a.seeds}, {a.hands} hands each, "
          f"{len(rows)} fits in {wall:.0f} s")
    print("\n".join(summary(rows)))


if __name__ == "__main__":
    main()
