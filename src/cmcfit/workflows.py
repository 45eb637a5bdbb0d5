"""What ``cmcfit fit`` does, as one function a notebook can call: fit trial files, apply the
``--strict`` policy, run the bootstrap, and write the model file and the report.

:func:`fit_to_files` checks every output path before the fit (so nothing is lost), merges the
user's reference directions with the protocol file's, refuses to write anything when
``strict`` and the verdict is ``unreliable``, and writes the model before the report (a report
cut short leaves the model).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from cmcfit.api import axis_reference, fit_hand
from cmcfit.fitting.spec import FitSpec
from cmcfit.io import MarkerMap, Trial, resolve_map
from cmcfit.io.results import json_bytes
from cmcfit.model import FitResult
from cmcfit.names import DEFAULT_METHOD, Method, Repetitions, Side
from cmcfit.options import BootstrapOptions, ConditioningOptions, SearchOptions, Weights
from cmcfit.outputs import Output, check_outputs, map_inputs, report_outputs, write_output
from cmcfit.presets import COONEY, AxisReference
from cmcfit.results import QualityThresholds
from cmcfit.summary import fit_summary_lines

__all__ = ["FitRun", "fit_spec", "fit_to_files"]


def fit_spec(
    *,
    method: Method | str = DEFAULT_METHOD,
    weights: Weights | None = None,
    options: SearchOptions | None = None,
    conditioning: ConditioningOptions | None = None,
    thresholds: QualityThresholds | None = None,
    seed: int = 0,
    repetitions: Repetitions | None = None,
    constant_fe: np.ndarray | None = None,
    constant_aa: np.ndarray | None = None,
) -> FitSpec:
    """The spec of ``cmcfit fit`` (:meth:`cmcfit.fitting.spec.FitSpec.build`), with the axes
    of the ``constant`` method from a user's directions (the other one:
    :data:`cmcfit.presets.COONEY`'s; ``constant_axes`` in the errors).

    Raises
    ------
    ValueError
        As :meth:`FitSpec.build`.
    """
    constant = None
    if constant_fe is not None or constant_aa is not None:
        constant = AxisReference(constant_fe if constant_fe is not None else COONEY.fe_hand,
                                 constant_aa if constant_aa is not None else COONEY.aa_thumb,
                                 name="user")
    return FitSpec.build(method=method, weights=weights, options=options,
                         conditioning=conditioning, thresholds=thresholds, seed=seed,
                         repetitions=repetitions, constant_axes=constant)


@dataclass(frozen=True)
class FitRun:
    """What :func:`fit_to_files` did.

    Attributes
    ----------
    result : FitResult
        The fit (with its bootstrap when one ran).
    refused : bool
        ``strict`` and the verdict is ``unreliable``: nothing was written.
    output : Path or None
        The model file written (``-`` for standard output), or None.
    report : ReportFiles or None
        The report written (:class:`cmcfit.report.ReportFiles`), or None.
    """

    result: FitResult
    refused: bool = False
    output: Path | None = None
    report: Any = None

    def summary_lines(self, *, verbose: bool = False) -> list[str]:
        """The terminal summary: the verdict and the numbers, then the bootstrap's lines (and
        that nothing was written when no model file was asked for); ``verbose``: every reason
        line and its advice."""
        lines = fit_summary_lines(self.result, verbose=verbose)
        if self.result.uncertainty is not None:
            lines += self.result.uncertainty.summary_lines()
        if self.output is None and not self.refused:
            lines.append("  no -o given: the model was not written (-o MODEL.json keeps it)")
        return lines


def fit_to_files(
    trials: Sequence[Trial | str | os.PathLike],
    *,
    output: str | os.PathLike | None = None,
    report: str | os.PathLike | None = None,
    report_figures: bool = True,
    strict: bool = False,
    bootstrap: int | None = None,
    block_s: float = BootstrapOptions.block_s,
    workers: int | None = None,
    side: Side | None = None,
    marker_map: MarkerMap | str | os.PathLike | None = None,
    spec: FitSpec | None = None,
    seed: int = 0,
    fe_reference: np.ndarray | None = None,
    aa_reference: np.ndarray | None = None,
    on_progress: Callable[[int, int], None] | None = None,
    force: bool = False,
) -> FitRun:
    """Fit one hand and write its model file and report (what ``cmcfit fit`` does).

    Parameters
    ----------
    trials : sequence of Trial or path
        One or two calibration repetitions.
    output : path, optional
        Model file (JSON); ``-`` for standard output.
    report : path, optional
        HTML report page (its figures in ``<stem>_figures/`` with ``report_figures``).
    strict : bool
        Write nothing when the verdict is ``unreliable`` (``FitRun.refused``).
    bootstrap : int, optional
        Replicates of a moving-block bootstrap (blocks of ``block_s`` seconds, on ``workers``
        processes), kept in the model file.
    fe_reference, aa_reference : ndarray, shape (3,), optional
        A user's reference FE direction (hand TCS) and AA direction (thumb TCS); the other one
        is the protocol file's (:func:`cmcfit.api.axis_reference`).
    side, marker_map
        As in :func:`cmcfit.api.fit_hand`.
    spec : FitSpec, optional
        The fit's settings (:func:`fit_spec`, what ``cmcfit fit`` builds; default
        ``FitSpec.build(seed=seed)``).
    seed : int
        The bootstrap's seed (and the fit's, without ``spec``).
    on_progress : callable, optional
        ``on_progress(n_done, n_total)`` as the bootstrap's chunks of replicates finish.
    force : bool
        Replace an existing model file or report that cmcfit did not write (refused
        otherwise, :func:`cmcfit.outputs.check_outputs`).

    Returns
    -------
    FitRun

    Raises
    ------
    InputError
        If an output cannot be written or exists and is not cmcfit's (checked before the
        fit), a file cannot be read.
    FitError
        If the hand cannot be fitted.
    """
    if spec is None:
        spec = FitSpec.build(seed=seed)
    if fe_reference is not None or aa_reference is not None:
        spec = spec.with_reference(axis_reference(marker_map, fe=fe_reference,
                                                  aa=aa_reference))
    page = Path(report) if report is not None else None
    figures_dir = f"{page.stem}_figures" if page is not None and report_figures else None
    outs = [Output(Path(output), "-o", stdout_ok=True)] if output is not None else []
    if page is not None:
        outs += report_outputs(page, figures=figures_dir)
    inputs = [t for t in trials if not isinstance(t, Trial)]
    # before the fit: nothing is lost
    check_outputs(outs, [*inputs, *map_inputs(marker_map)], force=force)
    result = fit_hand(list(trials), side=side, marker_map=marker_map, spec=spec)
    if strict and result.quality is not None and result.quality.verdict == "unreliable":
        return FitRun(result, refused=True)
    if bootstrap is not None:
        from cmcfit.fitting.verdict import bootstrap_prior_reasons
        from cmcfit.uncertainty import bootstrap_trials

        unc = bootstrap_trials(result, list(trials), marker_map=marker_map, n=bootstrap,
                               block_s=block_s, seed=seed, workers=workers,
                               on_done=on_progress)
        result = replace(result, uncertainty=unc)
        extra = bootstrap_prior_reasons(unc.d_mm, result.weights.mu_d_mm,
                                        result.weights.sigma_d_mm, result.cost["d"],
                                        spec.thresholds)
        quality = result.quality
        if result.cone is not None and quality is not None:
            # the bootstrap's cones widen the calibrated ones: wide_cone is said again of them
            from cmcfit.fitting.cone import widened
            from cmcfit.fitting.verdict import cone_reasons
            from cmcfit.results import Quality

            result = replace(result, cone=widened(result.cone, unc))
            wide = cone_reasons(result.cone, spec.thresholds)
            if wide:  # (a cone that was wide is wider still: its reason is replaced)
                kept = [r for r in quality.reasons if r.code != "wide_cone"]
                result = replace(result, quality=Quality.of(kept))
                extra += wide
        if extra and result.quality is not None:  # a d interval that is the prior's, a wide cone
            from cmcfit.fitting.advice import with_next_step

            result = with_next_step(replace(result, quality=result.quality.with_reasons(extra)),
                                    spec.thresholds)
    if output is not None:  # the model first: a report cut short leaves the model
        write_output(output, json_bytes(result.to_dict()))
    files = None
    if page is not None:
        from cmcfit.report import write_hand_report

        files = write_hand_report(result, list(trials), page, marker_map=resolve_map(marker_map),
                                  side=result.model.side, figures=report_figures)
    return FitRun(result, output=None if output is None else Path(output), report=files)

