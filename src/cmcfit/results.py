"""The value types of a fit, in one module at the bottom of the package: the anatomy cost's
weights, the admissible set, the search's options and results, the verdict's types, the parts
of a fit result (per repetition, the search's diagnostics, the cross-validation) and the
bootstrap's.

Each is a frozen dataclass; those written to the model file (schema ``cmcfit.model/1``, see
docs/method.md) have ``to_dict`` (its keys) and ``from_dict`` (the inverse), so that a model file
reads back into the objects that wrote it (:meth:`cmcfit.model.FitResult.from_dict`). Boundary
units: mm and degrees; radians inside. This module imports numpy and :mod:`cmcfit.options` (the
settings, with :mod:`cmcfit.names`) only, so every other module can import it; it hands the
settings on (``Weights``, ``Admissible``, ``SearchOptions``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from cmcfit.options import (
    GLOBAL_GRID,
    GLOBAL_POLISH,
    GLOBAL_SUBSAMPLE,
    Admissible,
    ConditioningOptions,
    SearchOptions,
)
from cmcfit.stats import line_angle_deg

__all__ = [
    "CODES",
    "GLOBAL_GRID",
    "GLOBAL_POLISH",
    "GLOBAL_SUBSAMPLE",
    "LEVEL",
    "PUBLISHED_RMS_MM",
    "STUDY_SCHEMA",
    "TRUTH_SCHEMA",
    "VERDICTS",
    "Admissible",
    "AxisCone",
    "CalibratedCone",
    "Conditioning",
    "CrossValidation",
    "Feasibility",
    "HybridChecks",
    "JointFit",
    "LiteralMinimum",
    "Objective",
    "Optimum",
    "Quality",
    "QualityThresholds",
    "RangeOfMotion",
    "Reason",
    "RepetitionFit",
    "Restart",
    "SearchDiagnostics",
    "SearchOptions",
    "SearchResult",
    "StudyRecord",
    "Uncertainty",
    "json_float",
]

#: Schema of a study folder's ``study.json``.
STUDY_SCHEMA = "cmcfit.study/1"
#: Schema of a phantom cohort's ``truth.json``.
TRUTH_SCHEMA = "cmcfit.truth/1"

#: Coverage of the bootstrap's cones and intervals.
LEVEL = 0.95

#: The marker reconstruction rms Chang & Pollard (2008) report per approach, mm (48 hands).
PUBLISHED_RMS_MM = {"anatomy": 2.4, "constant": 2.2, "recon3": 1.9, "recon2": 2.0}


def json_float(v: Any) -> float:
    """A JSON number back to float (NaN and infinities are written as null)."""
    return float("nan") if v is None else float(v)


def _floats(v: Any) -> tuple[float, ...]:
    return tuple(json_float(x) for x in v)


def _terms(d: Mapping[str, Any]) -> dict[str, float]:
    return {str(k): json_float(v) for k, v in d.items()}


def _radians_of(deg: float) -> float:
    """The float ``r`` nearest ``deg2rad(deg)`` with ``rad2deg(r) == deg`` exactly (a conversion
    back and forth can be one or two ulps off); ``deg2rad(deg)`` when none is that close."""
    r = float(np.deg2rad(deg))
    for candidate in (r, *(np.nextafter(r, s * np.inf) for s in (1, -1))):
        c = float(candidate)
        for _ in range(3):
            if float(np.rad2deg(c)) == deg:
                return c
            c = float(np.nextafter(c, np.inf if float(np.rad2deg(c)) < deg else -np.inf))
    return r


@dataclass(frozen=True)
class Feasibility:
    """The facts about one candidate that decide whether it is admissible (radians).

    Attributes
    ----------
    fe_arc, aa_arc : float
        Shortest arcs holding all θ1 and all θ3 samples.
    fe_mode_range, aa_mode_range : float
        The published mode-centred ranges of θ1 and θ3.
    theta2_min, theta2_max : float
        Extremes of θ2 over the samples, in [0, π].
    """

    fe_arc: float
    aa_arc: float
    fe_mode_range: float
    aa_mode_range: float
    theta2_min: float
    theta2_max: float

    def violations(self, adm: Admissible) -> dict[str, float]:
        """The constraints this candidate violates and by how much (radians); empty if none."""
        out = adm.excesses(self.fe_arc, self.aa_arc, self.theta2_min, self.theta2_max)
        return {k: float(v) for k, v in out.items() if v > 0}

    def admissible(self, adm: Admissible) -> bool:
        """Inside the admissible set (always True when ``adm`` is disabled)."""
        return (not adm.enabled) or not self.violations(adm)

    def rom(self, *, mode_centred: bool = False) -> RangeOfMotion:
        """The ranges these facts hold, degrees: the shortest arcs of θ1 and θ3 (or, with
        ``mode_centred``, the published mode-centred ranges) and the spread of θ2."""
        fe, aa = (self.fe_mode_range, self.aa_mode_range) if mode_centred \
            else (self.fe_arc, self.aa_arc)
        return RangeOfMotion(fe=float(np.rad2deg(fe)), aa=float(np.rad2deg(aa)),
                             ps=float(np.rad2deg(self.theta2_max - self.theta2_min)))

    def boundary_distance_deg(self, adm: Admissible) -> float:
        """Smallest distance to the admissible set's boundary, degrees (negative outside)."""
        lim = adm.max_range_deg
        margin = adm.singularity_margin_deg
        d = [lim - np.rad2deg(self.fe_arc), lim - np.rad2deg(self.aa_arc),
             np.rad2deg(self.theta2_min) - margin, 180.0 - margin - np.rad2deg(self.theta2_max)]
        return float(min(d))

    def to_dict(self) -> dict:
        """Degrees, for a model file."""
        return {k + "_deg": float(np.rad2deg(v)) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict) -> Feasibility:
        """Inverse of :meth:`to_dict`: the radians that :meth:`to_dict` writes back as the same
        degrees, bit for bit (so a model file reads back into an equal result)."""
        return cls(**{k: _radians_of(float(data[k + "_deg"])) for k in cls.__dataclass_fields__})


