"""Exports in their loaders over a phantom cohort: how far each loader's markers are from cmcfit's
forward kinematics on every usable sample of a trial, and how long writing takes.

    python benchmarks/bench_export.py [--subjects 3]

Needs ``opensim``, ``mujoco`` and ``yourdfpy`` (the test extra). Prints one row per hand: the
largest thumb-marker distance from the forward kinematics per loader (mm), the RMS distance of the
exported thumb markers from the recorded (never mirrored) ones, the same for the model's own
mirrored frame (large for a left hand), and the time to write the three files.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np
import opensim as osim
import yourdfpy

import cmcfit
from cmcfit.export import COORDINATES, export_model
from cmcfit.frames import points_in_frame, tcs_from_markers
from cmcfit.io import read_trial, resolve_map
from cmcfit.simulate import PhantomOptions, simulate_cohort

THUMB = ("T1", "T2", "T3")
F = np.array([1.0, 1.0, -1.0])


def _opensim(path: Path, theta: np.ndarray) -> np.ndarray:
    model = osim.Model(str(path))
    state = model.initSystem()
    cs, ms = model.getCoordinateSet(), model.getMarkerSet()
    out = []
    for q in theta:
        for n, v in zip(COORDINATES, q):
            cs.get(n).setValue(state, float(v), False)
        model.realizePosition(state)
        out.append([[ms.get(n).getLocationInGround(state).get(j) for j in range(3)]
                    for n in THUMB])
    return np.array(out) * 1000.0


def _mujoco(path: Path, theta: np.ndarray) -> np.ndarray:
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    out = []
    for q in theta:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        out.append([d.site(n).xpos.copy() for n in THUMB])
    return np.array(out) * 1000.0


def _urdf(path: Path, theta: np.ndarray) -> np.ndarray:
    robot = yourdfpy.URDF.load(str(path), load_meshes=False)
    out = []
    for q in theta:
        robot.update_cfg(dict(zip(COORDINATES, q)))
        out.append([robot.get_transform(n, "hand")[:3, 3] for n in THUMB])
    return np.array(out) * 1000.0


def _rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=-1))))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subjects", type=int, default=3)
    args = ap.parse_args()
    osim.Logger.setLevelString("error")
    osim.Logger.removeFileSink()  # no opensim.log in the working directory
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        truth = simulate_cohort(d, n_subjects=args.subjects,
                                options=PhantomOptions(n_samples=1500), seed=11)
        print(f"{'hand':<10} {'samples':>7} {'osim':>9} {'mjcf':>9} {'urdf':>9} "
              f"{'vs rec.':>8} {'mirrored':>8} {'write':>7}")
        print(f"{'':<10} {'':>7} {'max mm':>9} {'max mm':>9} {'max mm':>9} "
              f"{'rms mm':>8} {'rms mm':>8} {'ms':>7}")
        worst = 0.0
        for h in truth["hands"]:
            key = f"{h['subject']}_{h['side']}"
            protocol = d / f"protocol_{h['side']}.toml"
            result = cmcfit.fit_hand([d / t for t in h["trials"]], marker_map=protocol)
            cmcfit.save_model(result, d / f"{key}.json")
            model = cmcfit.load_model(d / f"{key}.json")
            t0 = time.perf_counter()
            paths = export_model(d / f"{key}.json", "all", d / key)
            write_ms = 1000 * (time.perf_counter() - t0)
            trial = d / h["trials"][0]
            ja = cmcfit.angles(model, trial, marker_map=protocol)
            ok = np.flatnonzero(np.isfinite(ja.theta[:, 0]))
            theta = ja.theta[ok]
            fk = model.thumb_markers_in_hand(theta)
            real = fk * F if model.mirrored else fk
            errs = [np.abs(f(p, theta) - real).max()
                    for f, p in zip((_opensim, _mujoco, _urdf), paths)]
            worst = max(worst, *errs)
            m = resolve_map(protocol).apply(read_trial(trial))[ok]
            R, o, _ = tcs_from_markers(m[:, 0], m[:, 1], m[:, 2])
            rec = points_in_frame(R, o, m)[:, 3:]
            print(f"{key:<10} {ok.size:>7} {errs[0]:>9.1e} {errs[1]:>9.1e} {errs[2]:>9.1e} "
                  f"{_rms(real, rec):>8.2f} {_rms(fk, rec):>8.2f} {write_ms:>7.1f}")
        print(f"largest loader deviation from cmcfit's forward kinematics: {worst:.1e} mm")


if __name__ == "__main__":
    main()
