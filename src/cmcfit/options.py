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
from dataclasses import MISSING, asdict, dataclass, field, fields
from functools import cached_property
from typing import Any, NamedTuple

from cmcfit.names import SEARCHES, SearchKind

__all__ = [
    "ADMISSIBLE_FIELDS",
    "GLOBAL_GRID",
    "GLOBAL_POLISH",
    "GLOBAL_SUBSAMPLE",
    "QUICK_VALIDATION",
    "WEIGHT_FIELDS",
    "Admissible",
    "BootstrapOptions",
    "ConditioningOptions",
    "DemoOptions",
    "KernelWeights",
    "PhantomOptions",
    "Ranges",
    "SearchOptions",
    "SensitivityOptions",
    "ValidationOptions",
    "Weights",
    "changed_fields",
]


def changed_fields(settings: Any) -> dict[str, Any]:
    """The fields of a settings dataclass whose values differ from their defaults, by name:
    what a manifest spelled out, as a study's fingerprints and ``study.json`` record it.

    Examples
    --------
    >>> changed_fields(Weights(mu_d_mm=4.0))
    {'mu_d_mm': 4.0}
    """
    return {f.name: getattr(settings, f.name) for f in fields(settings)
            if f.default is MISSING or getattr(settings, f.name) != f.default}


class KernelWeights(NamedTuple):
    """The anatomy cost's weights in the units the cost and the kernels compute in: σ2 in
    radians, µd and σd in mm (floats). Built by :attr:`Weights.kernel`, the one conversion.

    ``kernel`` is the value itself, so a function of the cost reads ``weights.kernel`` from
    either a :class:`Weights` or its kernel units.
    """

    sigma_ps_rad: float
    mu_d_mm: float
    sigma_d_mm: float

    @property
    def kernel(self) -> KernelWeights:
        return self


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

    @cached_property
    def kernel(self) -> KernelWeights:
        """The weights in kernel units (σ2 in radians): the one conversion of the weights."""
        return KernelWeights(math.radians(self.sigma_ps_deg), float(self.mu_d_mm),
                             float(self.sigma_d_mm))

    def to_dict(self) -> dict:
        return asdict(self)


#: The weights' names (σ2 deg, µd mm, σd mm), in the order of :class:`Weights`' fields.
WEIGHT_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(Weights))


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

    def excesses(self, fe_arc: float, aa_arc: float, theta2_min: float,
                 theta2_max: float) -> dict[str, float]:
        """How far a candidate's facts lie beyond each bound (radians; > 0 outside): the one
        test of the set in Python (the compiled search has its own, in the kernels).

        Parameters
        ----------
        fe_arc, aa_arc : float
            Ranges of θ1 and θ3, radians.
        theta2_min, theta2_max : float
            Extremes of θ2, radians, in [0, π].

        Returns
        -------
        dict
            ``fe_range``, ``aa_range``, ``theta2_low``, ``theta2_high`` → excess, radians.
        """
        lim = math.radians(self.max_range_deg)
        margin = math.radians(self.singularity_margin_deg)
        return {"fe_range": fe_arc - lim, "aa_range": aa_arc - lim,
                "theta2_low": margin - theta2_min, "theta2_high": theta2_max - (math.pi - margin)}

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Admissible:
        return cls(**{k: data[k] for k in ADMISSIBLE_FIELDS if k in data})


#: The admissible set's settings, in the order of :class:`Admissible`'s fields.
ADMISSIBLE_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(Admissible))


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
    min_spread_deg: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.static_speed_mm_s) and self.static_speed_mm_s > 0):
            raise ValueError(
                f"Expected `static_speed_mm_s` > 0, got {self.static_speed_mm_s}"
            )
        if not (math.isfinite(self.static_min_s) and self.static_min_s >= 0):
            raise ValueError(f"Expected `static_min_s` >= 0, got {self.static_min_s}")
        if not (math.isfinite(self.min_spread_deg) and self.min_spread_deg >= 0):
            raise ValueError(f"Expected `min_spread_deg` >= 0, got {self.min_spread_deg}")

    def to_dict(self) -> dict:
        """The options, JSON-ready."""
        return {
            "clip_static": bool(self.clip_static),
            "static_speed_mm_s": float(self.static_speed_mm_s),
            "static_min_s": float(self.static_min_s),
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


@dataclass(frozen=True)
class BootstrapOptions:
    """How the moving-block bootstrap of a fit resamples (docs/method.md).

    Parameters
    ----------
    block_s : float
        Block length, s (> 0); each repetition's block is ``round(block_s · rate_hz)`` samples.
    """

    block_s: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.block_s) and self.block_s > 0):
            raise ValueError(f"Expected `block_s` > 0, got {self.block_s}")


@dataclass(frozen=True)
class Ranges:
    """Ranges the weights are drawn from by the sensitivity (uniform over each, Latin
    hypercube); one field per weight of :class:`Weights`.

    Parameters
    ----------
    sigma_ps_deg, mu_d_mm, sigma_d_mm : tuple of float
        (low, high) of σ2 (degrees, > 0), µd (mm) and σd (mm, > 0); low < high.
    """

    sigma_ps_deg: tuple[float, float] = (2.0, 10.0)
    mu_d_mm: tuple[float, float] = (2.0, 8.0)
    sigma_d_mm: tuple[float, float] = (2.0, 10.0)

    def __post_init__(self) -> None:
        for name in WEIGHT_FIELDS:
            lo, hi = (float(v) for v in getattr(self, name))
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ValueError(f"Expected `{name}` as (low, high) with low < high, got "
                                 f"{getattr(self, name)}")
            if name != "mu_d_mm" and lo <= 0:
                raise ValueError(f"Expected `{name}` > 0, got low {lo}")

    def to_dict(self) -> dict[str, list[float]]:
        return {k: [float(v) for v in getattr(self, k)] for k in WEIGHT_FIELDS}


@dataclass(frozen=True)
class SensitivityOptions:
    """How many draws of the weights the sensitivity refits, and from where.

    Parameters
    ----------
    draws : int
        Latin hypercube draws of the weights (>= 2).
    start : {"warm", "cold"}
        Refit from the nominal fit's optima, or by the whole search.
    """

    draws: int = 500
    start: str = "warm"

    def __post_init__(self) -> None:
        if self.draws < 2:
            raise ValueError(f"Expected `draws` >= 2, got {self.draws}")
        if self.start not in ("warm", "cold"):
            raise ValueError(f"Expected `start` 'warm' or 'cold', got {self.start!r}")


@dataclass(frozen=True)
class ValidationOptions:
    """The phantom cohorts of ``cmcfit validate``.

    Parameters
    ----------
    hands : int
        Hands per artifact level.
    n_samples : int
        Samples per repetition (default: :class:`PhantomOptions`' ``n_samples``).
    """

    hands: int = 12
    n_samples: int = PhantomOptions.n_samples


@dataclass(frozen=True)
class DemoOptions:
    """The phantom cohort of ``cmcfit demo``.

    Parameters
    ----------
    hands : int
        Hands to simulate, two per subject (even; 48 is the paper's cohort).
    """

    hands: int = 12


#: ``cmcfit validate --quick``: a small cohort (under 2 minutes).
QUICK_VALIDATION = ValidationOptions(hands=3, n_samples=1500)