@dataclass(frozen=True)
class Restart:
    """One Nelder–Mead run: where it started, where it stopped, what it cost."""

    start: np.ndarray
    tilt: np.ndarray
    cost: float
    n_evals: int
    converged: bool

    def to_dict(self) -> dict:
        return {
            "start": [float(v) for v in self.start],
            "tilt": [float(v) for v in self.tilt],
            "cost": float(self.cost),
            "evaluations": int(self.n_evals),
            "converged": bool(self.converged),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Restart:
        """Inverse of :meth:`to_dict`."""
        return cls(start=np.asarray(data["start"], dtype=float),
                   tilt=np.asarray(data["tilt"], dtype=float), cost=json_float(data["cost"]),
                   n_evals=int(data["evaluations"]), converged=bool(data["converged"]))


@dataclass(frozen=True)
class Optimum:
    """A distinct optimum a search polished: its cost and axes (unit, sign as found)."""

    cost: float
    zh: np.ndarray
    zt: np.ndarray

    def to_dict(self) -> dict:
        return {"cost": float(self.cost), "fe_axis": [float(v) for v in self.zh],
                "aa_axis": [float(v) for v in self.zt]}

    @classmethod
    def from_dict(cls, data: dict) -> Optimum:
        """Inverse of :meth:`to_dict`."""
        return cls(cost=json_float(data["cost"]), zh=np.asarray(data["fe_axis"], dtype=float),
                   zt=np.asarray(data["aa_axis"], dtype=float))


@dataclass(frozen=True)
class LiteralMinimum:
    """The literal published problem's minimum found next to an admissible search, when it is
    lower than the admissible answer (the published cost would have chosen it).

    Attributes
    ----------
    cost : float
        Literal cost (mode-centred ranges).
    zh, zt : ndarray, shape (3,)
        Its axes (FE in the hand TCS, AA in the thumb TCS).
    rom_deg : RangeOfMotion
        Its ranges as the published cost measures them (mode-centred), degrees.
    feasibility : Feasibility
        Its arcs and θ2 extremes.
    violations : dict
        Constraint name → excess, degrees (``fe_range``, ``aa_range``, ``theta2_low``,
        ``theta2_high``); empty when it is admissible and only the range definition differs.
    below_by : float
        Admissible cost minus literal cost (> 0).
    reason : str
        One sentence: why it was rejected.
    """

    cost: float
    zh: np.ndarray
    zt: np.ndarray
    rom_deg: RangeOfMotion
    feasibility: Feasibility
    violations: dict
    below_by: float
    reason: str

    @property
    def degenerate(self) -> bool:
        """Outside the admissible set, or its mode-centred range cut inside the data."""
        f = self.feasibility
        return bool(self.violations) or abs(f.fe_mode_range - f.fe_arc) > 1e-9 \
            or abs(f.aa_mode_range - f.aa_arc) > 1e-9

    def to_dict(self) -> dict:
        return {"cost": float(self.cost), "fe_axis": [float(v) for v in self.zh],
                "aa_axis": [float(v) for v in self.zt], "rom_deg": self.rom_deg.to_dict(),
                "feasibility": self.feasibility.to_dict(), "violations_deg": dict(self.violations),
                "below_by": float(self.below_by), "reason": self.reason,
                "degenerate": self.degenerate}

    @classmethod
    def from_dict(cls, data: dict) -> LiteralMinimum:
        """Inverse of :meth:`to_dict`."""
        return cls(cost=float(data["cost"]), zh=np.asarray(data["fe_axis"], dtype=float),
                   zt=np.asarray(data["aa_axis"], dtype=float), rom_deg=RangeOfMotion.from_dict(data["rom_deg"]),
                   feasibility=Feasibility.from_dict(data["feasibility"]),
                   violations=dict(data["violations_deg"]), below_by=float(data["below_by"]),
                   reason=str(data["reason"]))


@dataclass(frozen=True)
class SearchResult:
    """Best axes of a search and its diagnostics.

    Attributes
    ----------
    zh : ndarray, shape (3,)
        FE axis in the hand TCS (unit; sign as found).
    zt : ndarray, shape (3,)
        AA axis in the thumb TCS (unit; sign as found).
    cost : float
        Best cost (over the admissible set when it is enabled; when no admissible candidate was
        found, the cost at the least inadmissible one, see :attr:`feasibility`).
    restarts : tuple of Restart
    n_evals : int
        Cost evaluations over all restarts.
    n_agree : int
        Restarts (or polished cells) within ``AGREE_TOL`` of the best cost.
    search : str
        Which search ran.
    seed : int
    n_coarse : int
        Candidates of the ``global`` search's covering (on the subsample).
    n_basins : int
        Distinct optima found within 1 % of the best cost.
    admissible : Admissible
        The set searched over (disabled: the literal published problem).
    feasibility : Feasibility or None
        Arcs, mode-centred ranges and θ2 extremes at the answer (all samples).
    optima : tuple of Optimum
        The distinct polished optima (more than ``BASIN_ANGLE`` apart), best first, admissible
        ones only when the set is enabled.
    literal : LiteralMinimum or None
        The literal minimum found when it is below the answer (admissible searches only).
    literal_time_s : float
        Time spent searching the literal minimum, seconds.
    """

    zh: np.ndarray
    zt: np.ndarray
    cost: float
    restarts: tuple[Restart, ...]
    n_evals: int
    n_agree: int
    search: str
    seed: int
    n_coarse: int = 0
    n_basins: int = 1
    elapsed_s: float = field(default=0.0, compare=False)
    admissible: Admissible = field(default_factory=Admissible)
    feasibility: Feasibility | None = None
    optima: tuple[Optimum, ...] = ()
    literal: LiteralMinimum | None = None
    literal_time_s: float = field(default=0.0, compare=False)


#: Verdicts, from best to worst.
VERDICTS = ("ok", "warning", "unreliable")

#: Every reason code and its severity.
CODES: dict[str, str] = {
    "literal_degenerate": "warning",
    "inadmissible": "unreliable",
    "on_boundary": "unreliable",
    "ambiguous": "warning",
    "unidentified_dof": "unreliable",
    "repetitions_disagree": "warning",
    "cv_mismatch": "warning",
    "identical_repetitions": "unreliable",
    "few_samples": "warning",
    "high_rms": "warning",
    "very_high_rms": "unreliable",
    "single_repetition": "warning",
    "on_prior": "warning",
    "frame_convention": "unreliable",
    "thumb_marker_order": "warning",
    "non_rigid_segment": "warning",
    "thin_triangle": "warning",
    "degenerate_triangle": "unreliable",
    "frame_jumps": "warning",
    "many_frame_jumps": "unreliable",
    "two_dof_apart": "warning",
    "wide_cone": "warning",
}


@dataclass(frozen=True)
class QualityThresholds:
    """Thresholds of the verdict (docs/verdict.md). Units are in the names.

    Parameters
    ----------
    boundary_deg : float
        An answer closer than this to the admissible boundary is on it, degrees.
    ambiguity_rel : float
        A basin whose cost is within this fraction of the best cost competes with it.
    ambiguity_deg : float
        ... and is a different answer when either axis is more than this away, degrees.
    min_range_deg : float
        An FE or AA range below this does not identify the axis, degrees.
    fe_disagree_deg, aa_disagree_deg : float
        The repetitions' FE (AA) axes disagree above this angle, degrees. The AA axis is the
        less well determined one (on 48 phantom hands its repetitions differ by 12.7° on average,
        the FE axis's by 4.1°), hence the larger default.
    cv_ratio : float
        Cross-validation mismatch: a solution's cost on the other repetition above this many
        times that repetition's own cost.
    identical_mm : float
        Repetitions whose thumb-marker trajectories differ by less (rms, mm) are one movement.
    min_samples : int
        Fewest usable samples per repetition without a warning (a fit refuses fewer than
        :data:`cmcfit.fitting.motion.MIN_SAMPLES`).
    max_rms_mm : float
        Largest marker reconstruction rms without a warning, mm (the paper's anatomy fits:
        :data:`PUBLISHED_RMS_MM`).
    literal_rel : float
        A degenerate literal minimum counts when below the admissible one by more than this
        fraction.
    unreliable_rms_mm : float
        Marker reconstruction rms above which the fit is unreliable, mm (about 4× the paper's).
    prior_d_mm, prior_cost : float
        d within ``prior_d_mm`` of µd (mm) with a d term of the cost below ``prior_cost``: d is
        the prior's, not the data's.
    prior_width_share : float
        A bootstrap interval of d that holds µd, with the d term below ``prior_cost``, and is
        narrower than this share of σd is the prior's interval, not the data's.
    max_spread_mm : float
        Largest spread (5th to 95th percentile) of an inter-marker distance of a segment, mm.
    thin_triangle_deg, degenerate_triangle_deg : float
        Smallest triangle angle of a segment (median over the samples) under which its frame is
        ill-conditioned (warning) or degenerate (unreliable), degrees.
    max_turn_deg : float
        Largest turn of the thumb frame in the hand frame between consecutive samples, degrees.
    max_turn_share : float
        Share of the samples with such jumps above which the trial is unreliable.
    max_dropped_share : float
        Share of the samples in flipped runs (dropped from the fit) above which the trial is
        unreliable.
    marker_order_mm : float
        T2 farther from T1 than T3 by more than this (mm): T2/T3 swapped?
    two_dof_apart_deg : float
        A two-stage fit's AA axis further than this from the AA axis of the 2-DOF
        reconstruction over both axes is doubted (``hybrid`` only), degrees.
    max_cone_fe_deg, max_cone_aa_deg : float
        Widest calibrated 95 % cone (:mod:`cmcfit.fitting.cone`) of the FE (AA) axis without a
        warning (``wide_cone``), degrees: chosen on 36 phantom hands a level of two generators
        so that no ``ok`` fit was further than 10° (FE) or 20° (AA) from the truth, none either
        at thresholds 10 % wider (docs/validation.md, "Verdict against error").
    """

    boundary_deg: float = 0.5
    ambiguity_rel: float = 0.01
    ambiguity_deg: float = 5.0
    min_range_deg: float = 20.0
    fe_disagree_deg: float = 20.0
    aa_disagree_deg: float = 35.0
    cv_ratio: float = 1.5
    identical_mm: float = 1.0
    min_samples: int = 500
    max_rms_mm: float = 6.0
    literal_rel: float = 1e-6
    unreliable_rms_mm: float = 10.0
    prior_d_mm: float = 0.1
    prior_cost: float = 1e-4
    prior_width_share: float = 0.1
    max_spread_mm: float = 4.0
    thin_triangle_deg: float = 10.0
    degenerate_triangle_deg: float = 3.0
    max_turn_deg: float = 30.0
    max_turn_share: float = 0.01
    max_dropped_share: float = 0.1
    marker_order_mm: float = 2.0
    two_dof_apart_deg: float = 15.0
    max_cone_fe_deg: float = 9.0
    max_cone_aa_deg: float = 22.0

    def __post_init__(self) -> None:
        for name, v in asdict(self).items():
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"Expected `{name}` >= 0, got {v}")
        if self.cv_ratio < 1:
            raise ValueError(f"Expected `cv_ratio` >= 1, got {self.cv_ratio}")
        if self.unreliable_rms_mm < self.max_rms_mm:
            raise ValueError(f"Expected `unreliable_rms_mm` >= `max_rms_mm` "
                             f"({self.max_rms_mm}), got {self.unreliable_rms_mm}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> QualityThresholds:
        names = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"Unknown quality thresholds: {', '.join(unknown)}")
        for k, v in data.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise TypeError(f"Expected `{k}` a number, got {v!r}")
        if "min_samples" in data and data["min_samples"] != int(data["min_samples"]):
            raise ValueError(f"Expected `min_samples` an integer, got "
                             f"{data['min_samples']!r}")
        values: dict[str, Any] = {k: (int(v) if k == "min_samples" else float(v))
                                  for k, v in data.items()}
        return cls(**values)


