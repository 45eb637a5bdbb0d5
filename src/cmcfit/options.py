"""The settings of a fit, each with its defaults: the one home of every default that the
command line, the manifest and the docs show.

:class:`Weights` (the anatomy cost), :class:`Admissible` (the admissible set),
:class:`SearchOptions` (the search), :class:`ConditioningOptions` (conditioning a repetition)
and :class:`PhantomOptions` (a simulated repetition). Frozen dataclasses, checked at
construction. This module imports the standard library and :mod:`cmcfit.names` only, so reading
a default (``cmcfit fit --help``) loads no numerical library.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from cmcfit.names import SEARCHES, SearchKind

__all__ = [
    "GLOBAL_GRID",
    "GLOBAL_POLISH",
    "GLOBAL_SUBSAMPLE",
    "Admissible",
    "ConditioningOptions",
    "PhantomOptions",
    "SearchOptions",
    "Weights",
]


@dataclass(frozen=True)
class Weights:
    """Tuning parameters of the anatomy cost (the paper's values are the defaults).

    Parameters
    ----------
    sigma_ps_deg : float
        σ2, expected spread of the PS angle, degrees (> 0).
    mu_d_mm : float
        µd, expected FE–AA separation, mm (positive: AA axis distal).
    sigma_d_mm : float
        σd, expected variation of the separation, mm (> 0).
    """

    sigma_ps_deg: float = 5.0
    mu_d_mm: float = 5.0
    sigma_d_mm: float = 5.0

    def __post_init__(self) -> None:
        for name in ("sigma_ps_deg", "sigma_d_mm"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"Expected `{name}` > 0, got {v}")
        if not math.isfinite(self.mu_d_mm):
            raise ValueError(f"Expected a finite `mu_d_mm`, got {self.mu_d_mm}")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Admissible:
    """The anatomically admissible set the searches minimise over (docs/admissible.md).

    A candidate is admissible when the shortest arcs holding θ1 (FE) and θ3 (AA) are each at
    most ``max_range_deg`` and every sample's θ2 is at least ``singularity_margin_deg`` from 0°
    and 180°. Inside the set the cost is the published one; the searches rank every
    inadmissible candidate above every admissible one. ``enabled=False`` is the literal
    published problem: mode-centred ranges, no constraint.

    Parameters
    ----------
    enabled : bool
    max_range_deg : float
        Largest FE or AA range, degrees, in (0, 360].
    singularity_margin_deg : float
        Smallest distance of θ2 from 0° and 180°, degrees, in [0, 90).
    """

    enabled: bool = True
    max_range_deg: float = 180.0
    singularity_margin_deg: float = 10.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_range_deg) and 0 < self.max_range_deg <= 360):
            raise ValueError(f"Expected `max_range_deg` in (0, 360], got {self.max_range_deg}")
        m = self.singularity_margin_deg
        if not (math.isfinite(m) and 0 <= m < 90):
            raise ValueError(f"Expected `singularity_margin_deg` in [0, 90), got {m}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Admissible:
        return cls(**{k: data[k] for k in ("enabled", "max_range_deg", "singularity_margin_deg")
                      if k in data})


#: Defaults of the global search (measured in benchmarks/bench_search.py).
GLOBAL_GRID = 80  # directions per axis, 80² pairs
GLOBAL_SUBSAMPLE = 750  # samples the covering is evaluated on
GLOBAL_POLISH = 6  # distinct cells polished on all samples


@dataclass(frozen=True)
class SearchOptions:
    """How the axis directions are searched: the one record of it, run and written as is.

    The model file's ``optimizer`` section is :meth:`to_dict` (with the search's diagnostics),
    so what is written is what ran.

    Parameters
    ----------
    kind : {"global", "paper", "none"}
        ``global``: cover all axis pairs, polish the best distinct cells; ``paper``: random
        Nelder–Mead restarts as published (Chang & Pollard 2008, §II-E); ``none``: no search (what
        the ``constant`` method records).
    restarts : int
        Random restarts of the ``paper`` search (>= 1).
    grid_per_axis : int
        Directions per axis of the ``global`` covering (``grid_per_axis``² pairs).
    coarse_samples : int
        Most samples the covering is evaluated on (an even subsample).
    polish : int
        Distinct cells of the covering polished on all samples (``global``).
    tol_x, tol_f : float, optional
        Nelder–Mead tolerances (radians of tilt; cost). Default: 1e-4 and 1e-4 (``fminsearch``)
        for ``paper``, 1e-6 and 1e-9 for ``global``.
    max_evals : int, optional
        Evaluations per Nelder–Mead run. Default: 200 · 4 (``fminsearch``) for ``paper``, 2000
        for ``global``.
    admissible : Admissible
        The set the search minimises over and how ranges are measured (default: shortest arcs,
        FE and AA ranges at most 180°, θ2 at least 10° from 0° and 180°; docs/admissible.md).
        ``Admissible(enabled=False)`` is the literal published problem. For ``kind="none"`` it
        says how the reported ranges are measured.

    The defaults of ``tol_x``, ``tol_f`` and ``max_evals`` are filled in at construction from
    ``kind``; :func:`dataclasses.replace` keeps them, so change ``kind`` by building anew.
    """

    kind: SearchKind = "global"
    restarts: int = 10
    grid_per_axis: int = GLOBAL_GRID
    coarse_samples: int = GLOBAL_SUBSAMPLE
    polish: int = GLOBAL_POLISH
    tol_x: float | None = None
    tol_f: float | None = None
    max_evals: int | None = None
    admissible: Admissible = field(default_factory=Admissible)

    def __post_init__(self) -> None:
        if not isinstance(self.admissible, Admissible):
            raise TypeError(f"Expected `admissible` an Admissible, got "
                            f"{type(self.admissible).__name__}")
        if self.kind not in (*SEARCHES, "none"):
            raise ValueError(f"Expected `search` in {SEARCHES}, got {self.kind!r}")
        for name in ("restarts", "grid_per_axis", "coarse_samples", "polish"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"Expected `{name}` >= 1, got {getattr(self, name)}")
        defaults = _TOLERANCES.get(self.kind)
        if defaults is not None:
            for name, value in zip(("tol_x", "tol_f", "max_evals"), defaults):
                if getattr(self, name) is None:
                    object.__setattr__(self, name, value)
        for name in ("tol_x", "tol_f", "max_evals"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"Expected `{name}` > 0, got {v}")

    def to_dict(self) -> dict[str, Any]:
        """The options that the search of this kind uses (model file ``optimizer`` keys)."""
        adm = {"admissible": self.admissible.to_dict()}
        if self.kind == "none":
            return {"search": "none", "restarts": 0, **adm}
        if self.kind == "paper":
            return {"search": "paper", "restarts": int(self.restarts),
                    "tol_x": float(self.tol_x or 0), "tol_f": float(self.tol_f or 0),
                    "max_evals": int(self.max_evals or 0), **adm}
        return {"search": "global", "restarts": int(self.polish),
                "grid_per_axis": int(self.grid_per_axis),
                "coarse_samples": int(self.coarse_samples), "tol_x": float(self.tol_x or 0),
                "tol_f": float(self.tol_f or 0), "max_evals": int(self.max_evals or 0), **adm}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> SearchOptions:
        """Inverse of :meth:`to_dict` (the keys another kind does not use get their defaults).

        A model file without ``admissible`` was written before the admissible set existed, by
        the literal published problem: it reads as ``Admissible(enabled=False)``.
        """
        kind = data.get("search", "global")
        adm = (Admissible.from_dict(data["admissible"]) if "admissible" in data
               else Admissible(enabled=False))
        if kind == "none":
            return cls(kind="none", admissible=adm)
        common = {k: data[k] for k in ("tol_x", "tol_f", "max_evals") if k in data}
        if kind == "paper":
            return cls(kind="paper", restarts=int(data.get("restarts", 10)), admissible=adm,
                       **common)
        return cls(kind=kind, polish=int(data.get("restarts", GLOBAL_POLISH)),
                   grid_per_axis=int(data.get("grid_per_axis", GLOBAL_GRID)),
                   coarse_samples=int(data.get("coarse_samples", GLOBAL_SUBSAMPLE)),
                   admissible=adm, **common)


#: Default (tol_x, tol_f, max_evals) of each search: ``fminsearch``'s for ``paper``.
_TOLERANCES: dict[str, tuple[float, float, int]] = {"paper": (1e-4, 1e-4, 200 * 4),
                                                     "global": (1e-6, 1e-9, 2000)}


@dataclass(frozen=True)
class ConditioningOptions:
    """How a repetition is conditioned before a fit.

    Parameters
    ----------
    clip_static : bool
        Clip static segments at the start and the end.
    static_speed_mm_s : float
        Thumb-marker speed in the hand TCS under which a sample is static, mm/s (> 0).
    static_min_s : float
        Shortest static run that is clipped, s (>= 0).
    min_rom_deg : float
        FE or AA range of motion under which a fit gets a warning, degrees.
    min_samples : int
        Usable samples under which a fit gets a warning.
    min_spread_deg : float
        Orientation spread of the thumb in the hand under which the motion is degenerate (a
        :class:`~cmcfit.errors.FitError`), degrees.

    Raises
    ------
    ValueError
        If a threshold is not a finite number in its range.
    """

    clip_static: bool = True
    static_speed_mm_s: float = 20.0
    static_min_s: float = 0.5
    min_rom_deg: float = 10.0
    min_samples: int = 500
    min_spread_deg: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.static_speed_mm_s) and self.static_speed_mm_s > 0):
            raise ValueError(
                f"Expected `static_speed_mm_s` > 0, got {self.static_speed_mm_s}"
            )
        if not (math.isfinite(self.static_min_s) and self.static_min_s >= 0):
            raise ValueError(f"Expected `static_min_s` >= 0, got {self.static_min_s}")
        for name in ("min_rom_deg", "min_spread_deg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"Expected `{name}` >= 0, got {value}")
        if self.min_samples < 0:
            raise ValueError(f"Expected `min_samples` >= 0, got {self.min_samples}")

    def to_dict(self) -> dict:
        """The options, JSON-ready."""
        return {
            "clip_static": bool(self.clip_static),
            "static_speed_mm_s": float(self.static_speed_mm_s),
            "static_min_s": float(self.static_min_s),
            "min_rom_deg": float(self.min_rom_deg),
            "min_samples": int(self.min_samples),
            "min_spread_deg": float(self.min_spread_deg),
        }


@dataclass(frozen=True)
class PhantomOptions:
    """What goes into a simulated repetition.

    Parameters
    ----------
    n_samples : int
        Samples per repetition, including the static poses.
    rate_hz : float
        Sampling rate, Hz.
    noise_mm : float
        SD of white marker noise per coordinate, mm.
    sta_mm : float
        Amplitude (SD) of the smooth soft-tissue artifact per marker and coordinate, mm.
    gap_fraction : float
        Share of samples lost to occlusion gaps (of any of the six markers).
    static_s : float
        Duration of the static pose at each end, s.
    ps_sd_deg : float
        SD of the PS angle about the skew, degrees.
    hand_motion : bool
        Move the whole hand in the lab during the trial.
    """

    n_samples: int = 4500
    rate_hz: float = 100.0
    noise_mm: float = 0.2
    sta_mm: float = 0.5
    gap_fraction: float = 0.02
    static_s: float = 1.0
    ps_sd_deg: float = 2.5
    hand_motion: bool = True

    def __post_init__(self) -> None:
        if self.n_samples < 200:
            raise ValueError(f"Expected `n_samples` >= 200, got {self.n_samples}")
        if not self.rate_hz > 0:
            raise ValueError(f"Expected `rate_hz` > 0, got {self.rate_hz}")
        for name in ("noise_mm", "sta_mm", "gap_fraction", "static_s", "ps_sd_deg"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"Expected `{name}` >= 0, got {getattr(self, name)}")
        if self.gap_fraction >= 0.5:
            raise ValueError(f"Expected `gap_fraction` < 0.5, got {self.gap_fraction}")

    @classmethod
    def noiseless(cls, **kw: object) -> PhantomOptions:
        """Exact kinematics: no noise, no artifact, no gaps (hand still moves in the lab)."""
        base: dict[str, object] = {"noise_mm": 0.0, "sta_mm": 0.0, "gap_fraction": 0.0}
        base.update(kw)
        return cls(**base)  # type: ignore[arg-type]
