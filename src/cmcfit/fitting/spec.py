"""What a fit is asked to do, as one frozen value built and checked once: :class:`FitSpec`.

The command line, a manifest's task and the API build a spec (:meth:`FitSpec.build`, the one
place the defaults of a fit are filled in); every later layer — the fit, the refit, the
bootstrap, the sensitivity, the validation, the study — takes the spec as it is. The bootstrap
prepares its trials by the same spec as the fit, so its replicates resample the fit's own
samples (docs/method.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from cmcfit.fitting.methods import FitMethod, method_of
from cmcfit.names import DEFAULT_METHOD, REPETITIONS, Method, Repetitions
from cmcfit.options import ConditioningOptions, KernelWeights, SearchOptions, Weights
from cmcfit.presets import COONEY, DEFAULT, AxisReference
from cmcfit.results import QualityThresholds

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.model import FitResult

__all__ = ["FitSpec", "hand_seed"]


def hand_seed(seed: int | np.random.Generator) -> int:
    """The integer seed of a fit: ``seed`` itself, or one draw from a Generator.

    A :class:`numpy.random.Generator` gives ``int(seed.integers(2**63))`` (one draw, so the
    Generator advances and the same Generator state gives the same fit).
    """
    if isinstance(seed, np.random.Generator):
        return int(seed.integers(2**63))
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"Expected `seed` an int or a numpy Generator, got {type(seed).__name__}")
    return int(seed)


@dataclass(frozen=True)
class FitSpec:
    """The settings of one fit, resolved and checked (build it with :meth:`build`).

    Attributes
    ----------
    method : FitMethod
        How the axes are found (:mod:`cmcfit.fitting.methods`).
    weights : Weights
        The anatomy cost's weights as given (degrees, mm), as the model file records them;
        :attr:`kernel_weights` are the same in kernel units.
    options : SearchOptions
        The search that runs (``kind="none"`` for a method that does not search) and its
        admissible set.
    thresholds : QualityThresholds
        Thresholds of the verdict, and of the frame-to-frame turns that preparing a trial
        drops (``max_turn_deg``).
    conditioning : ConditioningOptions
        How each repetition is conditioned before the fit.
    seed : int
        The fit's seed (repetition i searches with the seed sequence (seed, i)).
    repetitions : {"cross-validate", "joint"}
        How the repetitions are combined.
    reference : AxisReference or None
        Hemisphere centres and reported signs; None: the protocol file's
        (:func:`cmcfit.api.fit_hand` resolves it), else :data:`cmcfit.presets.DEFAULT`.
    constant_axes : AxisReference
        The axes of a method that does not search (default :data:`cmcfit.presets.COONEY`).
    kernel_weights : KernelWeights
        The weights in kernel units (σ2 in radians), what the searches and kernels take.
    """

    method: FitMethod
    weights: Weights
    options: SearchOptions
    thresholds: QualityThresholds
    conditioning: ConditioningOptions
    seed: int
    repetitions: Repetitions
    reference: AxisReference | None = None
    constant_axes: AxisReference = COONEY
    kernel_weights: KernelWeights = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        checks: list[tuple[str, Any, type]] = [
            ("method", self.method, FitMethod), ("weights", self.weights, Weights),
            ("options", self.options, SearchOptions),
            ("thresholds", self.thresholds, QualityThresholds),
            ("conditioning", self.conditioning, ConditioningOptions),
            ("constant_axes", self.constant_axes, AxisReference)]
        if self.reference is not None:
            checks.append(("reference", self.reference, AxisReference))
        for name, value, kind in checks:
            if not isinstance(value, kind):
                raise TypeError(f"Expected `{name}` a {kind.__name__}, got "
                                f"{type(value).__name__}")
        if self.repetitions not in REPETITIONS:
            raise ValueError(f"Expected `repetitions` in {REPETITIONS}, got "
                             f"{self.repetitions!r}")
        if self.repetitions == "joint" and not self.method.searches:
            raise ValueError(f"Expected `repetitions` 'cross-validate' with the {self.method.name}"
                             " method: `repetitions` joint needs a search method "
                             f"({self.method.name} does not search)")
        if (self.options.kind == "none") == self.method.searches:
            raise ValueError(f"Expected the search of the {self.method.name} method "
                             f"({self.method.search_options(self.options).kind!r}), got "
                             f"{self.options.kind!r}")
        object.__setattr__(self, "kernel_weights", self.weights.kernel)

    @classmethod
    def build(
        cls,
        *,
        method: Method | str | FitMethod = DEFAULT_METHOD,
        weights: Weights | None = None,
        options: SearchOptions | None = None,
        search: str | None = None,
        restarts: int | None = None,
        thresholds: QualityThresholds | None = None,
        conditioning: ConditioningOptions | None = None,
        seed: int | np.random.Generator = 0,
        repetitions: Repetitions | str | None = None,
        reference: AxisReference | None = None,
        constant_axes: AxisReference | None = None,
    ) -> FitSpec:
        """The spec of a fit from its arguments (those of :func:`cmcfit.api.fit_hand`): the one
        place the defaults of a fit are filled in.

        ``method`` defaults to :data:`cmcfit.names.DEFAULT_METHOD` (``hybrid``; ``"anatomy"``
        is the published anatomy cost). ``search`` and ``restarts`` are shorthand for
        ``options=SearchOptions(kind=search, restarts=restarts)`` (not with ``options``);
        ``repetitions`` None is the method's default (``joint`` for ``hybrid``,
        ``cross-validate`` for the others), ``"each"`` reads as ``cross-validate``. A Generator
        ``seed`` gives one draw (:func:`hand_seed`).

        Raises
        ------
        ValueError
            An unknown method or repetitions mode, ``joint`` with a method that does not
            search, ``constant_axes`` with one that does, or ``options`` with
            ``search``/``restarts``.
        """
        m = method_of(method)
        if options is not None and (search is not None or restarts is not None):
            raise ValueError("Give `options` or `search`/`restarts`, not both")
        if options is None:
            shorthand: dict[str, Any] = {}
            if search is not None:
                shorthand["kind"] = search
            if restarts is not None:
                shorthand["restarts"] = restarts
            options = SearchOptions(**shorthand)
        if constant_axes is not None and m.searches:
            raise ValueError(f"Expected `constant_axes` only with a method that does not "
                             f"search, got method {m.name!r}")
        mode = m.repetitions if repetitions is None else (
            "cross-validate" if repetitions == "each" else repetitions)
        return cls(method=m, weights=Weights() if weights is None else weights,
                   options=m.search_options(options),
                   thresholds=QualityThresholds() if thresholds is None else thresholds,
                   conditioning=ConditioningOptions() if conditioning is None else conditioning,
                   seed=hand_seed(seed), repetitions=mode,  # type: ignore[arg-type]
                   reference=reference,
                   constant_axes=COONEY if constant_axes is None else constant_axes)

    @classmethod
    def from_result(cls, result: FitResult, *, thresholds: QualityThresholds | None = None,
                    conditioning: ConditioningOptions | None = None) -> FitSpec:
        """The spec a fit ran with, as its model file records it (method, weights, search and
        admissible set, seed, repetitions mode, reference; a ``constant`` fit's axes are its
        model's). The model file does not hold the thresholds nor the conditioning: give them
        (default: the defaults)."""
        m = method_of(result.model.method)
        constant = None if m.searches else AxisReference(
            result.model.fe_axis, result.model.aa_axis, name="fit")
        return cls.build(method=m, weights=result.weights, options=result.optimizer.options,
                         thresholds=thresholds, conditioning=conditioning,
                         seed=result.optimizer.seed, repetitions=result.repetitions_mode,
                         reference=result.reference, constant_axes=constant)

    @property
    def reference_axes(self) -> AxisReference:
        """The reference the search and the reported signs use: :attr:`reference`, else
        :data:`cmcfit.presets.DEFAULT`."""
        return DEFAULT if self.reference is None else self.reference

    @property
    def admissible(self):  # -> Admissible
        """The admissible set the search minimises over (``options.admissible``)."""
        return self.options.admissible

    def with_weights(self, weights: Weights) -> FitSpec:
        """The same spec with other weights (a draw of the sensitivity)."""
        return replace(self, weights=weights)

    def with_reference(self, reference: AxisReference) -> FitSpec:
        """The same spec with its reference resolved."""
        return replace(self, reference=reference)
