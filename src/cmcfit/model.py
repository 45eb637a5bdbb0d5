"""Value types of a fitted CMC joint: :class:`JointModel` and :class:`FitResult`.

A model file (schema ``cmcfit.model/1``, described in docs/method.md) is ``FitResult.to_dict()``
written as JSON. :meth:`FitResult.from_dict` reads the whole file back into the same object;
:meth:`JointModel.from_dict` needs only the keys that define the kinematics.
Boundary units: mm and degrees.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from cmcfit.errors import InputError
from cmcfit.joint import extract_angles, forward
from cmcfit.names import SIDES
from cmcfit.options import Weights
from cmcfit.results import (
    CalibratedCone,
    CrossValidation,
    JointFit,
    Objective,
    Quality,
    RangeOfMotion,
    RepetitionFit,
    SearchDiagnostics,
    StudyRecord,
    Uncertainty,
    json_float,
)

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.fitting.costs import Evaluation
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

    The two fixed transforms point in opposite directions (as in the paper, ``Am = Ah · Aj ·
    At``): ``R_h``/``p_h`` map hand-FCS coordinates to hand-TCS coordinates (``R_handTCS_handFCS``,
    the pose of the hand FCS in the hand TCS), ``R_t``/``p_t`` map thumb-TCS coordinates to
    thumb-FCS coordinates (``R_thumbFCS_thumbTCS``, the pose of the thumb TCS in the thumb FCS).

    Attributes
    ----------
    R_h : ndarray, shape (3, 3)
        ``R_handTCS_handFCS``: hand FCS in the hand TCS; its third column is the FE axis ``zh``
        (hand TCS).
    p_h : ndarray, shape (3,)
        Hand FCS origin (a point of the FE axis) in the hand TCS, mm.
    R_t : ndarray, shape (3, 3)
        ``R_thumbFCS_thumbTCS``: thumb TCS in the thumb FCS; its third row is the AA axis ``zt``
        in the thumb TCS.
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
    hand_markers_mm : ndarray, shape (3, 3), optional
        Rows H1, H2, H3: their mean positions in the hand TCS over the fitted samples, mm
        (mirrored like everything else for a left hand). Model file key ``hand_markers_mm``.
    thumb_markers_mm : ndarray, shape (3, 3), optional
        Rows T1, T2, T3 in the thumb TCS, mm: the marker positions the location least squares
        solved for (``qi − q1``, so T1 is the origin), the ones the model's forward kinematics
        moves. Model file key ``thumb_markers_mm``.
    marker_map : dict, optional
        The marker map the model was fitted with (model file key ``marker_map``): ``labels``
        (protocol name → file label), ``h3_side``, ``segments`` (when a segment has more than
        three markers) and ``given`` (the ``--map`` text or protocol path as given, when there
        was one). ``cmcfit angles`` reads a trial with it (:meth:`MarkerMap.from_model
        <cmcfit.io.markermap.MarkerMap.from_model>`); None in model files written before.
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
    hand_markers_mm: np.ndarray | None = None
    thumb_markers_mm: np.ndarray | None = None
    marker_map: dict[str, Any] | None = field(default=None, compare=False)

    def __eq__(self, other: object) -> bool:
        """Equal models: the same model-file keys (arrays compared by value)."""
        if not isinstance(other, JointModel):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]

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
            thumb_markers_mm=ev.loc.q - ev.loc.q[0],
        )

    def thumb_markers_in_hand(self, theta: np.ndarray) -> np.ndarray:
        """T1, T2, T3 in the hand TCS for joint angles (n, 3), radians → (n, 3, 3), mm.

        The forward kinematics of :meth:`thumb_pose` applied to ``thumb_markers_mm``.
        """
        if self.thumb_markers_mm is None:
            raise ValueError("this model holds no thumb marker positions (`thumb_markers_mm`)")
        R, p = self.thumb_pose(theta)
        return p[:, None, :] + np.einsum("nij,mj->nmi", R, self.thumb_markers_mm)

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
        out: dict[str, Any] = {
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
        for key, names, value in _marker_entries(self):
            if value is not None:
                out[key] = {n: _list(v) for n, v in zip(names, value)}
        if self.marker_map is not None:
            out["marker_map"] = dict(self.marker_map)
        return out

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
        if side not in SIDES:
            raise InputError(source, f"`side` must be 'right' or 'left', got {side!r}")
        markers = {key: _read_markers(data, key, names, source)
                   for key, names in (("hand_markers_mm", _HAND), ("thumb_markers_mm", _THUMB))}
        mmap = data.get("marker_map")
        if mmap is not None and not (isinstance(mmap, dict)
                                     and isinstance(mmap.get("labels"), dict)):
            raise InputError(source, "`marker_map` must be a table with `labels`, got "
                                     f"{mmap!r}")
        return cls(marker_map=mmap, R_h=A_h[:3, :3], p_h=A_h[:3, 3], R_t=A_t[:3, :3], p_t=A_t[:3, 3],
                   dh_d_mm=dh_d, d_mm=d_mm, side=side, mirrored=mirrored, method=method,
                   **markers)


_HAND = ("H1", "H2", "H3")
_THUMB = ("T1", "T2", "T3")


def _marker_entries(m: JointModel) -> tuple:
    return (("hand_markers_mm", _HAND, m.hand_markers_mm),
            ("thumb_markers_mm", _THUMB, m.thumb_markers_mm))


def _read_markers(data: dict, key: str, names: tuple, source: str) -> np.ndarray | None:
    """An optional ``{"H1": [x, y, z], ...}`` entry of a model file as a (3, 3) array, mm."""
    if key not in data:
        return None
    entry = data[key]
    try:
        if not isinstance(entry, dict) or set(entry) != set(names):
            raise ValueError(f"expected the keys {', '.join(names)}")
        out = np.array([entry[n] for n in names], dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(source, f"malformed `{key}` ({exc})") from None
    if out.shape != (3, 3) or not np.all(np.isfinite(out)):
        raise InputError(source, f"`{key}` must give three finite numbers per marker")
    return out


def _list(a: np.ndarray) -> list:
    return np.asarray(a, dtype=float).tolist()


@dataclass(frozen=True, repr=False)
class FitResult:
    """A fitted hand: the model, its numbers on all the data used, and the fitting diagnostics.

    A model file is :meth:`to_dict` written as JSON; :meth:`from_dict` reads it back into the
    same object (everything but :attr:`evaluation`, which holds per-sample arrays and is not
    written).

    Attributes
    ----------
    model : JointModel
    rms_mm : float
        Marker reconstruction RMS over all thumb markers and samples (explicit residuals), mm.
    rms_2dof_mm : float
        Reconstruction RMS of the 2-DOF model (θ2 fixed to its mean) at the same axes, mm.
    skew_deg : float
        Mean θ2 on all the data, degrees: the angle from the positive FE axis to the positive
        AA axis.
    rom_deg : RangeOfMotion
        Range of motion of each DOF on all the data, degrees.
    cost : dict of str to float
        Anatomy cost terms (``total``, ``ps``, ``rom``, ``d``) on all the data.
    objective : Objective
        What the search minimised and its value on all the data.
    weights : Weights
    reference : AxisReference
        Hemisphere centres of the search and of the reported axis signs.
    n_samples, n_dropped : int
        Usable samples, and samples dropped for missing markers, over the repetitions.
    optimizer : SearchDiagnostics
        The search options that ran and what the search did.
    repetitions : tuple of RepetitionFit
        Each repetition fitted alone.
    cross_validation : CrossValidation
    elapsed_s : float
        Wall time of the fit, s (not compared).
    evaluation : Evaluation or None
        The final model evaluated on all repetitions together (angles in radians); None for a
        result read from a file.
    study : StudyRecord or None
        Where the model came from, for a model of a study.
    quality : Quality or None
        The verdict on the fit's trustworthiness (:mod:`cmcfit.fitting.verdict`,
        docs/verdict.md): model file key ``quality`` = ``{verdict, reasons: [{code, value,
        message, severity}]}``. Every fit sets it; None for a model file written before it
        existed.
    angle_range_deg : dict of str to (float, float) or None
        [min, max] of each angle (``fe``, ``ps``, ``aa``) over the fitted samples, degrees: the
        coordinate ranges of the exported models (:mod:`cmcfit.export`).
    uncertainty : Uncertainty or None
        The moving-block bootstrap of the fit (:mod:`cmcfit.uncertainty`), written only when
        computed (model file key ``uncertainty``).
    cone : CalibratedCone or None
        The calibrated 95 % cones about the axes (:mod:`cmcfit.fitting.cone`, docs/validation.md):
        what the distance to the truth can be, measured on phantoms; model file key ``cone``.
        Every search method's fit sets it; None for ``constant`` and for older model files.
    joint : JointFit or None
        With ``repetitions="joint"``: the search over the joined samples, which gave the model
        (``repetitions`` then holds each repetition's own fit as a diagnostic); model file keys
        ``repetitions_mode: "joint"`` and ``joint``, written only then.
    spec : FitSpec or None
        The settings the fit ran with (:class:`cmcfit.fitting.spec.FitSpec`: what the
        bootstrap prepares and refits the trials by); None for a result read from a file
        (:meth:`cmcfit.fitting.spec.FitSpec.from_result` rebuilds what the file records).
    """

    model: JointModel
    rms_mm: float
    rms_2dof_mm: float
    skew_deg: float
    rom_deg: RangeOfMotion
    cost: dict[str, float]
    objective: Objective
    weights: Weights
    reference: AxisReference
    n_samples: int
    n_dropped: int
    optimizer: SearchDiagnostics
    repetitions: tuple[RepetitionFit, ...]
    cross_validation: CrossValidation
    elapsed_s: float = field(default=0.0, compare=False)
    evaluation: Evaluation | None = field(default=None, compare=False)
    study: StudyRecord | None = None
    quality: Quality | None = None
    angle_range_deg: dict[str, tuple[float, float]] | None = None
    uncertainty: Uncertainty | None = None
    joint: JointFit | None = None
    cone: CalibratedCone | None = None
    spec: Any = field(default=None, compare=False)

    @property
    def repetitions_mode(self) -> str:
        """``joint`` (one search over the joined samples) or ``cross-validate``."""
        return "cross-validate" if self.joint is None else "joint"

    def to_dict(self) -> dict[str, Any]:
        """The whole model file (schema ``cmcfit.model/1``)."""
        out = self.model.to_dict()
        out.update({
            "skew_deg": float(self.skew_deg),
            "rom_deg": self.rom_deg.to_dict(),
            "rms_mm": float(self.rms_mm),
            "rms_2dof_mm": float(self.rms_2dof_mm),
            "objective": self.objective.to_dict(),
            "cost": {k: float(v) for k, v in self.cost.items()},
            "n_samples": int(self.n_samples),
            "n_dropped": int(self.n_dropped),
            "weights": self.weights.to_dict(),
            "reference": self.reference.to_dict(),
            "optimizer": self.optimizer.to_dict(),
            "repetitions": [r.to_dict() for r in self.repetitions],
            "cross_validation": self.cross_validation.to_dict(),
            "elapsed_s": float(self.elapsed_s),
        })
        if self.angle_range_deg is not None:
            out["angle_range_deg"] = {k: [float(lo), float(hi)]
                                      for k, (lo, hi) in self.angle_range_deg.items()}
        if self.quality is not None:
            out["quality"] = self.quality.to_dict()
        if self.uncertainty is not None:
            out["uncertainty"] = self.uncertainty.to_dict()
        if self.cone is not None:
            out["cone"] = self.cone.to_dict()
        if self.joint is not None:
            out["repetitions_mode"] = "joint"
            out["joint"] = self.joint.to_dict()
        if self.study is not None:
            out.update(self.study.to_dict())
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = "<dict>") -> FitResult:
        """Read a whole model file (as written by :meth:`to_dict`); errors name ``source``.

        Raises
        ------
        InputError
            If a key is missing or malformed (a file with only the kinematic keys is read
            with :meth:`JointModel.from_dict`).
        """
        from cmcfit.presets import AxisReference

        model = JointModel.from_dict(data, source=source)
        try:
            return cls(
                model=model,
                rms_mm=json_float(data["rms_mm"]),
                rms_2dof_mm=json_float(data.get("rms_2dof_mm")),
                skew_deg=json_float(data["skew_deg"]),
                rom_deg=RangeOfMotion.from_dict(data["rom_deg"]),
                cost={str(k): json_float(v) for k, v in data["cost"].items()},
                objective=Objective.from_dict(data["objective"]),
                weights=Weights(**data["weights"]),
                reference=AxisReference.from_dict(data["reference"]),
                n_samples=int(data["n_samples"]),
                n_dropped=int(data["n_dropped"]),
                optimizer=SearchDiagnostics.from_dict(data["optimizer"]),
                repetitions=tuple(RepetitionFit.from_dict(r) for r in data["repetitions"]),
                cross_validation=CrossValidation.from_dict(data["cross_validation"]),
                elapsed_s=json_float(data.get("elapsed_s", 0.0)),
                study=StudyRecord.from_dict(data),
                quality=(Quality.from_dict(data["quality"]) if data.get("quality") is not None
                         else None),
                angle_range_deg=_angle_ranges(data.get("angle_range_deg")),
                uncertainty=(Uncertainty.from_dict(data["uncertainty"])
                             if "uncertainty" in data else None),
                joint=JointFit.from_dict(data["joint"]) if data.get("joint") else None,
                cone=CalibratedCone.from_dict(data["cone"]) if data.get("cone") else None,
            )
        except KeyError as exc:
            raise InputError(source, f"model file lacks the key {exc.args[0]!r}") from None
        except (TypeError, ValueError, AttributeError) as exc:
            raise InputError(source, f"malformed model file ({exc})") from None

    def __eq__(self, other: object) -> bool:
        """Equal results: the same model file, timings aside (arrays compared by value, a NaN
        as the file's null)."""
        if not isinstance(other, FitResult):
            return NotImplemented
        return _without_timings(self.to_dict()) == _without_timings(other.to_dict())

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        """The verdict and the next step first, then the hand, the axes and the numbers."""
        m = self.model
        reps = len(self.repetitions)
        fe = ", ".join(f"{v:+.3f}" for v in m.fe_axis)
        aa = ", ".join(f"{v:+.3f}" for v in m.aa_axis)
        r = self.rom_deg
        q = self.quality
        head = ("verdict=None" if q is None else
                f"verdict={q.verdict!r}, codes={list(dict.fromkeys(q.codes))!r}, "
                f"next_step={q.next_step!r}")
        return (f"FitResult({head}, {m.side} hand, method={m.method!r}, "
                f"search={self.optimizer.search!r}, "
                f"{reps} repetition(s), {self.n_samples} samples; fe_axis=[{fe}], "
                f"aa_axis=[{aa}], d_mm={m.d_mm:.3f}, skew_deg={self.skew_deg:.2f}, "
                f"rom_deg=(fe {r.fe:.1f}, aa {r.aa:.1f}, ps {r.ps:.1f}), "
                f"rms_mm={self.rms_mm:.3f}, {self.objective.name} cost="
                f"{self.objective.value:.5g})")

    def _repr_html_(self) -> str:
        """A notebook's display: the verdict, its reasons (each code once) and the next step
        first, then the axes and the numbers."""
        from html import escape

        m, q, r = self.model, self.quality, self.rom_deg
        verdict = "NONE" if q is None else q.verdict.upper()
        rows = []
        if q is not None:
            for code, rs in q.grouped():
                rows.append(f"<li><b>{escape(rs[0].severity.upper())} {escape(code)}</b>: "
                            f"{escape(rs[0].message)}</li>")
        step = (f"<p><b>next step:</b> {escape(q.next_step)}</p>"
                if q is not None and q.next_step else "")
        fe = ", ".join(f"{v:+.3f}" for v in m.fe_axis)
        aa = ", ".join(f"{v:+.3f}" for v in m.aa_axis)
        return (f"<div><p><b>verdict: {escape(verdict)}</b> ({escape(m.side)} hand, "
                f"{escape(m.method)}, {len(self.repetitions)} repetition(s), "
                f"{self.n_samples} samples)</p>"
                + (f"<ul>{''.join(rows)}</ul>" if rows else "") + step
                + "<table>"
                f"<tr><td>FE axis (hand TCS)</td><td>[{fe}]</td></tr>"
                f"<tr><td>AA axis (thumb TCS)</td><td>[{aa}]</td></tr>"
                f"<tr><td>d</td><td>{m.d_mm:.2f} mm</td></tr>"
                f"<tr><td>skew</td><td>{self.skew_deg:.1f}°</td></tr>"
                f"<tr><td>RoM FE, AA, PS</td><td>{r.fe:.1f}°, {r.aa:.1f}°, {r.ps:.1f}°</td></tr>"
                f"<tr><td>rms</td><td>{self.rms_mm:.3f} mm</td></tr></table></div>")


_TIMINGS = frozenset({"elapsed_s", "search_time_s", "wall_s", "pid"})


def _without_timings(obj: Any) -> Any:
    """A model-file dict without its timings, a non-finite number as the file writes it (null),
    so that two equal fits compare equal (a one-repetition ``hybrid`` fit holds NaN)."""
    if isinstance(obj, dict):
        return {k: _without_timings(v) for k, v in obj.items() if k not in _TIMINGS}
    if isinstance(obj, list):
        return [_without_timings(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def _angle_ranges(data: Any) -> dict[str, tuple[float, float]] | None:
    if data is None:
        return None
    return {str(k): (json_float(lo), json_float(hi)) for k, (lo, hi) in data.items()}


def angle_ranges(theta: np.ndarray) -> dict[str, tuple[float, float]]:
    """[min, max] of each joint angle over the samples, degrees (``fe``, ``ps``, ``aa``)."""
    t = np.rad2deg(theta)
    return {k: (float(t[:, j].min()), float(t[:, j].max()))
            for k, j in (("fe", 0), ("ps", 1), ("aa", 2))}


