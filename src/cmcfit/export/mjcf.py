"""MuJoCo model (MJCF XML) of a fitted CMC joint.

Hinges in nested bodies with ``pos`` offsets: ``hand`` (fixed to the world, which is the hand TCS)
→ ``cmc_fe_link`` at the FE joint frame, hinge ``cmc_flexion`` about its z → ``cmc_ps_link`` the
offset d along the link's y, hinge ``cmc_pronation`` about y (−y for a left hand) →
``thumb_metacarpal`` (the thumb TCS), hinge ``cmc_abduction`` about the AA axis through the AA joint
frame's origin. The bodies are drawn at the neutral pose (0, mean θ2, 0): ``cmc_pronation`` has
``ref`` = mean θ2, so that ``qpos`` is θ2 itself (MuJoCo turns a hinge by ``qpos − ref``) and the
coordinates are θ1, θ2, θ3 exactly, in radians. Moving bodies carry small placeholder masses; the
geoms are visual only (no contacts). Sites H1..T3 are the markers.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from cmcfit.export._xml import element, num, quat_wxyz, to_text, vec
from cmcfit.export.chain import (
    BODIES,
    COORDINATES,
    HAND_MARKERS,
    THUMB_MARKERS,
    Chain,
    header_lines,
)
from cmcfit.io import atomic_write_bytes
from cmcfit.joint import rot_y

__all__ = ["mjcf_text", "write_mjcf"]

_LINK_MASS, _LINK_INERTIA = 1e-4, 1e-9
_BONE_MASS, _BONE_INERTIA = 1e-2, 1e-6
_BONE_RGBA = "0.92 0.87 0.78 1"
_AXIS_RGBA = {"fe": "0.85 0.2 0.2 1", "ps": "0.2 0.6 0.2 1", "aa": "0.2 0.35 0.85 1"}


def _inertial(body: ET.Element, mass: float, inertia: float) -> None:
    element(body, "inertial", pos="0 0 0", mass=num(mass),
            diaginertia=f"{num(inertia)} {num(inertia)} {num(inertia)}")


def _range(chain: Chain, i: int) -> str:
    return vec(chain.ranges[i])


def _capsule(body: ET.Element, name: str, a: np.ndarray, b: np.ndarray, radius: float,
             rgba: str) -> None:
    element(body, "geom", name=name, type="capsule", fromto=vec(np.concatenate([a, b])),
            size=num(radius), rgba=rgba)


def mjcf_text(chain: Chain) -> str:
    """The MJCF document of a chain (see the module docstring)."""
    root = element(None, "mujoco", model=chain.name)
    element(root, "compiler", angle="radian", autolimits="true")
    default = element(root, "default")
    element(default, "geom", contype="0", conaffinity="0", group="1")
    element(default, "site", type="sphere", size="0.0035", rgba="1 0.5 0 1", group="2")
    world = element(root, "worldbody")
    element(world, "light", name="key", pos="0 -0.3 0.4", dir="0 0.6 -0.8", directional="true")

    H, T = chain.hand_markers, chain.thumb_markers
    hand = element(world, "body", name=BODIES[0])
    _capsule(hand, "third_metacarpal", H[0], H[1], 0.003, _BONE_RGBA)
    _capsule(hand, "second_metacarpal", H[0], H[2], 0.0025, _BONE_RGBA)
    for n, p in zip(HAND_MARKERS, H):
        element(hand, "site", name=n, pos=vec(p))

    fe = chain.fe_frame
    fe_link = element(hand, "body", name=BODIES[1], pos=vec(fe[:3, 3]),
                      quat=vec(quat_wxyz(fe[:3, :3])))
    element(fe_link, "joint", name=COORDINATES[0], type="hinge", pos="0 0 0", axis="0 0 1",
            range=_range(chain, 0))
    _inertial(fe_link, _LINK_MASS, _LINK_INERTIA)
    _capsule(fe_link, "fe_axis", np.array([0, 0, -0.02]), np.array([0, 0, 0.02]), 0.0012,
             _AXIS_RGBA["fe"])
    d = chain.ps_offset_m
    _capsule(fe_link, "fe_aa_offset", np.zeros(3), np.array([0.0, d, 0.0]), 0.0008,
             _AXIS_RGBA["ps"])

    s, ref = chain.ps_sign, float(chain.neutral[1])
    ps_link = element(fe_link, "body", name=BODIES[2], pos=vec(np.array([0.0, d, 0.0])),
                      quat=vec(quat_wxyz(rot_y(s * ref))))
    element(ps_link, "joint", name=COORDINATES[1], type="hinge", pos="0 0 0",
            axis=vec(np.array([0.0, s, 0.0])), ref=num(ref), range=_range(chain, 1))
    _inertial(ps_link, _LINK_MASS, _LINK_INERTIA)
    _capsule(ps_link, "aa_axis", np.array([0, 0, -0.02]), np.array([0, 0, 0.02]), 0.0012,
             _AXIS_RGBA["aa"])

    # the metacarpal's frame is the thumb TCS; its hinge turns about the AA joint frame's z axis,
    # expressed in the TCS, through that frame's origin
    A = chain.thumb_in_aa
    inv = np.linalg.inv(A)
    thumb = element(ps_link, "body", name=BODIES[3], pos=vec(A[:3, 3]),
                    quat=vec(quat_wxyz(A[:3, :3])))
    element(thumb, "joint", name=COORDINATES[2], type="hinge", pos=vec(inv[:3, 3]),
            axis=vec(inv[:3, 2]), range=_range(chain, 2))
    _inertial(thumb, _BONE_MASS, _BONE_INERTIA)
    _capsule(thumb, "thumb_metacarpal_shaft", T[0], (T[1] + T[2]) / 2, 0.003, _BONE_RGBA)
    for n, p in zip(THUMB_MARKERS, T):
        element(thumb, "site", name=n, pos=vec(p))
    return to_text(root, header_lines(chain, "MuJoCo MJCF"))


def write_mjcf(chain: Chain, path: str | os.PathLike) -> Path:
    """Write the MJCF model atomically; returns the path."""
    p = Path(path)
    atomic_write_bytes(p, mjcf_text(chain).encode("utf-8"))
    return p