@dataclass(frozen=True)
class Reason:
    """One reason of a verdict: a code of :data:`CODES`, its number, a sentence and what to do
    about it (``advice``, model file key ``advice``; empty in model files written before).

    ``repetition`` (1-based; model file key ``repetition``, written only when set) is the
    repetition the reason is about; None for the fit as a whole or the reported model. For
    ``repetitions_disagree`` and ``cv_mismatch`` it is the repetition the verdict doubts (the one
    the advice would leave out)."""

    code: str
    value: float
    message: str
    advice: str = ""
    repetition: int | None = None

    def __post_init__(self) -> None:
        if self.code not in CODES:
            raise ValueError(f"Unknown reason code {self.code!r}")

    @property
    def severity(self) -> str:
        return CODES[self.code]

    def to_dict(self) -> dict:
        out = {"code": self.code, "value": float(self.value), "message": self.message,
               "severity": self.severity, "advice": self.advice}
        if self.repetition is not None:
            out["repetition"] = int(self.repetition)
        return out

    @classmethod
    def from_dict(cls, data: dict) -> Reason:
        value = data["value"]
        rep = data.get("repetition")
        return cls(code=str(data["code"]), value=json_float(value),
                   message=str(data["message"]), advice=str(data.get("advice") or ""),
                   repetition=None if rep is None else int(rep))


