"""Value types of a fitted CMC joint: :class:`JointModel` and :class:`FitResult`.

A model file (schema ``cmcfit.model/1``) is ``FitResult.to_dict()`` written as JSON; a model is read
back with :meth:`JointModel.from_dict`, which needs only the keys that define the kinematics.
Boundary units: mm and degrees.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from cmcfit.errors import InputError
from cmcfit.joint import extract_angles, forward

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.fitting.costs import Evaluation, Weights
    from cmcfit.fitting.motion import RelativeMotion
    from cmcfit.presets import AxisReference

__all__ = ["SCHEMA", "FitResult", "JointModel", "homogeneous"]

SCHEMA = "cmcfit.model/1"


def homogeneous(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """4 × 4 transform from a rotation (3, 3) and a translation (3,), mm."""
    A = np.eye(4)
    A[:3, :3] = R
    A[:3, 3] = p
    return A


@dataclass(frozen=True)
class JointModel:
    """The 13 fixed numbers of a CMC joint model, and what they are for.

    Attributes
    ----------
    R_h : ndarray, shape (3, 3)
        Hand FCS in the hand TCS; its third column is the FE axis ``zh``.
    p_h : ndarray, shape (3,)
        Hand FCS origin (a point of the FE axis) in the hand TCS, mm.
    R_t : ndarray, shape (3, 3)
        Thumb TCS in the thumb FCS; its third row is the AA axis ``zt`` in the thumb TCS.
    p_t : ndarray, shape (3,)
        Thumb TCS origin (marker T1) in the thumb FCS, mm.
    dh_d_mm : float
        Directed DH distance ``d`` of ``Aj = Rz(θ1) Trans(0, d, 0) Ry(θ2) Rz(θ3)`` for the
        reported axis signs, mm.
    d_mm : float
        FE–AA separation with its physical sign (> 0: AA axis distal to the FE axis), mm.
    side : {"right", "left"}
    mirrored : bool
        True when the data were mirrored into the right-hand frame (a left hand).
    method : str
        How the axes were found (``anatomy``, ...).
    """

    R_h: np.ndarray
    p_h: np.ndarray
    R_t: np.ndarray
    p_t: np.ndarray
    dh_d_mm: float
    d_mm: float
    side: str = "right"
    mirrored: bool = False
    method: str = "anatomy"

    @property
    def fe_axis(self) -> np.ndarray:
        """FE axis ``zh`` in the hand TCS, shape (3,)."""
        return self.R_h[:, 2]

    @property
    def aa_axis(self) -> np.ndarray:
        """AA axis ``zt`` in the thumb TCS, shape (3,)."""
        return self.R_t[2, :]

    @property
    def A_h(self) -> np.ndarray:
        """Hand FCS in the hand TCS, 4 × 4, mm."""
        return homogeneous(self.R_h, self.p_h)

    @property
    def A_t(self) -> np.ndarray:
        """Thumb TCS in the thumb FCS, 4 × 4, mm."""
        return homogeneous(self.R_t, self.p_t)

    @classmethod
    def from_evaluation(
        cls, ev: Evaluation, *, side: str, mirrored: bool, method: str
    ) -> JointModel:
        """Model of an evaluated candidate (canonical frames, locations)."""
        return cls(
            R_h=ev.R_h.copy(),
            p_h=ev.loc.p_h.copy(),
            R_t=ev.R_t.copy(),
            p_t=ev.p_t,
            dh_d_mm=float(ev.loc.d),
            d_mm=float(ev.loc.d_physical),
            side=side,
            mirrored=mirrored,
            method=method,
        )

    def angles(self, motion: RelativeMotion) -> np.ndarray:
        """Joint angles of the model for prepared data, positive-θ2 branch.

        Returns
        -------
        ndarray, shape (n, 3)
            (θ1 FE, θ2 PS, θ3 AA), radians, for the usable samples of ``motion``.
        """
        return extract_angles(motion.R, self.R_h, self.R_t)

    def thumb_pose(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Thumb TCS pose in the hand TCS for joint angles (n, 3), radians → (R, p mm)."""
        return forward(theta, self.R_h, self.p_h, self.R_t, self.p_t, self.dh_d_mm)

    def to_dict(self) -> dict[str, Any]:
        """The kinematic keys of a model file."""
        return {
            "schema": SCHEMA,
            "method": self.method,
            "side": self.side,
            "mirrored": bool(self.mirrored),
            "fe_axis": _list(self.fe_axis),
            "aa_axis": _list(self.aa_axis),
            "A_h": _list(self.A_h),
            "A_t": _list(self.A_t),
            "d_mm": float(self.d_mm),
            "dh_d_mm": float(self.dh_d_mm),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = "<dict>") -> JointModel:
        """Read a model from a model-file dictionary; errors name ``source``."""
        if not isinstance(data, dict):
            raise InputError(source, "not a cmcfit model (expected a JSON object)")
        schema = data.get("schema")
        if schema != SCHEMA:
            raise InputError(source, f"not a cmcfit model file (schema {schema!r}, "
                                     f"expected {SCHEMA!r})")
        try:
            A_h = np.asarray(data["A_h"], dtype=float)
            A_t = np.asarray(data["A_t"], dtype=float)
            d_mm = float(data["d_mm"])
            dh_d = float(data.get("dh_d_mm", d_mm))
            side = str(data.get("side", "right"))
            mirrored = bool(data.get("mirrored", side == "left"))
            method = str(data.get("method", "anatomy"))
        except KeyError as exc:
            raise InputError(source, f"model file lacks the key {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise InputError(source, f"malformed model file ({exc})") from None
        for name, A in (("A_h", A_h), ("A_t", A_t)):
            if A.shape != (4, 4) or not np.all(np.isfinite(A)):
                raise InputError(source, f"`{name}` must be a finite 4x4 matrix, got shape "
                                         f"{A.shape}")
            R = A[:3, :3]
            if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
                raise InputError(source, f"`{name}` does not hold a rotation")
        if side not in ("right", "left"):
            raise InputError(source, f"`side` must be 'right' or 'left', got {side!r}")
        return cls(R_h=A_h[:3, :3], p_h=A_h[:3, 3], R_t=A_t[:3, :3], p_t=A_t[:3, 3],
                   dh_d_mm=dh_d, d_mm=d_mm, side=side, mirrored=mirrored, method=method)


def _list(a: np.ndarray) -> list:
    return np.asarray(a, dtype=float).tolist()


def _deg(x: float) -> float:
    return float(np.rad2deg(x))


@dataclass(frozen=True)
class FitResult:
    """A fitted hand: the model, its numbers on all the data used, and the fitting diagnostics.

    Attributes
    ----------
    model : JointModel
    evaluation : Evaluation
        The final model evaluated on all repetitions together (angles in radians).
    rms_mm : float
        Marker reconstruction RMS over all thumb markers and samples (explicit residuals), mm.
    weights : Weights
    reference : AxisReference
    n_samples, n_dropped : int
        Usable samples, and samples dropped for missing markers.
    optimizer, repetitions, cross_validation : dict
        Diagnostics as written to the model file.
    rms_2dof_mm : float
        Reconstruction RMS of the 2-DOF model (θ2 fixed to its mean) at the same axes, mm.
    objective : dict
        What the search minimised (``name``) and its value on all the data (``value``).
    elapsed_s : float
        Wall time of the fit, s.
    """

    model: JointModel
    evaluation: Evaluation
    rms_mm: float
    weights: Weights
    reference: AxisReference
    n_samples: int
    n_dropped: int
    optimizer: dict
    repetitions: list
    cross_validation: dict
    rms_2dof_mm: float = float("nan")
    objective: dict = field(default_factory=dict)
    elapsed_s: float = field(default=0.0, compare=False)

    @property
    def skew_deg(self) -> float:
        """Mean θ2, degrees: the angle from the positive FE axis to the positive AA axis."""
        return _deg(self.evaluation.theta[:, 1].mean())

    @property
    def rom_deg(self) -> dict[str, float]:
        """Range of motion of each DOF, degrees."""
        r1, r2, r3 = self.evaluation.ranges  # shortest arcs unless the literal problem was fitted
        return {"fe": _deg(r1), "aa": _deg(r3), "ps": _deg(r2)}

    def to_dict(self) -> dict[str, Any]:
        """The whole model file (schema ``cmcfit.model/1``)."""
        out = self.model.to_dict()
        out.update({
            "skew_deg": self.skew_deg,
            "rom_deg": self.rom_deg,
            "rms_mm": float(self.rms_mm),
            "rms_2dof_mm": float(self.rms_2dof_mm),
            "objective": self.objective,
            "cost": {k: float(v) for k, v in self.evaluation.terms.items()},
            "n_samples": int(self.n_samples),
            "n_dropped": int(self.n_dropped),
            "weights": self.weights.to_dict(),
            "reference": self.reference.to_dict(),
            "optimizer": self.optimizer,
            "repetitions": self.repetitions,
            "cross_validation": self.cross_validation,
            "elapsed_s": float(self.elapsed_s),
        })
        return out
