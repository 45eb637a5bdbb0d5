"""A bootstrap replicate's joint stage 2: the search it runs against a polish from the fit's axes.

A ``hybrid`` replicate searches the AA axis again on the joined resampled repetitions (a
covering of the hemisphere and polishes of its best cells, :func:`cmcfit.fitting.hybrid
.search_aa_axis`). The cheaper alternative measured here polishes only from the fit's AA axis
and the repetitions' own (Nelder–Mead in the AA tilt, the FE axis of the replicate's stage 1,
the search's tolerances). For phantom hands of both generators at the default and moderate
levels (``--hands`` each, two repetitions of 4500 samples, ``--replicates`` block-resampled
replicates of 1 s blocks each), prints per hand the share of replicates where both give the
same AA axis (within 0.1°), the largest angle between them and the time of each; then overall
(docs/validation.md, "The bootstrap of one fit", Time).

Run: ``python benchmarks/bench_replicate_stage2.py`` (3 hands, 10 replicates: about 2 minutes).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))


def polished_stage2(motion, zh, starts, spec):
    """The AA axis polished from each of ``starts`` with the FE axis ``zh`` fixed; the best."""
    from cmcfit.fitting.hybrid import AA_GRID, _FixedFE
    from cmcfit.fitting.kernels import TiltObjective
    from cmcfit.fitting.search import axis_to_tilt, line_of_tilt, polish_tilt
    from cmcfit.joint import rotation_with_z

    ref, opts = spec.reference_axes, spec.options
    Rh, Rt = rotation_with_z(ref.fe_hand), rotation_with_z(ref.aa_thumb)
    f = _FixedFE(TiltObjective(motion, Rh, Rt, spec.kernel_weights, "recon2", opts.admissible),
                 axis_to_tilt(zh, Rh))
    step = float(np.sqrt(2 * np.pi / AA_GRID)) / 2  # the search's own polish step
    runs = [polish_tilt(f, axis_to_tilt(z, Rt), step, tol_x=opts.tol_x, tol_f=opts.tol_f,
                        max_evals=opts.max_evals) for z in starts]
    return line_of_tilt(min(runs, key=lambda r: r.cost).tilt, Rt)


def main() -> None:
    from _phantoms import phantom_case

    from cmcfit.api import fit_hand, prepare
    from cmcfit.fitting.hybrid import joint_starts
    from cmcfit.fitting.methods import REGISTRY
    from cmcfit.fitting.motion import concatenate
    from cmcfit.fitting.refit import Start
    from cmcfit.stats import line_angle_deg
    from cmcfit.uncertainty import _resample

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hands", type=int, default=3)
    ap.add_argument("--replicates", type=int, default=10)
    a = ap.parse_args()
    hybrid = REGISTRY["hybrid"]
    every_d = []
    for gen in ("cmcfit", "b"):
        for level in ("default", "moderate"):
            for i in range(a.hands):
                trials, mm, _ = phantom_case(gen, level, i, 0, 4500)
                fit = fit_hand(trials, side="right", marker_map=mm, seed=i)
                spec = fit.spec
                motions = [prepare(t, marker_map=mm, side="right", spec=spec).motion
                           for t in trials]
                starts = joint_starts(fit.joint, Start.from_fit(fit.repetitions).warm)
                aa = [np.asarray(fit.joint.search.aa_axis)] + [np.asarray(r.aa_axis)
                                                               for r in fit.repetitions]
                rng = np.random.default_rng(i)
                d, t_search, t_polish = [], 0.0, 0.0
                for _ in range(a.replicates):
                    joined = concatenate([_resample(m, 100, rng) for m in motions])
                    s1 = hybrid.polish(joined, [s for rep in starts for s in rep], spec)
                    t0 = time.perf_counter()
                    searched = hybrid._stage2(joined, s1, spec).zt
                    t1 = time.perf_counter()
                    polished = polished_stage2(joined, s1.zh, aa, spec)
                    t_search, t_polish = (t_search + t1 - t0,
                                          t_polish + time.perf_counter() - t1)
                    d.append(float(line_angle_deg(searched, polished)))
                every_d += d
                print(f"{gen:6s} {level:8s} hand {i}: same AA axis (0.1°) "
                      f"{np.mean(np.array(d) < 0.1):4.0%}, largest angle {max(d):5.1f}°; "
                      f"search {t_search / a.replicates:.3f} s, polish "
                      f"{t_polish / a.replicates:.3f} s a replicate", flush=True)
    e = np.array(every_d)
    print(f"all {e.size} replicates: same AA axis in {np.mean(e < 0.1):.1%}, "
          f"{int(np.sum(e >= 0.1))} in another basin (largest {e.max():.1f}°)")


if __name__ == "__main__":
    main()