@dataclass(frozen=True)
class Quality:
    """A verdict, its reasons (the worst reason's severity, ``ok`` without reasons) and the one
    next step chosen from them by the decision table of docs/verdict.md (``next_step``, model
    file key ``quality.next_step``; empty in model files written before it existed)."""

    verdict: str
    reasons: tuple[Reason, ...] = ()
    next_step: str = ""

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"Expected a verdict in {VERDICTS}, got {self.verdict!r}")

    @classmethod
    def of(cls, reasons: list[Reason]) -> Quality:
        worst = max((VERDICTS.index(r.severity) for r in reasons), default=0)
        return cls(VERDICTS[worst], tuple(reasons))

    @property
    def codes(self) -> tuple[str, ...]:
        """The reasons' codes, in order (a code once per reason)."""
        return tuple(r.code for r in self.reasons)

    def with_reasons(self, extra: list[Reason]) -> Quality:
        """This verdict with more reasons (the worst severity of all; the next step is chosen
        again by :func:`cmcfit.fitting.advice.with_next_step`)."""
        return Quality.of([*self.reasons, *extra])

    def grouped(self) -> list[tuple[str, list[Reason]]]:
        """The reasons by code, the worst severity first, then in the order of their first
        reason: what a terminal prints once per code."""
        by: dict[str, list[Reason]] = {}
        for r in self.reasons:
            by.setdefault(r.code, []).append(r)
        order = sorted(by, key=lambda c: -VERDICTS.index(CODES[c]))
        return [(c, by[c]) for c in order]

    def to_dict(self) -> dict:
        out: dict[str, Any] = {"verdict": self.verdict,
                               "reasons": [r.to_dict() for r in self.reasons]}
        if self.next_step:
            out["next_step"] = self.next_step
        return out

    @classmethod
    def from_dict(cls, data: dict) -> Quality:
        return cls(verdict=str(data["verdict"]),
                   reasons=tuple(Reason.from_dict(r) for r in data.get("reasons", [])),
                   next_step=str(data.get("next_step") or ""))


@dataclass(frozen=True)
class RangeOfMotion:
    """Range (max − min) of each joint angle over the samples, degrees."""

    fe: float
    aa: float
    ps: float

    def to_dict(self) -> dict[str, float]:
        return {"fe": float(self.fe), "aa": float(self.aa), "ps": float(self.ps)}

    @classmethod
    def of_ranges(cls, ranges: tuple[float, float, float]) -> RangeOfMotion:
        """From the ranges (θ1, θ2, θ3), radians, as :attr:`Evaluation.ranges` measures them
        (shortest arcs, or mode-centred for the literal problem)."""
        r1, r2, r3 = ranges
        return cls(fe=float(np.rad2deg(r1)), aa=float(np.rad2deg(r3)), ps=float(np.rad2deg(r2)))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RangeOfMotion:
        return cls(fe=json_float(data["fe"]), aa=json_float(data["aa"]), ps=json_float(data["ps"]))


@dataclass(frozen=True)
class Objective:
    """What the search minimised (``name``: a cost of :mod:`cmcfit.fitting.costs`) and its
    ``value`` on all the data (cost units: the anatomy cost is unitless, recon costs are mm)."""

    name: str
    value: float

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "value": float(self.value)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Objective:
        return cls(name=str(data["name"]), value=json_float(data["value"]))


@dataclass(frozen=True)
class Conditioning:
    """What conditioning did to one repetition, as its model file records it
    (``repetitions[i]["conditioning"]``; built by
    :meth:`cmcfit.fitting.conditioning.ConditioningReport.record`).

    Attributes
    ----------
    options : ConditioningOptions
        The options it ran with.
    n_samples_in : int
        Samples in the trial.
    start, stop : int
        The kept samples are ``start <= k < stop`` (trial sample indices).
    clipped_start_s, clipped_end_s : float
        Time clipped at the start and at the end, s.
    n_usable : int
        Usable samples among the kept ones.
    spread_deg : float
        Orientation spread of the thumb in the hand TCS, degrees.
    warnings : tuple of str
        Reasons the fit may not be meaningful.
    rom_deg : RangeOfMotion or None
        FE, AA and PS range of motion of the repetition under the fitted model, degrees.
    segments : dict or None
        The segment checks (:func:`cmcfit.fitting.conditioning.segment_checks`), as written.
    damaged_rows : tuple of int
        Line numbers of the trial file's damaged rows, which its reader dropped
        (:func:`cmcfit.io._common.read_rows`); counted in the fit's dropped samples.
    """

    options: ConditioningOptions
    n_samples_in: int
    start: int
    stop: int
    clipped_start_s: float
    clipped_end_s: float
    n_usable: int
    spread_deg: float
    warnings: tuple[str, ...] = ()
    rom_deg: RangeOfMotion | None = None
    segments: dict[str, Any] | None = None
    damaged_rows: tuple[int, ...] = ()

    @property
    def clipped_start(self) -> int:
        """Samples clipped at the start."""
        return self.start

    @property
    def clipped_end(self) -> int:
        """Samples clipped at the end."""
        return self.n_samples_in - self.stop

    def to_dict(self) -> dict[str, Any]:
        """The model file's ``conditioning`` entry."""
        out: dict[str, Any] = {
            **self.options.to_dict(),
            "n_samples_in": int(self.n_samples_in),
            "kept": [int(self.start), int(self.stop)],
            "clipped_start": int(self.clipped_start),
            "clipped_end": int(self.clipped_end),
            "clipped_start_s": self.clipped_start_s,
            "clipped_end_s": self.clipped_end_s,
            "n_usable": int(self.n_usable),
            "orientation_spread_deg": float(self.spread_deg),
            "warnings": list(self.warnings),
        }
        if self.rom_deg is not None:
            out["rom_deg"] = self.rom_deg.to_dict()
        if self.segments is not None:
            out["segments"] = self.segments
        if self.damaged_rows:
            out["damaged_rows"] = [int(k) for k in self.damaged_rows]
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Conditioning:
        """Inverse of :meth:`to_dict` (options a file does not hold get their defaults)."""
        names = {f for f in ConditioningOptions.__dataclass_fields__}
        start, stop = (int(k) for k in data["kept"])
        return cls(options=ConditioningOptions(**{k: v for k, v in data.items() if k in names}),
                   n_samples_in=int(data["n_samples_in"]), start=start, stop=stop,
                   clipped_start_s=json_float(data["clipped_start_s"]),
                   clipped_end_s=json_float(data["clipped_end_s"]),
                   n_usable=int(data["n_usable"]),
                   spread_deg=json_float(data["orientation_spread_deg"]),
                   warnings=tuple(str(w) for w in data.get("warnings", ())),
                   rom_deg=(RangeOfMotion.from_dict(data["rom_deg"]) if "rom_deg" in data
                            else None),
                   segments=(dict(data["segments"]) if data.get("segments") is not None
                             else None),
                   damaged_rows=tuple(int(k) for k in data.get("damaged_rows", ())))


