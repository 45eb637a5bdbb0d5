"""The fitted joint as the kinematic chain every export writes (OpenSim, MuJoCo, URDF).

A fitted model ``Am(k) = Ah · Aj(k) · At`` with ``Aj = Rz(θ1) · Trans(0, d, 0) · Ry(θ2) · Rz(θ3)``
(docs/conventions.md) becomes four bodies and three hinges:

    hand (the hand TCS, fixed; H1, H2, H3 on it)
      └─ cmc_flexion: hinge about z of the FE joint frame ``Ah`` (the FE axis), θ1
         cmc_fe_link (massless-looking link)
           └─ offset d along its y axis (the common perpendicular), then
              cmc_pronation: hinge about that y axis (the PS axis), θ2
              cmc_ps_link
                └─ cmc_abduction: hinge about z (the AA axis), θ3
                   thumb_metacarpal (the thumb TCS, at ``At`` from the AA joint frame; T1..T3)

Frames state their direction (``A_<to>_<from>``): ``Ah`` is ``A_handTCS_handFCS`` (the FE joint
frame in the hand body), ``Aj(k)`` is ``A_handFCS_thumbFCS`` and ``At`` is
``A_thumbFCS_thumbTCS`` (the thumb body in the AA joint frame), so a body's pose in its parent is
the product of the transforms between them, neighbours cancelling.

The coordinates are exactly θ1, θ2, θ3 as ``cmcfit angles`` reports them, in radians, under the
names of :data:`COORDINATES` in every format: no offset to add.

Units are metres. A model fitted to a left hand holds everything in the mirrored (right-hand)
frame; the chain is un-mirrored so that the export is the real left hand. Seen in a segment's
TCS, mirroring the lab is ``F = diag(1, 1, −1)`` (the TCS recipe keeps x and y and flips z), for
the hand and the thumb alike, so the left hand's pose is ``F · Am · F = (F Ah F) · (F Aj F) ·
(F At F)`` with ``F Aj F = Rz(θ1) · Trans(0, d, 0) · Ry(−θ2) · Rz(θ3)``: the joint frames are
mirrored into proper rotations, the marker positions are reflected, and the PS hinge turns about
−y. A mirror is not a rotation: axes of rotation are pseudovectors and change sense under it, so
the left chain cannot be the right one with a reflected matrix (an improper frame no loader
accepts), and the same θ still means flexion, pronation and abduction.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cmcfit.errors import InputError
from cmcfit.joint import rot_y, rot_z
from cmcfit.model import JointModel

__all__ = [
    "BODIES",
    "COORDINATES",
    "HAND_MARKERS",
    "THUMB_MARKERS",
    "Chain",
    "chain_from_dict",
    "chain_from_file",
    "header_lines",
]

#: Coordinate names of θ1 (FE), θ2 (PS), θ3 (AA), the same in every format.
COORDINATES = ("cmc_flexion", "cmc_pronation", "cmc_abduction")
#: Body (link) names, proximal to distal.
BODIES = ("hand", "cmc_fe_link", "cmc_ps_link", "thumb_metacarpal")
HAND_MARKERS = ("H1", "H2", "H3")
THUMB_MARKERS = ("T1", "T2", "T3")

_F = np.diag([1.0, 1.0, -1.0])
_F4 = np.diag([1.0, 1.0, -1.0, 1.0])


@dataclass(frozen=True)
class Chain:
    """The exported chain: frames in metres, angles in radians, a left hand un-mirrored.

    Attributes
    ----------
    name : str
        Model name written into the files.
    fe_frame : ndarray, shape (4, 4)
        FE joint frame (the hand FCS) in the hand body (hand TCS), m; its z axis is the FE axis.
    ps_offset_m : float
        Offset from the FE joint frame to the PS joint along the FE link's y axis, m (the DH d).
    ps_sign : float
        +1: the PS hinge turns about +y of the FE link (right hand); −1: about −y (left hand).
    thumb_in_aa : ndarray, shape (4, 4)
        Thumb TCS (the metacarpal body) in the AA joint frame (the thumb FCS), m.
    hand_markers : ndarray, shape (3, 3)
        H1, H2, H3 in the hand body, m.
    thumb_markers : ndarray, shape (3, 3)
        T1, T2, T3 in the metacarpal body, m.
    ranges : ndarray, shape (3, 2)
        [min, max] of θ1, θ2, θ3 over the fitted samples, radians.
    neutral : ndarray, shape (3,)
        The pose the files are drawn in (0, mean θ2, 0), radians.
    side : {"right", "left"}
    source : str
        The model file.
    """

    name: str
    fe_frame: np.ndarray
    ps_offset_m: float
    ps_sign: float
    thumb_in_aa: np.ndarray
    hand_markers: np.ndarray
    thumb_markers: np.ndarray
    ranges: np.ndarray
    neutral: np.ndarray
    side: str
    source: str

    @classmethod
    def from_model(
        cls,
        model: JointModel,
        ranges_deg: np.ndarray,
        *,
        skew_deg: float,
        name: str = "cmc",
        source: str = "<model>",
    ) -> Chain:
        """Chain of a fitted model.

        Parameters
        ----------
        model : JointModel
            With ``hand_markers_mm`` and ``thumb_markers_mm``.
        ranges_deg : ndarray, shape (3, 2)
            [min, max] of θ1, θ2, θ3, degrees.
        skew_deg : float
            Mean θ2, degrees (the neutral pose of the files).
        name, source : str

        Raises
        ------
        InputError
            If the model lacks the marker positions.
        """
        for key in ("hand_markers_mm", "thumb_markers_mm"):
            if getattr(model, key) is None:
                raise InputError(source, f"model file lacks `{key}` (written by an older "
                                         "cmcfit: fit the hand again to export it)")
        assert model.hand_markers_mm is not None and model.thumb_markers_mm is not None
        fe = model.A_h
        at = model.A_t
        H = np.asarray(model.hand_markers_mm, dtype=float)
        T = np.asarray(model.thumb_markers_mm, dtype=float)
        sign = 1.0
        if model.mirrored:
            fe, at = _F4 @ fe @ _F4, _F4 @ at @ _F4
            H, T = H @ _F, T @ _F
            sign = -1.0
        fe, at = fe.copy(), at.copy()
        fe[:3, 3] /= 1000.0
        at[:3, 3] /= 1000.0
        r = np.deg2rad(np.asarray(ranges_deg, dtype=float))
        return cls(name=name, fe_frame=fe, ps_offset_m=float(model.dh_d_mm) / 1000.0,
                   ps_sign=sign, thumb_in_aa=at, hand_markers=H / 1000.0,
                   thumb_markers=T / 1000.0, ranges=r,
                   neutral=np.array([0.0, np.deg2rad(skew_deg), 0.0]), side=model.side,
                   source=source)

    @property
    def mirrored_fit(self) -> bool:
        """True when the model was fitted mirrored (a left hand) and un-mirrored here."""
        return self.ps_sign < 0

    def body_poses(self, theta: np.ndarray) -> dict[str, np.ndarray]:
        """Pose of each body in the hand body for joint angles.

        Parameters
        ----------
        theta : ndarray, shape (n, 3)
            (θ1, θ2, θ3), radians.

        Returns
        -------
        dict of str to ndarray, shape (n, 4, 4)
            By :data:`BODIES` name, m.
        """
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        n = theta.shape[0]
        fe_link = self.fe_frame @ _rot4(rot_z(theta[:, 0]))
        offset = np.eye(4)
        offset[1, 3] = self.ps_offset_m
        ps_link = fe_link @ offset @ _rot4(rot_y(self.ps_sign * theta[:, 1]))
        thumb = ps_link @ _rot4(rot_z(theta[:, 2])) @ self.thumb_in_aa
        return {"hand": np.broadcast_to(np.eye(4), (n, 4, 4)), "cmc_fe_link": fe_link,
                "cmc_ps_link": ps_link, "thumb_metacarpal": thumb}

    def marker_positions(self, theta: np.ndarray) -> np.ndarray:
        """H1, H2, H3, T1, T2, T3 in the hand body for joint angles (n, 3) radians → (n, 6, 3) m."""
        A = self.body_poses(theta)["thumb_metacarpal"]
        T = A[:, None, :3, 3] + np.einsum("nij,mj->nmi", A[:, :3, :3], self.thumb_markers)
        H = np.broadcast_to(self.hand_markers, (T.shape[0], 3, 3))
        return np.concatenate([H, T], axis=1)


def _rot4(R: np.ndarray) -> np.ndarray:
    out = np.zeros(R.shape[:-2] + (4, 4))
    out[..., :3, :3] = R
    out[..., 3, 3] = 1.0
    return out


def chain_from_dict(data: dict[str, Any], *, name: str = "cmc", source: str = "<dict>") -> Chain:
    """Chain of a model-file dictionary (schema ``cmcfit.model/1``); errors name ``source``."""
    model = JointModel.from_dict(data, source=source)
    ranges = data.get("angle_range_deg")
    try:
        if not isinstance(ranges, dict):
            raise TypeError("missing")
        r = np.array([ranges[k] for k in ("fe", "ps", "aa")], dtype=float)
        skew = float(data["skew_deg"])
    except (KeyError, TypeError, ValueError):
        raise InputError(source, "model file lacks `angle_range_deg` or `skew_deg` (written by "
                                 "an older cmcfit: fit the hand again to export it)") from None
    if r.shape != (3, 2) or not np.all(np.isfinite(r)) or np.any(r[:, 0] > r[:, 1]):
        raise InputError(source, "`angle_range_deg` must give [min, max] for fe, ps and aa")
    return Chain.from_model(model, r, skew_deg=skew, name=name, source=source)


def chain_from_file(path: str | os.PathLike) -> Chain:
    """Chain of a model file; the model name is the file's stem."""
    from cmcfit.io.results import read_json

    p = Path(path)
    name = "".join(c if c.isalnum() or c in "_-" else "_" for c in p.stem) or "cmc"
    return chain_from_dict(read_json(p), name=name, source=str(p))


