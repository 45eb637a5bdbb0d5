"""Reliability of the searches: does every seed reach the admissible minimum of the cost?

Run: ``python benchmarks/bench_search.py`` (all phantom sets; ``--set default`` for one). For each
phantom set (``default``: STA 0.5 mm / noise 0.2 mm, rms ≈ 2.2 mm like the paper's 2.4;
``moderate``: 0.8 / 0.3; ``hard``: 1.5 / 0.5, twice the paper's rms) and each repetition (4500
samples), the default search runs once per seed, and a slow exhaustive *reference search* — a dense
covering of all axis pairs on all samples, then many polishes of its best distinct cells — gives
the best admissible cost known (the lowest of the reference and every run). The same covering
evaluated with the literal published cost (mode-centred ranges, no constraint), polished, together
with every run's recorded literal minimum, gives the best literal cost known; a repetition's
literal minimum is *degenerate* when it lies below the admissible minimum and outside the
admissible set (or its mode-centred range cuts inside the data). The ``needle`` set is the
repetitions of all sets whose literal minimum is degenerate.

Prints per repetition: admissible minimum, share of runs within 0.1 % of it, worst run's excess,
literal minimum (and its FE range as the published cost reads it), and time per run; then per set:
share of runs within 0.1 %, worst repetition, share of repetitions with a degenerate literal
minimum, time per repetition (mean and max) and what the literal-minimum search adds. With
``--literal-runs`` the literal published problem is also searched with the same seeds (the search
before the admissible set): share of its runs that land on a degenerate minimum.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _phantoms import PHANTOM_SETS, phantom_repetitions

from cmcfit.fitting.costs import Admissible
from cmcfit.fitting.kernels import TiltObjective
from cmcfit.fitting.search import (
    LiteralMinimum,
    SearchOptions,
    _distinct,
    feasibility_of,
    hemisphere_tilts,
    polish_tilt,
    search_axes,
    tilt_to_axis,
)
from cmcfit.joint import rotation_with_z
from cmcfit.options import Weights
from cmcfit.presets import DEFAULT

REL = 1e-3  # "reaches the minimum": at most 0.1 % above the best known cost


@dataclass
class Reference:
    admissible: float
    literal: float
    literal_tilt: np.ndarray
    elapsed_s: float


def reference_search(motion, grid: int, polish: int, seed: int = 12345) -> Reference:
    """The exhaustive reference: ``grid``² axis pairs on all samples, then ``polish`` distinct
    best cells polished (admissible objective), and the same for the literal cost."""
    t0 = time.perf_counter()
    R_h = rotation_with_z(DEFAULT.fe_hand)
    R_t = rotation_with_z(DEFAULT.aa_thumb)
    w = Weights()
    rng = np.random.default_rng(seed)
    th = hemisphere_tilts(grid, rng)
    tt = hemisphere_tilts(grid, rng)
    pairs = np.hstack([np.repeat(th, grid, axis=0), np.tile(tt, (grid, 1))])
    spacing = float(np.sqrt(2 * np.pi / grid))
    out = []
    for literal in (False, True):
        f = TiltObjective(motion, R_h, R_t, w, "anatomy", Admissible(), literal=literal)
        costs = f.batch(pairs)
        cells = _distinct(pairs, costs, R_h, R_t, polish, 1.5 * spacing)
        runs = [polish_tilt(f, pairs[i], spacing, tol_x=1e-7, tol_f=1e-10, max_evals=4000)
                for i in cells]
        best = min(runs, key=lambda r: r.cost)
        out.append(best)
    return Reference(admissible=out[0].cost, literal=out[1].cost, literal_tilt=out[1].tilt,
                     elapsed_s=time.perf_counter() - t0)


def literal_of_reference(motion, ref: Reference, adm_cost: float) -> LiteralMinimum | None:
    """The reference's literal minimum as a LiteralMinimum, if degenerate and below."""
    if not ref.literal < adm_cost * (1 - 1e-9):
        return None
    zh = tilt_to_axis(ref.literal_tilt[:2], rotation_with_z(DEFAULT.fe_hand))
    zt = tilt_to_axis(ref.literal_tilt[2:], rotation_with_z(DEFAULT.aa_thumb))
    fz = feasibility_of(motion, zh, zt)
    viol = {k: float(np.rad2deg(v)) for k, v in fz.violations(Admissible()).items()}
    return LiteralMinimum(ref.literal, zh, zt, fz.rom(mode_centred=True), fz, viol,
                          adm_cost - ref.literal, "")