@dataclass(frozen=True)
class RepetitionFit:
    """One repetition fitted alone (the first step of the two-repetition scheme).

    Attributes
    ----------
    source : str
        The trial the repetition was read from.
    n_samples, n_dropped : int
        Usable samples, and samples dropped for missing markers.
    fe_axis : tuple of 3 float
        FE axis of this repetition's solution in the hand TCS (unit, reference sign).
    aa_axis : tuple of 3 float
        AA axis in the thumb TCS (unit, reference sign).
    d_mm : float
        FE–AA separation with its physical sign, mm.
    skew_deg : float
        Mean θ2 on this repetition, degrees.
    cost : dict of str to float
        Anatomy cost terms (``total``, ``ps``, ``rom``, ``d``) of the solution on this repetition.
    search_cost : float
        The searched cost at the solution (the objective's value).
    rms_mm : float
        Location least-squares RMS on this repetition, mm.
    seed : int
        Seed the search ran with.
    evaluations, restarts_agreeing, basins_within_1pct : int
        Cost evaluations; restarts within ``AGREE_TOL`` of the best; distinct optima within 1 %.
    search_time_s : float
        Wall time of the search, s (not compared).
    restarts : tuple of Restart
        Every Nelder–Mead run (start, end, cost).
    conditioning : Conditioning, optional
        What conditioning did to the repetition, with the range of motion under the fitted
        model.
    feasibility : Feasibility, optional
        The solution's shortest arcs, mode-centred ranges and θ2 extremes on this repetition
        (docs/admissible.md); written when the search measured them.
    literal_minimum : LiteralMinimum, optional
        The literal published problem's minimum when it is below the admissible answer, and why
        it was rejected.
    optima : tuple of Optimum
        The distinct optima the search polished, best first.
    """

    source: str
    n_samples: int
    n_dropped: int
    fe_axis: tuple[float, ...]
    aa_axis: tuple[float, ...]
    d_mm: float
    skew_deg: float
    cost: dict[str, float]
    search_cost: float
    rms_mm: float
    seed: int
    evaluations: int
    restarts_agreeing: int
    basins_within_1pct: int
    search_time_s: float = field(compare=False)
    restarts: tuple[Restart, ...] = field(compare=False)
    conditioning: Conditioning | None = None
    feasibility: Feasibility | None = None
    literal_minimum: LiteralMinimum | None = None
    optima: tuple[Optimum, ...] = field(default=(), compare=False)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "source": self.source,
            "n_samples": int(self.n_samples),
            "n_dropped": int(self.n_dropped),
            "fe_axis": [float(v) for v in self.fe_axis],
            "aa_axis": [float(v) for v in self.aa_axis],
            "d_mm": float(self.d_mm),
            "skew_deg": float(self.skew_deg),
            "cost": {k: float(v) for k, v in self.cost.items()},
            "search_cost": float(self.search_cost),
            "rms_mm": float(self.rms_mm),
            "seed": int(self.seed),
            "evaluations": int(self.evaluations),
            "restarts_agreeing": int(self.restarts_agreeing),
            "basins_within_1pct": int(self.basins_within_1pct),
            "search_time_s": float(self.search_time_s),
            "restarts": [r.to_dict() for r in self.restarts],
        }
        if self.feasibility is not None:
            out["feasibility"] = self.feasibility.to_dict()
        if self.literal_minimum is not None:
            out["literal_minimum"] = self.literal_minimum.to_dict()
        if self.optima:
            out["optima"] = [o.to_dict() for o in self.optima]
        if self.conditioning is not None:
            out["conditioning"] = self.conditioning.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RepetitionFit:
        return cls(
            source=str(data["source"]),
            n_samples=int(data["n_samples"]),
            n_dropped=int(data["n_dropped"]),
            fe_axis=_floats(data["fe_axis"]),
            aa_axis=_floats(data["aa_axis"]),
            d_mm=json_float(data["d_mm"]),
            skew_deg=json_float(data["skew_deg"]),
            cost=_terms(data["cost"]),
            search_cost=json_float(data["search_cost"]),
            rms_mm=json_float(data["rms_mm"]),
            seed=int(data["seed"]),
            evaluations=int(data["evaluations"]),
            restarts_agreeing=int(data["restarts_agreeing"]),
            basins_within_1pct=int(data["basins_within_1pct"]),
            search_time_s=json_float(data.get("search_time_s", 0.0)),
            restarts=tuple(Restart.from_dict(r) for r in data.get("restarts", ())),
            conditioning=(Conditioning.from_dict(data["conditioning"])
                          if data.get("conditioning") else None),
            feasibility=(Feasibility.from_dict(data["feasibility"]) if "feasibility" in data
                         else None),
            literal_minimum=(LiteralMinimum.from_dict(data["literal_minimum"])
                             if "literal_minimum" in data else None),
            optima=tuple(Optimum.from_dict(o) for o in data.get("optima", ())),
        )


