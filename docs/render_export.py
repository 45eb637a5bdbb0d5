"""Render the picture of docs/export.md: a phantom hand fitted, exported to MJCF, drawn by MuJoCo.

Run from the repository root (needs ``pip install mujoco`` and an EGL or OSMesa OpenGL):

    MUJOCO_GL=egl python docs/render_export.py

It simulates the nominal phantom hand, fits it, exports the model with ``cmcfit export --format
mjcf``, and renders three poses offscreen (neutral, flexed, abducted) side by side into
docs/export-mujoco.png. It prints what it did.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
from PIL import Image, ImageDraw

import cmcfit
from cmcfit.export import chain_from_file, export_model
from cmcfit.simulate import PhantomOptions, simulate_cohort

OUT = Path(__file__).resolve().parent / "export-mujoco.png"
AZIMUTH, ELEVATION = 200.0, -50.0
_SKY = ('<visual><headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6"/></visual>'
        '<asset><texture type="skybox" builtin="gradient" rgb1="1 1 1" rgb2="0.82 0.85 0.9" '
        'width="64" height="64"/></asset>')


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        truth = simulate_cohort(d, options=PhantomOptions(n_samples=3000), seed=3,
                                sides=("right",))
        hand = truth["hands"][0]
        result = cmcfit.fit_hand([d / t for t in hand["trials"]],
                                 marker_map=d / "protocol_right.toml")
        cmcfit.save_model(result, d / "S01_right.json")
        (path,) = export_model(d / "S01_right.json", "mjcf", d / "S01_right.mjcf.xml")
        chain = chain_from_file(d / "S01_right.json")
        xml = path.read_text().replace("<worldbody>", _SKY + "<worldbody>", 1)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    lo, hi = chain.ranges[:, 0], chain.ranges[:, 1]
    poses = [("neutral", chain.neutral),
             ("cmc_flexion at its fitted maximum", chain.neutral + [hi[0], 0, 0]),
             ("cmc_abduction at its fitted minimum", chain.neutral + [0, 0, lo[2]])]
    renderer = mujoco.Renderer(model, height=420, width=480)
    points = np.concatenate([chain.marker_positions(q[None])[0] for _, q in poses])
    cam = mujoco.MjvCamera()
    cam.lookat[:] = (points.min(axis=0) + points.max(axis=0)) / 2
    cam.distance = 2.2 * float(np.ptp(points, axis=0).max())
    cam.azimuth, cam.elevation = AZIMUTH, ELEVATION
    opt = mujoco.MjvOption()
    opt.sitegroup[2] = 1
    panels = []
    for label, q in poses:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        renderer.update_scene(data, camera=cam, scene_option=opt)
        img = Image.fromarray(renderer.render())
        ImageDraw.Draw(img).text((10, 10), label, fill=(20, 20, 20), font_size=16)
        panels.append(np.asarray(img))
    legend = Image.new("RGB", (3 * 480, 30), (255, 255, 255))
    ImageDraw.Draw(legend).text(
        (10, 6), "red: FE axis (cmc_flexion)   green: offset d along the PS axis "
        "(cmc_pronation turns about it)   blue: AA axis (cmc_abduction)   orange: markers "
        "H1-H3, T1-T3", fill=(20, 20, 20), font_size=15)
    Image.fromarray(np.vstack([np.hstack(panels), np.asarray(legend)])).save(OUT)
    deg = np.rad2deg(chain.ranges)
    print(f"fitted: d = {result.model.d_mm:.2f} mm, skew = {result.skew_deg:.1f} deg, "
          f"ranges (deg) FE {deg[0].round(1)}, PS {deg[1].round(1)}, AA {deg[2].round(1)}")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
