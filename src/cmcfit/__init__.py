"""cmcfit: subject-specific kinematic models of the thumb carpometacarpal joint.

The anatomy-based method of Chang & Pollard (IEEE TBME 2008): from surface markers on the hand
dorsum and the thumb metacarpal, find the flexion–extension and abduction–adduction axes, the
pronation–supination rotation, the axis separation and skew, and the joint angles over time
(docs/method.md).

Start with :func:`fit_hand` (one hand from one or two calibration repetitions), :func:`angles` (a
fitted model applied to any trial), :func:`save_model` / :func:`load_model`, and
:func:`simulate_cohort` (phantom trials with a known truth). The options of a fit are
:class:`SearchOptions`, :class:`Weights`, :class:`ConditioningOptions` and
:class:`AxisReference` (the admissible set the search runs over is an :class:`Admissible` in
:class:`SearchOptions`); its result is a :class:`FitResult`, whose ``quality`` is the verdict on
the fit (:class:`Quality`, thresholds :class:`QualityThresholds`).

The names are imported on first use, so ``import cmcfit`` is cheap (the numerical core, numba
and scipy load when a fit needs them).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from cmcfit.names import VERSION

__version__ = VERSION

#: Public name → module that defines it.
_EXPORTS = {
    "Admissible": "cmcfit.fitting.costs",
    "AxisReference": "cmcfit.presets",
    "CmcfitError": "cmcfit.errors",
    "ConditioningOptions": "cmcfit.fitting.conditioning",
    "CrossValidation": "cmcfit.results",
    "FitError": "cmcfit.errors",
    "FitResult": "cmcfit.model",
    "InputError": "cmcfit.errors",
    "JointAngles": "cmcfit.api",
    "JointModel": "cmcfit.model",
    "MarkerMap": "cmcfit.io",
    "PhantomOptions": "cmcfit.simulate",
    "Prepared": "cmcfit.api",
    "Quality": "cmcfit.fitting.verdict",
    "QualityThresholds": "cmcfit.fitting.verdict",
    "RangeOfMotion": "cmcfit.results",
    "RepetitionFit": "cmcfit.results",
    "SearchDiagnostics": "cmcfit.results",
    "SearchOptions": "cmcfit.fitting.search",
    "Trial": "cmcfit.io",
    "Weights": "cmcfit.options",
    "angles": "cmcfit.api",
    "fit_hand": "cmcfit.api",
    "load_model": "cmcfit.api",
    "prepare": "cmcfit.api",
    "read_trial": "cmcfit.io",
    "save_model": "cmcfit.api",
    "simulate_cohort": "cmcfit.simulate",
    "write_trial": "cmcfit.io",
}

__all__ = [
    "Admissible",
    "AxisReference",
    "CmcfitError",
    "ConditioningOptions",
    "CrossValidation",
    "FitError",
    "FitResult",
    "InputError",
    "JointAngles",
    "JointModel",
    "MarkerMap",
    "PhantomOptions",
    "Prepared",
    "Quality",
    "QualityThresholds",
    "RangeOfMotion",
    "RepetitionFit",
    "SearchDiagnostics",
    "SearchOptions",
    "Trial",
    "Weights",
    "angles",
    "fit_hand",
    "load_model",
    "prepare",
    "read_trial",
    "save_model",
    "simulate_cohort",
    "write_trial",
]

if TYPE_CHECKING:  # pragma: no cover - what the lazy names are, for type checkers and IDEs
    from cmcfit.api import JointAngles, Prepared, angles, fit_hand, load_model, prepare, save_model
    from cmcfit.errors import CmcfitError, FitError, InputError
    from cmcfit.fitting.conditioning import ConditioningOptions
    from cmcfit.fitting.costs import Admissible
    from cmcfit.fitting.search import SearchOptions
    from cmcfit.fitting.verdict import Quality, QualityThresholds
    from cmcfit.io import MarkerMap, Trial, read_trial, write_trial
    from cmcfit.model import FitResult, JointModel
    from cmcfit.options import Weights
    from cmcfit.presets import AxisReference
    from cmcfit.results import CrossValidation, RangeOfMotion, RepetitionFit, SearchDiagnostics
    from cmcfit.simulate import PhantomOptions, simulate_cohort


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'cmcfit' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # the next look-up is a plain attribute
    return value


def __dir__() -> list[str]:
    return [*__all__, "__version__"]
