"""The parts of a fit result: per repetition, the search's diagnostics, the cross-validation.

Each is a frozen dataclass with ``to_dict`` (the keys of the model file, schema
``cmcfit.model/1``, see docs/method.md) and ``from_dict`` (its inverse), so that a model file
reads back into the objects that wrote it (:meth:`cmcfit.model.FitResult.from_dict`).
Boundary units: mm and degrees.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cmcfit.fitting.costs import Feasibility
from cmcfit.fitting.search import LiteralMinimum, Optimum, Restart, SearchOptions

__all__ = [
    "LEVEL",
    "AxisCone",
    "CrossValidation",
    "Objective",
    "RangeOfMotion",
    "RepetitionFit",
    "SearchDiagnostics",
    "StudyRecord",
    "Uncertainty",
]

#: Coverage of the bootstrap's cones and intervals.
LEVEL = 0.95


def _float(v: Any) -> float:
    """A JSON number back to float (NaN and infinities are written as null)."""
    return float("nan") if v is None else float(v)


def _floats(v: Any) -> tuple[float, ...]:
    return tuple(_float(x) for x in v)


def _terms(d: Mapping[str, Any]) -> dict[str, float]:
    return {str(k): _float(v) for k, v in d.items()}


@dataclass(frozen=True)
class RangeOfMotion:
    """Range (max − min) of each joint angle over the samples, degrees."""

    fe: float
    aa: float
    ps: float

    @classmethod
    def of(cls, theta: np.ndarray) -> RangeOfMotion:
        """Ranges of joint angles ``theta`` (n, 3) = (θ1 FE, θ2 PS, θ3 AA), radians."""
        return cls(fe=float(np.rad2deg(np.ptp(theta[:, 0]))),
                   aa=float(np.rad2deg(np.ptp(theta[:, 2]))),
                   ps=float(np.rad2deg(np.ptp(theta[:, 1]))))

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
        return cls(fe=_float(data["fe"]), aa=_float(data["aa"]), ps=_float(data["ps"]))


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
        return cls(name=str(data["name"]), value=_float(data["value"]))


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
    conditioning : dict, optional
        What conditioning did to the repetition
        (:meth:`cmcfit.fitting.conditioning.ConditioningReport.to_dict`, with the range of motion
        under the fitted model).
    quality : dict, optional
        Reserved for the verdict on the fit's trustworthiness (written only when set).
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
    conditioning: dict[str, Any] | None = None
    quality: dict[str, Any] | None = None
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
            out["conditioning"] = self.conditioning
        if self.quality is not None:
            out["quality"] = self.quality
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RepetitionFit:
        return cls(
            source=str(data["source"]),
            n_samples=int(data["n_samples"]),
            n_dropped=int(data["n_dropped"]),
            fe_axis=_floats(data["fe_axis"]),
            aa_axis=_floats(data["aa_axis"]),
            d_mm=_float(data["d_mm"]),
            skew_deg=_float(data["skew_deg"]),
            cost=_terms(data["cost"]),
            search_cost=_float(data["search_cost"]),
            rms_mm=_float(data["rms_mm"]),
            seed=int(data["seed"]),
            evaluations=int(data["evaluations"]),
            restarts_agreeing=int(data["restarts_agreeing"]),
            basins_within_1pct=int(data["basins_within_1pct"]),
            search_time_s=_float(data.get("search_time_s", 0.0)),
            restarts=tuple(Restart.from_dict(r) for r in data.get("restarts", ())),
            conditioning=data.get("conditioning"),
            quality=data.get("quality"),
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
    """

    subject: str
    trials: tuple[str, ...]
    fingerprint: str
    seed: int
    wall_s: float = field(default=0.0, compare=False)
    pid: int = field(default=0, compare=False)

    def to_dict(self) -> dict[str, Any]:
        return {"subject": self.subject, "trials": list(self.trials),
                "study": {"fingerprint": self.fingerprint, "seed": int(self.seed),
                          "wall_s": float(self.wall_s), "pid": int(self.pid)}}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> StudyRecord | None:
        study = data.get("study")
        if not isinstance(study, Mapping) or "subject" not in data:
            return None
        return cls(subject=str(data["subject"]), trials=tuple(str(t) for t in data["trials"]),
                   fingerprint=str(study["fingerprint"]), seed=int(study["seed"]),
                   wall_s=_float(study.get("wall_s", 0.0)), pid=int(study.get("pid", 0)))


def _line_angle_deg(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle between lines (sign-free), degrees; u (..., 3), v (3,)."""
    return np.rad2deg(np.arccos(np.clip(np.abs(u @ v), 0.0, 1.0)))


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
        return bool(_line_angle_deg(a / np.linalg.norm(a), np.asarray(self.mean))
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
            return (_float(v[0]), _float(v[1]))

        return cls(n=int(data["n"]), n_failed=int(data["n_failed"]),
                   block_s=float(data["block_s"]),
                   block_samples=tuple(int(b) for b in data["block_samples"]),
                   seed=int(data["seed"]), start=str(data["start"]),
                   level=float(data["level"]), fe=AxisCone.from_dict(data["fe_axis"]),
                   aa=AxisCone.from_dict(data["aa_axis"]), d_mm=pair(data["d_mm"]),
                   skew_deg=pair(data["skew_deg"]),
                   rom_deg={str(k): pair(v) for k, v in data["rom_deg"].items()},
                   other_basin=float(data["other_basin"]),
                   elapsed_s=_float(data.get("elapsed_s", 0.0)))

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
