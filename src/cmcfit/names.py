"""The names the package accepts, in one place: methods, objectives, searches, hand sides.

Each is a :data:`typing.Literal` type (for signatures) and a tuple of its values (for checks,
CLI choices and manifests), kept together so that they cannot drift apart.
"""

from __future__ import annotations

from typing import Literal, get_args

__all__ = [
    "BAD_COST",
    "BASELINE_METHOD",
    "COMPILED_OBJECTIVES",
    "DEFAULT_METHOD",
    "EXPORT_SUFFIXES",
    "INFEASIBLE",
    "METHODS",
    "OBJECTIVES",
    "PAPER_METHODS",
    "PRESET_NAMES",
    "REPETITIONS",
    "SEARCHES",
    "SENSITIVITY_METHODS",
    "SIDES",
    "STUDY_DEFAULT_METHODS",
    "STUDY_METHODS",
    "VERSION",
    "Method",
    "Objective",
    "Repetitions",
    "SearchKind",
    "Side",
]

#: The package's version (``cmcfit.__version__``; the same as pyproject.toml's), here at the
#: bottom so that any module can record it without importing the package.
VERSION = "0.1.0"

#: How the axes of a hand are found (Chang & Pollard 2008, §II-E and §III): ``anatomy`` the
#: anatomy cost; ``constant`` fixed in vitro axes; ``recon3`` / ``recon2`` the marker
#: reconstruction RMS of the 3-DOF / 2-DOF model; ``anatomy-robust`` the anatomy cost with
#: trimmed ranges, a MAD scale of θ2 and a Huber location fit (docs/robust.md); ``hybrid`` the
#: two-stage estimator: the FE axis of the anatomy cost on both repetitions joined, then the AA
#: axis of the 2-DOF reconstruction at that FE axis (docs/hybrid.md).
Method = Literal["anatomy", "constant", "recon3", "recon2", "anatomy-robust", "hybrid"]
METHODS: tuple[Method, ...] = get_args(Method)

#: The default method of a fit (``cmcfit fit``, :func:`cmcfit.api.fit_hand`), of the API and of
#: a manifest (which runs it beside the published approaches): the two-stage estimator, chosen
#: by the pooled paired comparison of docs/validation.md. The published anatomy cost is
#: ``--method anatomy`` (``method="anatomy"``).
DEFAULT_METHOD: Method = "hybrid"

#: The published approaches (Chang & Pollard 2008): what the validation cohorts run by default.
PAPER_METHODS: tuple[Method, ...] = ("anatomy", "constant", "recon3", "recon2")

#: The published approaches in the order a study runs and tabulates them (the constant baseline
#: first): the paper's Tables II-IV.
STUDY_METHODS: tuple[Method, ...] = ("constant", "anatomy", "recon3", "recon2")

#: What a study runs when its manifest names no methods: the published approaches, then the
#: default method (:data:`DEFAULT_METHOD`).
STUDY_DEFAULT_METHODS: tuple[Method, ...] = tuple(dict.fromkeys((*STUDY_METHODS,
                                                                 DEFAULT_METHOD)))

#: The baseline of a study's figures: its axes are drawn beside every other method's.
BASELINE_METHOD: Method = STUDY_METHODS[0]

#: The methods whose answer the sensitivity to the anatomy cost's weights refits
#: (``cmcfit sensitivity --method``).
SENSITIVITY_METHODS: tuple[Method, ...] = ("anatomy", "hybrid")

#: What a search minimises: every method but ``constant`` (which does not search).
Objective = Literal["anatomy", "recon3", "recon2", "anatomy-robust"]
OBJECTIVES: tuple[Objective, ...] = get_args(Objective)

#: The objectives the compiled anatomy kernel evaluates (``anatomy-robust`` has its own,
#: :class:`cmcfit.fitting.kernels.RobustTiltKernel`).
COMPILED_OBJECTIVES: tuple[Objective, ...] = ("anatomy", "recon3", "recon2")

#: How the repetitions of a hand are combined: ``cross-validate`` (each fitted alone, the
#: answer chosen by two-fold cross-validation, as published) or ``joint`` (one search over the
#: joined samples; each repetition's own fit kept as a diagnostic).
Repetitions = Literal["cross-validate", "joint"]
REPETITIONS: tuple[Repetitions, ...] = get_args(Repetitions)

#: A method's default is its strategy's (:attr:`cmcfit.fitting.methods.FitMethod.repetitions`).


#: The searches over the axis directions (:func:`cmcfit.fitting.search.search_axes`);
#: ``none`` is what a ``constant`` fit records.
SearchKind = Literal["global", "paper", "none"]
SEARCHES: tuple[SearchKind, ...] = ("global", "paper")

#: Hand sides; a left hand is mirrored into the right-hand frame.
Side = Literal["right", "left"]
SIDES: tuple[Side, ...] = get_args(Side)

#: Model export formats → the file suffix ``cmcfit export --format all`` gives each.
EXPORT_SUFFIXES: dict[str, str] = {"osim": ".osim", "mjcf": ".mjcf.xml", "urdf": ".urdf"}

#: The built-in marker maps (``--map preset:NAME``, :data:`cmcfit.io.markermap.PRESETS`, whose
#: keys are these, in this order): the one list the help and the README quote.
PRESET_NAMES: tuple[str, ...] = ("default", "vicon-right", "vicon-left", "qualisys-heidelberg")

#: The cost that stands for "no valid value" (degenerate candidate), for the searches.
BAD_COST = 1e10

#: Offset of an inadmissible candidate's objective over the admissible set: above every
#: admissible cost, ordered by the violation (docs/admissible.md).
INFEASIBLE = 1e8