@dataclass(frozen=True)
class SearchDiagnostics:
    """The search of a hand: the options it ran with and what it did over the repetitions.

    Attributes
    ----------
    options : SearchOptions
        What ran (``kind`` ``none`` for the ``constant`` method).
    seed : int
        The hand's seed (repetition i searched with the seed derived from it, see
        :func:`cmcfit.fitting.fit.repetition_seeds`).
    evaluations : int
        Cost evaluations over all repetitions.
    restarts_agreeing, basins_within_1pct : tuple of int
        Per repetition (see :class:`RepetitionFit`).
    coarse_candidates : tuple of int
        Per repetition, candidates of the ``global`` covering (empty for other kinds).
    """

    options: SearchOptions
    seed: int
    evaluations: int
    restarts_agreeing: tuple[int, ...]
    basins_within_1pct: tuple[int, ...]
    coarse_candidates: tuple[int, ...] = ()

    @property
    def search(self) -> str:
        """Which search ran (``global``, ``paper`` or ``none``)."""
        return self.options.kind

    def to_dict(self) -> dict[str, Any]:
        opts = self.options.to_dict()
        out: dict[str, Any] = {
            "search": opts.pop("search"),
            "seed": int(self.seed),
            "evaluations": int(self.evaluations),
            "restarts_agreeing": [int(v) for v in self.restarts_agreeing],
            "basins_within_1pct": [int(v) for v in self.basins_within_1pct],
        }
        for key, value in opts.items():
            out[key] = value
            if key == "grid_per_axis":
                out["coarse_candidates"] = [int(v) for v in self.coarse_candidates]
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SearchDiagnostics:
        return cls(options=SearchOptions.from_dict(dict(data)), seed=int(data["seed"]),
                   evaluations=int(data["evaluations"]),
                   restarts_agreeing=tuple(int(v) for v in data["restarts_agreeing"]),
                   basins_within_1pct=tuple(int(v) for v in data["basins_within_1pct"]),
                   coarse_candidates=tuple(int(v) for v in data.get("coarse_candidates", ())))


@dataclass(frozen=True)
class HybridChecks:
    """The diagnostics of a two-stage (``hybrid``) fit (docs/hybrid.md); degrees.

    Attributes
    ----------
    two_dof_fe_axis, two_dof_aa_axis : tuple of float
        Axes of the 2-DOF reconstruction over both axes on the joined samples (hand TCS,
        thumb TCS).
    aa_to_two_dof_deg, fe_to_two_dof_deg : float
        Angles between the fit's AA (FE) axis and the 2-DOF reconstruction's.
    fe_apart_deg, aa_apart_deg : float
        Angles between the two repetitions' own two-stage answers (NaN with one repetition).
    mode : str
        How they were computed (``warm`` or ``search``, see
        :func:`cmcfit.fitting.hybrid.hybrid_diagnostics`).
    """

    two_dof_fe_axis: tuple[float, ...]
    two_dof_aa_axis: tuple[float, ...]
    aa_to_two_dof_deg: float
    fe_to_two_dof_deg: float
    fe_apart_deg: float
    aa_apart_deg: float
    mode: str = "warm"

    def to_dict(self) -> dict[str, Any]:
        return {"two_dof_fe_axis": [float(v) for v in self.two_dof_fe_axis],
                "two_dof_aa_axis": [float(v) for v in self.two_dof_aa_axis],
                "aa_to_two_dof_deg": float(self.aa_to_two_dof_deg),
                "fe_to_two_dof_deg": float(self.fe_to_two_dof_deg),
                "fe_apart_deg": float(self.fe_apart_deg),
                "aa_apart_deg": float(self.aa_apart_deg), "mode": self.mode}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> HybridChecks:
        return cls(two_dof_fe_axis=_floats(data["two_dof_fe_axis"]),
                   two_dof_aa_axis=_floats(data["two_dof_aa_axis"]),
                   aa_to_two_dof_deg=json_float(data["aa_to_two_dof_deg"]),
                   fe_to_two_dof_deg=json_float(data["fe_to_two_dof_deg"]),
                   fe_apart_deg=json_float(data["fe_apart_deg"]),
                   aa_apart_deg=json_float(data["aa_apart_deg"]), mode=str(data.get("mode", "warm")))


@dataclass(frozen=True)
class JointFit:
    """The search over both repetitions at once (``repetitions="joint"``): the model's axes.

    With ``joint`` the fit's :attr:`FitResult.repetitions` are each repetition's own fit, kept
    as diagnostics; this is the answer. Model file key ``joint``.

    Attributes
    ----------
    search : RepetitionFit
        The search over the joined samples and its facts (for ``hybrid``: both stages; its
        ``search_cost`` is stage 2's 2-DOF RMS).
    stage1_fe_axis, stage1_aa_axis : tuple of float, optional
        ``hybrid``: stage 1's axes (the anatomy search on the joined samples).
    stage1_cost : float, optional
        ``hybrid``: stage 1's anatomy cost.
    checks : HybridChecks, optional
        ``hybrid``: the diagnostics.
    """

    search: RepetitionFit
    stage1_fe_axis: tuple[float, ...] | None = None
    stage1_aa_axis: tuple[float, ...] | None = None
    stage1_cost: float | None = None
    checks: HybridChecks | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"search": self.search.to_dict()}
        if self.stage1_fe_axis is not None and self.stage1_aa_axis is not None:
            out["stage1"] = {"fe_axis": [float(v) for v in self.stage1_fe_axis],
                             "aa_axis": [float(v) for v in self.stage1_aa_axis],
                             "cost": json_float(self.stage1_cost)}
        if self.checks is not None:
            out["checks"] = self.checks.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> JointFit:
        st = data.get("stage1")
        return cls(search=RepetitionFit.from_dict(data["search"]),
                   stage1_fe_axis=_floats(st["fe_axis"]) if st else None,
                   stage1_aa_axis=_floats(st["aa_axis"]) if st else None,
                   stage1_cost=json_float(st["cost"]) if st else None,
                   checks=(HybridChecks.from_dict(data["checks"]) if data.get("checks")
                           else None))


@dataclass(frozen=True)
class CrossValidation:
    """Two-fold cross-validation of the repetitions' solutions (Chang & Pollard 2008, §II-E).

    Attributes
    ----------
    cost : tuple of tuple of float, shape (n, n)
        ``cost[i][j]``: the solution of repetition i evaluated on repetition j.
    choice : int
        Index of the kept solution (the lower cost on the other repetition; 0 with one).
    cost_function : str
        The cost evaluated (the objective; ``anatomy`` for the ``constant`` method).
    """

    cost: tuple[tuple[float, ...], ...]
    choice: int
    cost_function: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "cost": [[float(v) for v in row] for row in self.cost],
            "rows": "solution of repetition i",
            "columns": "cost on repetition j",
            "choice": int(self.choice),
            "cost_function": self.cost_function,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CrossValidation:
        return cls(cost=tuple(_floats(row) for row in data["cost"]), choice=int(data["choice"]),
                   cost_function=str(data["cost_function"]))


