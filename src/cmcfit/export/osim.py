"""OpenSim model (``.osim``, OpenSim 4 format) of a fitted CMC joint.

Two joints with an intermediate body, because an OpenSim CustomJoint has one origin and the FE and
AA axes are skew: a PinJoint ``cmc_fe`` (coordinate ``cmc_flexion``) about the FE axis from the
hand to ``cmc_fe_link``, and a CustomJoint ``cmc_ps_aa`` whose parent frame sits the offset d
along the link's y axis, with two body-fixed rotations: ``cmc_pronation`` about that y axis (−y
for a left hand, see :mod:`cmcfit.export.chain`), then ``cmc_abduction`` about the AA axis. The
hand is welded to ground, so ground is the hand TCS. Coordinates are unclamped (the range is the
fitted RoM, for information), so any trial replays.

Examples
--------
>>> from dataclasses import replace
>>> import numpy as np
>>> from cmcfit.export.chain import Chain
>>> from cmcfit.simulate import nominal_hand
>>> hand = nominal_hand()
>>> T = (hand.thumb_markers - hand.model.p_t) @ hand.model.R_t  # T1..T3 in the thumb TCS, mm
>>> model = replace(hand.model, hand_markers_mm=hand.hand_markers, thumb_markers_mm=T)
>>> chain = Chain.from_model(model, np.array([[-40, 40], [80, 95], [-20, 20]]), skew_deg=87)
>>> '<Coordinate name="cmc_pronation">' in osim_text(chain)
True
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

__all__ = ["osim_text", "write_osim"]

#: OpenSim document version written (OpenSim 4.6 reads and writes it).
DOCUMENT_VERSION = "40600"

# Placeholder mass properties (kg, kg m^2): OpenSim needs them, the model is kinematic.
_LINK_MASS, _LINK_INERTIA = 1e-4, 1e-9
_BONE_MASS, _BONE_INERTIA = 1e-2, 1e-6


def _orientation(R: np.ndarray) -> str:
    """OpenSim's frame-fixed x-y-z rotation sequence of a rotation matrix, radians."""
    return vec(Rotation.from_matrix(R).as_euler("XYZ"))


def _frame(parent: ET.Element, name: str, body: str, A: np.ndarray) -> None:
    f = element(parent, "PhysicalOffsetFrame", name=name)
    element(f, "socket_parent", body)
    element(f, "translation", vec(A[:3, 3]))
    element(f, "orientation", _orientation(A[:3, :3]))


def _body(parent: ET.Element, name: str, mass: float, inertia: float) -> None:
    b = element(parent, "Body", name=name)
    element(b, "mass", num(mass))
    element(b, "mass_center", "0 0 0")
    element(b, "inertia", f"{num(inertia)} {num(inertia)} {num(inertia)} 0 0 0")


def _coordinate(parent: ET.Element, chain: Chain, i: int) -> None:
    c = element(parent, "Coordinate", name=COORDINATES[i])
    element(c, "default_value", num(chain.neutral[i]))
    element(c, "range", vec(chain.ranges[i]))
    element(c, "clamped", "false")
    element(c, "locked", "false")


def _axis(parent: ET.Element, name: str, axis: tuple[float, float, float],
          coordinate: str | None) -> None:
    t = element(parent, "TransformAxis", name=name)
    element(t, "coordinates", coordinate or "")
    element(t, "axis", vec(np.array(axis)))
    if coordinate is not None:
        f = element(t, "LinearFunction", name="function")
        element(f, "coefficients", "1 0")


def osim_text(chain: Chain) -> str:
    """The ``.osim`` document of a chain (see the module docstring)."""
    doc = element(None, "OpenSimDocument", Version=DOCUMENT_VERSION)
    model = element(doc, "Model", name=chain.name)
    element(model, "credits", "cmcfit export (Chang & Pollard 2008 thumb CMC model)")
    element(model, "length_units", "meters")
    element(model, "force_units", "N")
    element(model, "Ground", name="ground")
    bodies = element(element(model, "BodySet", name="bodyset"), "objects")
    _body(bodies, "hand", _BONE_MASS, _BONE_INERTIA)
    _body(bodies, "cmc_fe_link", _LINK_MASS, _LINK_INERTIA)
    _body(bodies, "thumb_metacarpal", _BONE_MASS, _BONE_INERTIA)

    joints = element(element(model, "JointSet", name="jointset"), "objects")
    weld = element(joints, "WeldJoint", name="hand_to_ground")
    element(weld, "socket_parent_frame", "ground_offset")
    element(weld, "socket_child_frame", "hand_offset")
    frames = element(weld, "frames")
    _frame(frames, "ground_offset", "/ground", np.eye(4))
    _frame(frames, "hand_offset", "/bodyset/hand", np.eye(4))

    pin = element(joints, "PinJoint", name="cmc_fe")
    element(pin, "socket_parent_frame", "hand_fe_frame")
    element(pin, "socket_child_frame", "cmc_fe_link_offset")
    _coordinate(element(pin, "coordinates"), chain, 0)
    frames = element(pin, "frames")
    _frame(frames, "hand_fe_frame", "/bodyset/hand", chain.fe_frame)
    _frame(frames, "cmc_fe_link_offset", "/bodyset/cmc_fe_link", np.eye(4))

    custom = element(joints, "CustomJoint", name="cmc_ps_aa")
    element(custom, "socket_parent_frame", "cmc_fe_link_ps_frame")
    element(custom, "socket_child_frame", "thumb_metacarpal_aa_frame")
    coords = element(custom, "coordinates")
    _coordinate(coords, chain, 1)
    _coordinate(coords, chain, 2)
    frames = element(custom, "frames")
    offset = np.eye(4)
    offset[1, 3] = chain.ps_offset_m
    _frame(frames, "cmc_fe_link_ps_frame", "/bodyset/cmc_fe_link", offset)
    # the child frame is the AA joint frame (thumb FCS) seen from the metacarpal (thumb TCS)
    _frame(frames, "thumb_metacarpal_aa_frame", "/bodyset/thumb_metacarpal",
           np.linalg.inv(chain.thumb_in_aa))
    st = element(custom, "SpatialTransform")
    _axis(st, "rotation1", (0.0, chain.ps_sign, 0.0), COORDINATES[1])
    _axis(st, "rotation2", (0.0, 0.0, 1.0), COORDINATES[2])
    _axis(st, "rotation3", (1.0, 0.0, 0.0), None)
    for i, name in enumerate(("translation1", "translation2", "translation3")):
        _axis(st, name, tuple(np.eye(3)[i]), None)  # type: ignore[arg-type]

    markers = element(element(model, "MarkerSet", name="markerset"), "objects")
    for body, names, pos in (("hand", HAND_MARKERS, chain.hand_markers),
                             ("thumb_metacarpal", THUMB_MARKERS, chain.thumb_markers)):
        for n, p in zip(names, pos):
            mk = element(markers, "Marker", name=n)
            element(mk, "socket_parent_frame", f"/bodyset/{body}")
            element(mk, "location", vec(p))
            element(mk, "fixed", "true")
    return to_text(doc, header_lines(
        chain, "OpenSim", ("hand", "cmc_fe (PinJoint)", "cmc_fe_link", "cmc_ps_aa (CustomJoint)",
                           "thumb_metacarpal")))


def write_osim(chain: Chain, path: str | os.PathLike) -> Path:
    """Write the ``.osim`` model atomically; returns the path."""
    p = Path(path)
    atomic_write_bytes(p, osim_text(chain).encode("utf-8"))
    return p
