"""URDF model of a fitted CMC joint.

Revolute joints with fixed origin offsets: ``cmc_flexion`` (origin the FE joint frame in ``hand``,
axis z) → ``cmc_fe_link``; ``cmc_pronation`` (origin the offset d along y, axis y, −y for a left
hand) → ``cmc_ps_link``; ``cmc_abduction`` (axis z) → ``cmc_aa_link`` (the AA joint frame), then a
fixed joint to ``thumb_metacarpal`` (the thumb TCS): a URDF joint turns about an axis through the
child's origin, so the metacarpal frame needs its own fixed offset. The six markers are fixed links
named H1..T3. URDF joint values are the coordinates themselves (no reference offset), so they are
θ1, θ2, θ3 exactly, in radians; limits are the fitted RoM (effort and velocity 0: kinematic).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from cmcfit.export._xml import element, num, to_text, vec
from cmcfit.export.chain import COORDINATES, HAND_MARKERS, THUMB_MARKERS, Chain, header_lines
from cmcfit.io import atomic_write_bytes

__all__ = ["urdf_text", "write_urdf"]

_LINK_MASS, _LINK_INERTIA = 1e-4, 1e-9
_BONE_MASS, _BONE_INERTIA = 1e-2, 1e-6


def _link(robot: ET.Element, name: str, mass: float | None = None,
          inertia: float = 0.0) -> None:
    link = element(robot, "link", name=name)
    if mass is not None:
        i = element(link, "inertial")
        element(i, "origin", xyz="0 0 0", rpy="0 0 0")
        element(i, "mass", value=num(mass))
        element(i, "inertia", ixx=num(inertia), ixy="0", ixz="0", iyy=num(inertia), iyz="0",
                izz=num(inertia))


def _origin(joint: ET.Element, A: np.ndarray) -> None:
    # URDF rpy: fixed-axis roll about x, pitch about y, yaw about z (R = Rz Ry Rx)
    element(joint, "origin", xyz=vec(A[:3, 3]),
            rpy=vec(Rotation.from_matrix(A[:3, :3]).as_euler("xyz")))


def _joint(robot: ET.Element, name: str, kind: str, parent: str, child: str, A: np.ndarray,
           axis: np.ndarray | None = None, limits: np.ndarray | None = None) -> None:
    j = element(robot, "joint", name=name, type=kind)
    element(j, "parent", link=parent)
    element(j, "child", link=child)
    _origin(j, A)
    if axis is not None:
        element(j, "axis", xyz=vec(axis))
    if limits is not None:
        element(j, "limit", lower=num(limits[0]), upper=num(limits[1]), effort="0",
                velocity="0")


def _translation(p: np.ndarray) -> np.ndarray:
    A = np.eye(4)
    A[:3, 3] = p
    return A


def urdf_text(chain: Chain) -> str:
    """The URDF document of a chain (see the module docstring)."""
    robot = element(None, "robot", name=chain.name)
    _link(robot, "hand", _BONE_MASS, _BONE_INERTIA)
    _link(robot, "cmc_fe_link", _LINK_MASS, _LINK_INERTIA)
    _link(robot, "cmc_ps_link", _LINK_MASS, _LINK_INERTIA)
    _link(robot, "cmc_aa_link", _LINK_MASS, _LINK_INERTIA)
    _link(robot, "thumb_metacarpal", _BONE_MASS, _BONE_INERTIA)
    z = np.array([0.0, 0.0, 1.0])
    _joint(robot, COORDINATES[0], "revolute", "hand", "cmc_fe_link", chain.fe_frame, z,
           chain.ranges[0])
    _joint(robot, COORDINATES[1], "revolute", "cmc_fe_link", "cmc_ps_link",
           _translation(np.array([0.0, chain.ps_offset_m, 0.0])),
           np.array([0.0, chain.ps_sign, 0.0]), chain.ranges[1])
    _joint(robot, COORDINATES[2], "revolute", "cmc_ps_link", "cmc_aa_link", np.eye(4), z,
           chain.ranges[2])
    _joint(robot, "thumb_metacarpal_fixed", "fixed", "cmc_aa_link", "thumb_metacarpal",
           chain.thumb_in_aa)
    for body, names, pos in (("hand", HAND_MARKERS, chain.hand_markers),
                             ("thumb_metacarpal", THUMB_MARKERS, chain.thumb_markers)):
        for n, p in zip(names, pos):
            _link(robot, n)
            _joint(robot, f"{n}_fixed", "fixed", body, n, _translation(p))
    return to_text(robot, header_lines(
        chain, "URDF", ("hand", "cmc_fe_link", "cmc_ps_link", "cmc_aa_link",
                        "thumb_metacarpal (fixed)")))


def write_urdf(chain: Chain, path: str | os.PathLike) -> Path:
    """Write the URDF model atomically; returns the path."""
    p = Path(path)
    atomic_write_bytes(p, urdf_text(chain).encode("utf-8"))
    return p