def header_lines(chain: Chain, fmt: str, bodies: tuple[str, ...] = BODIES) -> list[str]:
    """What every exported file says about itself (written as a comment)."""
    names = ", ".join(f"{c} = θ{i + 1}" for i, c in enumerate(COORDINATES))
    if chain.mirrored_fit:
        side = ("left hand, exported as a left hand (un-mirrored: the fit ran in the mirrored "
                "frame; the PS hinge turns about -y of cmc_fe_link)")
    else:
        side = "right hand"
    return [
        (f"cmcfit {fmt} export of {Path(chain.source).name}: thumb CMC joint, Chang & Pollard "
        "(2008) model."),
        f"Side: {side}.",
        ("Units: metres, radians, kg. Root frame = the hand TCS (origin H1, x to H2, z = x "
        "cross (H3 - H1)); thumb_metacarpal frame = the thumb TCS (T1, T2, T3)."),
        (f"Coordinates: {names} (FE, PS, AA), exactly the angles `cmcfit angles` reports, "
        "no offsets. Ranges: the fitted range of motion."),
        f"Chain: {' -> '.join(bodies)}; markers H1..H3 on hand, T1..T3 on thumb_metacarpal.",
        "Masses and inertias are small placeholders: a kinematic model, not a dynamic one.",
    ]