def run_set(name: str, args, rows: list) -> None:
    opts = PHANTOM_SETS[name]
    for r in range(args.repetitions):
        motion = phantom_repetitions(100 + r, args.samples, reps=1, **opts)[0]
        runs = [search_axes(motion, seed=s) for s in range(args.seeds)]
        ref = reference_search(motion, args.grid, args.polish)
        best = min([ref.admissible] + [q.cost for q in runs])
        hits = np.array([q.cost <= best * (1 + REL) for q in runs])
        excess = max(q.cost - best for q in runs)
        lits = [q.literal for q in runs if q.literal is not None]
        ref_lit = literal_of_reference(motion, ref, best)
        if ref_lit is not None:
            lits.append(ref_lit)
        lit = min(lits, key=lambda q: q.cost) if lits else None
        degenerate = lit is not None and lit.degenerate
        literal_hits = None
        if args.literal_runs:
            off = [search_axes(motion, seed=s,
                               options=SearchOptions(admissible=Admissible(enabled=False)))
                   for s in range(args.seeds)]
            literal_hits = [not feasibility_of(motion, q.zh, q.zt).admissible(Admissible())
                            and q.cost < best for q in off]
        row = {
            "set": name, "rep": r + 1, "best": best, "hits": hits, "excess": excess,
            "literal": lit, "degenerate": degenerate,
            "times": [q.elapsed_s for q in runs], "lit_times": [q.literal_time_s for q in runs],
            "ref_s": ref.elapsed_s, "literal_hits": literal_hits,
        }
        rows.append(row)
        lit_s = "-" if lit is None else (f"{lit.cost:.4f} FE {lit.rom_deg.fe:.0f}° "
                                         f"skew {np.rad2deg(lit.feasibility.theta2_min):.0f}-"
                                         f"{np.rad2deg(lit.feasibility.theta2_max):.0f}°")
        extra = "" if literal_hits is None else f"  literal search degenerate {np.mean(literal_hits):.0%}"
        print(f"{name:>9} {r + 1:>3} {best:>9.5f} {hits.mean():>6.0%} {excess:>10.2e} "
              f"{'yes' if degenerate else 'no':>5}  {lit_s:<34} {np.mean(row['times']):>6.2f}"
              f" {ref.elapsed_s:>6.1f}{extra}", flush=True)


def summary(label: str, rows: list) -> None:
    if not rows:
        print(f"{label:>9}: no repetitions")
        return
    hits = np.concatenate([q["hits"] for q in rows])
    worst = min(q["hits"].mean() for q in rows)
    deg = np.mean([q["degenerate"] for q in rows])
    t = np.concatenate([q["times"] for q in rows])
    lt = np.concatenate([q["lit_times"] for q in rows])
    line = (f"{label:>9}: runs within 0.1 % of the admissible minimum {hits.mean():.1%} "
            f"({int(hits.sum())}/{hits.size}), worst repetition {worst:.0%}; degenerate literal "
            f"minimum {deg:.0%} of {len(rows)} repetitions; time per repetition mean "
            f"{t.mean():.2f} s, max {t.max():.2f} s (literal-minimum search {lt.mean():.2f} s)")
    if rows[0]["literal_hits"] is not None:
        lh = np.concatenate([q["literal_hits"] for q in rows])
        line += f"; literal search on a degenerate minimum {int(lh.sum())}/{lh.size}"
    print(line)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", choices=[*PHANTOM_SETS, "all"], default="all")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--repetitions", type=int, default=8)
    ap.add_argument("--samples", type=int, default=4500)
    ap.add_argument("--grid", type=int, default=160, help="reference covering, directions/axis")
    ap.add_argument("--polish", type=int, default=30, help="reference polishes")
    ap.add_argument("--literal-runs", action="store_true",
                    help="also search the literal published problem with every seed")
    args = ap.parse_args()
    sets = list(PHANTOM_SETS) if args.set == "all" else [args.set]
    print(f"{'set':>9} {'rep':>3} {'adm. min':>9} {'reach':>6} {'worst exc.':>10} "
          f"{'degen':>5}  {'literal minimum':<34} {'s/run':>6} {'ref s':>6}")
    rows: list = []
    for name in sets:
        run_set(name, args, rows)
    print()
    for name in sets:
        summary(name, [q for q in rows if q["set"] == name])
    summary("needle", [q for q in rows if q["degenerate"]])


if __name__ == "__main__":
    main()
