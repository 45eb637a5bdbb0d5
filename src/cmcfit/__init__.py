"""cmcfit: subject-specific kinematic models of the thumb carpometacarpal joint.

The anatomy-based method of Chang & Pollard (IEEE TBME 2008): from surface markers on the hand
dorsum and the thumb metacarpal, find the flexion–extension and abduction–adduction axes, the
pronation–supination rotation, the axis separation and skew, and the joint angles over time.

Start with :func:`fit_hand` (one hand from one or two calibration repetitions), :func:`angles` (a
fitted model applied to any trial), :func:`save_model` / :func:`load_model`, and
:func:`simulate_cohort` (phantom trials with a known truth).
"""

from cmcfit.api import JointAngles, angles, fit_hand, load_model, prepare, save_model
from cmcfit.errors import CmcfitError, FitError, InputError
from cmcfit.fitting.costs import Weights
from cmcfit.io import MarkerMap, Trial, read_trial, write_trial
from cmcfit.model import FitResult, JointModel
from cmcfit.simulate import PhantomOptions, simulate_cohort

__version__ = "0.1.0"

__all__ = [
    "CmcfitError",
    "FitError",
    "FitResult",
    "InputError",
    "JointAngles",
    "JointModel",
    "MarkerMap",
    "PhantomOptions",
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