@dataclass(frozen=True)
class StudyRecord:
    """Where a model of a study came from (the keys ``subject``, ``trials``, ``study``).

    Attributes
    ----------
    subject : str
    trials : tuple of str
        File names of the repetitions.
    fingerprint : str
        What the result depends on (:meth:`cmcfit.study.Task.fingerprint`).
    seed : int
        The task's seed.
    wall_s : float
        Wall time of the task, s (not compared).
    pid : int
        Process that ran it (not compared).
    cmcfit_version : str
        The version that ran it ("" when not recorded).
    search_options : SearchOptions or None
        The search options that ran (the weights and the search options are in the model
        too).
    """

    subject: str
    trials: tuple[str, ...]
    fingerprint: str
    seed: int
    wall_s: float = field(default=0.0, compare=False)
    pid: int = field(default=0, compare=False)
    cmcfit_version: str = ""
    search_options: SearchOptions | None = None

    def to_dict(self) -> dict[str, Any]:
        study: dict[str, Any] = {"fingerprint": self.fingerprint, "seed": int(self.seed),
                                 "wall_s": float(self.wall_s), "pid": int(self.pid)}
        if self.cmcfit_version:
            study["cmcfit_version"] = self.cmcfit_version
        if self.search_options is not None:
            study["search_options"] = self.search_options.to_dict()
        return {"subject": self.subject, "trials": list(self.trials), "study": study}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StudyRecord | None:
        study = data.get("study")
        if not isinstance(study, Mapping) or "subject" not in data:
            return None
        return cls(subject=str(data["subject"]), trials=tuple(str(t) for t in data["trials"]),
                   fingerprint=str(study["fingerprint"]), seed=int(study["seed"]),
                   wall_s=json_float(study.get("wall_s", 0.0)), pid=int(study.get("pid", 0)),
                   cmcfit_version=str(study.get("cmcfit_version", "")),
                   search_options=(SearchOptions.from_dict(study["search_options"])
                                   if "search_options" in study else None))


@dataclass(frozen=True)
class AxisCone:
    """Spherical mean and cone of bootstrap axes.

    Attributes
    ----------
    mean : tuple of float
        Spherical mean direction of the bootstrap axes, each first signed into the hemisphere of
        the estimate (unit; the frame of the axis: hand TCS for FE, thumb TCS for AA).
    half_angle_deg : float
        The ``level`` quantile of the angles between the bootstrap axes and ``mean``, degrees:
        the cone about ``mean`` holding that share of the bootstrap axes.
    from_estimate_deg : float
        Angle between ``mean`` and the estimate, degrees.
    """

    mean: tuple[float, float, float]
    half_angle_deg: float
    from_estimate_deg: float

    def contains(self, axis: np.ndarray) -> bool:
        """Whether the line ``axis`` (either sign) lies inside the cone."""
        a = np.asarray(axis, dtype=float)
        return bool(line_angle_deg(a, np.asarray(self.mean))
                    <= self.half_angle_deg)

    def to_dict(self) -> dict[str, Any]:
        return {"mean": [float(v) for v in self.mean],
                "half_angle_deg": float(self.half_angle_deg),
                "from_estimate_deg": float(self.from_estimate_deg)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AxisCone:
        """Inverse of :meth:`to_dict`."""
        m = [float(v) for v in data["mean"]]
        return cls(mean=(m[0], m[1], m[2]), half_angle_deg=float(data["half_angle_deg"]),
                   from_estimate_deg=float(data["from_estimate_deg"]))


@dataclass(frozen=True)
class CalibratedCone:
    """The calibrated 95 % cones about a fit's axes (model file key ``cone``): half-angles
    measured against the truth on phantom hands, so that the true axis lies inside in at least
    90 % of hands (:mod:`cmcfit.fitting.cone`, docs/validation.md "Calibrated cones").

    Attributes
    ----------
    fe_deg, aa_deg : float
        Half-angles of the cones about the fitted FE axis (hand TCS) and AA axis (thumb TCS),
        degrees (at most 90: an axis is a line).
    level : float
        The nominal coverage (0.95).
    method : str
        The method whose measured errors set the cone.
    basis : str
        ``"two repetitions"`` (their own axes' spread is read) or ``"one repetition"`` (a wider
        cone: nothing shows the spread between recordings).
    parts : dict of str to dict of str to float
        Per axis (``fe``, ``aa``), the terms the half-angle is made of, degrees: ``bias``
        (the method's error floor), ``artifact`` (grows with the rms), ``between`` (from the
        repetitions' spread), ``two_dof`` (from the distance to the 2-DOF reconstruction
        polished from the answer) and ``bootstrap`` (the moving-block bootstrap's cone, when
        run).
    observed : dict of str to float
        What the fit showed that the terms read (:class:`cmcfit.fitting.cone.Observed`).
    """

    fe_deg: float
    aa_deg: float
    level: float
    method: str
    basis: str
    parts: dict[str, dict[str, float]] = field(default_factory=dict)
    observed: dict[str, float] = field(default_factory=dict)

    def half_angle_deg(self, axis: str) -> float:
        """The half-angle of ``axis`` (``fe`` or ``aa``), degrees."""
        if axis not in ("fe", "aa"):
            raise ValueError(f"Expected `axis` 'fe' or 'aa', got {axis!r}")
        return self.fe_deg if axis == "fe" else self.aa_deg

    def widest_term(self, axis: str) -> str:
        """The term that sets ``axis``'s half-angle: ``bootstrap`` where the bootstrap's cone is
        the wider, else the largest of the others."""
        parts = dict(self.parts.get(axis, {}))
        boot = parts.pop("bootstrap", None)
        if not parts:
            return "bootstrap" if boot is not None else "bias"
        if boot is not None and boot >= float(np.sqrt(sum(v * v for v in parts.values()))):
            return "bootstrap"
        return max(parts, key=parts.__getitem__)

    def contains(self, axis: str, estimate: np.ndarray, other: np.ndarray) -> bool:
        """Whether the line ``other`` lies inside the cone of ``axis`` about ``estimate``."""
        return bool(line_angle_deg(np.asarray(estimate, float), np.asarray(other, float))
                    <= self.half_angle_deg(axis))

    def to_dict(self) -> dict[str, Any]:
        return {"level": float(self.level), "method": self.method, "basis": self.basis,
                "fe_half_angle_deg": float(self.fe_deg),
                "aa_half_angle_deg": float(self.aa_deg),
                "parts": {a: {k: float(v) for k, v in p.items()}
                          for a, p in self.parts.items()},
                "observed": {k: float(v) for k, v in self.observed.items()}}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> CalibratedCone:
        """Inverse of :meth:`to_dict`."""
        return cls(fe_deg=float(data["fe_half_angle_deg"]),
                   aa_deg=float(data["aa_half_angle_deg"]), level=float(data["level"]),
                   method=str(data["method"]), basis=str(data["basis"]),
                   parts={str(a): {str(k): float(v) for k, v in p.items()}
                          for a, p in dict(data.get("parts", {})).items()},
                   observed={str(k): json_float(v)
                             for k, v in dict(data.get("observed", {})).items()})


@dataclass(frozen=True)
class Uncertainty:
    """The bootstrap of one fit (model file key ``uncertainty``).

    Attributes
    ----------
    n : int
        Replicates drawn.
    n_failed : int
        Replicates whose refit failed (no finite cost); left out of every figure below.
    block_s : float
        Block length, s.
    block_samples : tuple of int
        Block length of each repetition, samples.
    seed : int
    start : {"warm", "cold"}
        How each replicate was refitted (see the module docstring).
    level : float
        Coverage of the cones and intervals.
    fe, aa : AxisCone
        FE axis (hand TCS) and AA axis (thumb TCS).
    d_mm, skew_deg : tuple of float
        Percentile intervals of the FE–AA separation (physical sign), mm, and of the skew, deg.
    rom_deg : dict of str to tuple of float
        Percentile intervals of the ranges of motion ``fe``, ``aa``, ``ps``, degrees.
    other_basin : float
        Share of the replicates whose answer lies in a different basin from the estimate's
        (nearer, on both axes, to another distinct optimum of the fit's searches than to the
        estimate, or more than 3 · ``SAME_BASIN_DEG`` = 15° from the estimate on either axis).
    elapsed_s : float
        Wall time, s (not compared).
    fe_axes, aa_axes : ndarray, shape (n - n_failed, 3) or None
        The replicates' axes (signed to the estimate); not written to the model file.
    """

    n: int
    n_failed: int
    block_s: float
    block_samples: tuple[int, ...]
    seed: int
    start: str
    level: float
    fe: AxisCone
    aa: AxisCone
    d_mm: tuple[float, float]
    skew_deg: tuple[float, float]
    rom_deg: dict[str, tuple[float, float]]
    other_basin: float
    elapsed_s: float = field(default=0.0, compare=False)
    fe_axes: np.ndarray | None = field(default=None, compare=False, repr=False)
    aa_axes: np.ndarray | None = field(default=None, compare=False, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The model file's ``uncertainty`` section (mm, degrees)."""
        return {
            "method": "moving-block bootstrap",
            "n": int(self.n),
            "n_failed": int(self.n_failed),
            "block_s": float(self.block_s),
            "block_samples": [int(b) for b in self.block_samples],
            "seed": int(self.seed),
            "start": self.start,
            "level": float(self.level),
            "fe_axis": self.fe.to_dict(),
            "aa_axis": self.aa.to_dict(),
            "d_mm": [float(v) for v in self.d_mm],
            "skew_deg": [float(v) for v in self.skew_deg],
            "rom_deg": {k: [float(lo), float(hi)] for k, (lo, hi) in self.rom_deg.items()},
            "other_basin": float(self.other_basin),
            "elapsed_s": float(self.elapsed_s),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Uncertainty:
        """Inverse of :meth:`to_dict` (without the replicates' axes)."""

        def pair(v: Sequence) -> tuple[float, float]:
            return (json_float(v[0]), json_float(v[1]))

        return cls(n=int(data["n"]), n_failed=int(data["n_failed"]),
                   block_s=float(data["block_s"]),
                   block_samples=tuple(int(b) for b in data["block_samples"]),
                   seed=int(data["seed"]), start=str(data["start"]),
                   level=float(data["level"]), fe=AxisCone.from_dict(data["fe_axis"]),
                   aa=AxisCone.from_dict(data["aa_axis"]), d_mm=pair(data["d_mm"]),
                   skew_deg=pair(data["skew_deg"]),
                   rom_deg={str(k): pair(v) for k, v in data["rom_deg"].items()},
                   other_basin=float(data["other_basin"]),
                   elapsed_s=json_float(data.get("elapsed_s", 0.0)))

    def summary_lines(self) -> list[str]:
        """Terminal lines for ``cmcfit fit --bootstrap``."""
        pct = f"{100 * self.level:g} %"
        r = self.rom_deg
        return [
            (f"  bootstrap: {self.n - self.n_failed} of {self.n} replicates ({self.start} "
             f"start, blocks of {self.block_s:g} s), {self.elapsed_s:.1f} s"),
            (f"    FE axis: {pct} cone {self.fe.half_angle_deg:.1f} deg about the bootstrap mean "
             f"({self.fe.from_estimate_deg:.1f} deg from the estimate)"),
            (f"    AA axis: {pct} cone {self.aa.half_angle_deg:.1f} deg about the bootstrap mean "
             f"({self.aa.from_estimate_deg:.1f} deg from the estimate)"),
            (f"    {pct} intervals: d {self.d_mm[0]:.2f} to {self.d_mm[1]:.2f} mm, skew "
             f"{self.skew_deg[0]:.1f} to {self.skew_deg[1]:.1f} deg"),
            (f"    RoM: FE {r['fe'][0]:.1f} to {r['fe'][1]:.1f}, AA {r['aa'][0]:.1f} to "
             f"{r['aa'][1]:.1f}, PS {r['ps'][0]:.1f} to {r['ps'][1]:.1f} deg"),
            f"    replicates in a different basin: {100 * self.other_basin:.1f} %",
        ]
