"""The notebook-level API: read trials, fit a hand, compute angles, save and load models.

The command-line tool is a thin layer over these functions.

Examples
--------
>>> import tempfile, pathlib
>>> import cmcfit
>>> from cmcfit.simulate import PhantomOptions
>>> out = pathlib.Path(tempfile.mkdtemp())
>>> truth = cmcfit.simulate_cohort(out, options=PhantomOptions(n_samples=1500), sides=("right",))
>>> hand = truth["hands"][0]
>>> result = cmcfit.fit_hand([out / t for t in hand["trials"]],
...                          marker_map=out / "protocol_right.toml")
>>> result.model.side, result.n_samples > 1000
('right', True)
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from cmcfit.errors import InputError
from cmcfit.fitting.advice import with_next_step
from cmcfit.fitting.conditioning import (
    ConditioningOptions,
    ConditioningReport,
    condition,
    drop_flips,
    segment_checks,
    with_rom,
)
from cmcfit.fitting.fit import fit_hand as fit_motions
from cmcfit.fitting.motion import RelativeMotion, relative_motion
from cmcfit.fitting.search import SearchOptions
from cmcfit.fitting.spec import FitSpec
from cmcfit.fitting.verdict import QualityThresholds, segment_reasons
from cmcfit.frames import hand_tcs, mirror_lab, points_in_frame
from cmcfit.io import MarkerMap, Trial, read_trial, resolve_map
from cmcfit.io.results import read_json, write_angles_csv, write_json
from cmcfit.model import FitResult, JointModel
from cmcfit.names import SIDES, Method, Repetitions, SearchKind, Side
from cmcfit.options import Weights
from cmcfit.presets import DEFAULT, AxisReference, reference_from

__all__ = [
    "ConditioningOptions",
    "FitSpec",
    "JointAngles",
    "Prepared",
    "angles",
    "axis_reference",
    "fit_hand",
    "load_model",
    "prepare",
    "resolve_side",
    "save_model",
]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class JointAngles:
    """Joint angles of a trial under a model.

    Attributes
    ----------
    time_s : ndarray, shape (n_samples,)
        Sample times of the trial, s.
    theta : ndarray, shape (n_samples, 3)
        (θ1 FE, θ2 PS, θ3 AA), radians; NaN where a marker was missing.
    source : str
    """

    time_s: np.ndarray
    theta: np.ndarray
    source: str

    @property
    def degrees(self) -> np.ndarray:
        """(θ1, θ2, θ3) in degrees, shape (n_samples, 3)."""
        return np.rad2deg(self.theta)

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write ``time_s,fe_deg,ps_deg,aa_deg`` (NaN where missing), atomically."""
        write_angles_csv(path, self.time_s, self.degrees)


def _trial(t: Trial | str | os.PathLike) -> Trial:
    return t if isinstance(t, Trial) else read_trial(t)


def resolve_side(side: str | None, marker_map: MarkerMap) -> Side:
    """The side to use: the argument, else the protocol file's, else right."""
    chosen = side or marker_map.side or "right"
    if chosen not in SIDES:
        raise InputError(None, f"side must be 'right' or 'left', got {chosen!r}")
    if side and marker_map.side and side != marker_map.side:
        raise InputError(marker_map.source, f"protocol says side {marker_map.side!r} but "
                                            f"{side!r} was asked for")
    return chosen


class Prepared(NamedTuple):
    """A repetition ready to fit: its relative motion and what conditioning did to it."""

    motion: RelativeMotion
    report: ConditioningReport


def prepare(
    trial: Trial | str | os.PathLike,
    *,
    marker_map: MarkerMap | str | os.PathLike | None = None,
    side: Side | None = None,
    conditioning: ConditioningOptions | None = None,
    spec: FitSpec | None = None,
) -> Prepared:
    """Read a trial (if a path), condition it and prepare its relative motion.

    This is what :func:`fit_hand` does to each repetition before the search.

    Parameters
    ----------
    trial : Trial or path
    marker_map : MarkerMap, ``--map`` string, ``"preset:NAME"``, protocol TOML path, or None
        (H1..T3 labels).
    side : {"right", "left"}, optional
        Left hands are mirrored into the right-hand frame.
    conditioning : ConditioningOptions, optional
        Static-end clipping and motion checks (:mod:`cmcfit.fitting.conditioning`); the default
        clips static runs of at least 0.5 s under 20 mm/s.
        ``ConditioningOptions(clip_static=False)`` keeps every sample.
    spec : FitSpec, optional
        A fit's settings: its conditioning and its thresholds (the frame-to-frame turns
        dropped, ``max_turn_deg``), so that the samples are exactly the fit's; not with
        ``conditioning``.

    Returns
    -------
    Prepared
        ``(motion, report)``: the kept samples as a
        :class:`~cmcfit.fitting.motion.RelativeMotion` (``motion.keep`` spans trial samples
        ``report.start`` to ``report.stop``) and the
        :class:`~cmcfit.fitting.conditioning.ConditioningReport`.

    Raises
    ------
    InputError
        If the file cannot be read or a mapped marker is not in it.
    FitError
        If fewer than 100 samples are usable, a segment's markers are collinear, or the motion
        is degenerate (see :func:`cmcfit.fitting.conditioning.condition`).
    """
    if spec is None:
        spec = FitSpec.build(conditioning=conditioning)
    elif conditioning is not None:
        raise ValueError("Give `spec` or `conditioning`, not both")
    return Prepared(*_prepared(trial, marker_map, side, spec))


def _prepared(
    trial: Trial | str | os.PathLike,
    marker_map: MarkerMap | str | os.PathLike | None,
    side: str | None,
    spec: FitSpec,
) -> tuple[RelativeMotion, ConditioningReport]:
    mm = resolve_map(marker_map)
    side = resolve_side(side, mm)
    tr = _trial(trial)
    markers = mm.apply(tr)
    whole = relative_motion(markers, mirror=(side == "left"), source=tr.source,
                            h3_side=mm.h3_side)
    checks = segment_checks(markers, whole, tr.rate_hz,
                            max_turn_deg=spec.thresholds.max_turn_deg, source=tr.source)
    motion, report = condition(drop_flips(whole, checks), tr.rate_hz, spec.conditioning)
    damaged = tuple(int(row[0]) for row in tr.meta.get("damaged_rows") or ())
    report = replace(report, segments=checks, damaged_rows=damaged)
    if damaged:  # rows the reader dropped count among the fit's dropped samples
        motion = replace(motion, n_damaged=len(damaged))
    return motion, report


def axis_reference(
    marker_map: MarkerMap | str | os.PathLike | None = None,
    reference: AxisReference | None = None,
    *,
    fe: np.ndarray | list[float] | None = None,
    aa: np.ndarray | list[float] | None = None,
) -> AxisReference:
    """The axis reference of a fit (hemisphere centres and reported signs, docs/conventions.md).

    Parameters
    ----------
    marker_map : MarkerMap, ``--map`` string, protocol TOML path, or None
    reference : AxisReference, optional
        Used as it is when given.
    fe, aa : array_like, shape (3,), optional
        A user's FE direction (hand TCS) and AA direction (thumb TCS); the other one is the
        protocol file's, else :data:`cmcfit.presets.DEFAULT`'s (the reference is named
        ``custom``).

    Returns
    -------
    AxisReference
        ``reference``; else the user's directions; else the protocol file's ``[reference]``
        directions (the missing one from the default); else :data:`~cmcfit.presets.DEFAULT`.
    """
    if reference is not None:
        if fe is not None or aa is not None:
            raise ValueError("Give `reference` or `fe`/`aa`, not both")
        return reference
    mm = resolve_map(marker_map)
    if fe is not None or aa is not None:
        keep = [None if v is None else np.asarray(v, dtype=float)
                for v in (mm.fe_reference, mm.aa_reference)]
        return reference_from(fe if fe is not None else keep[0],
                              aa if aa is not None else keep[1])
    if mm.fe_reference is None and mm.aa_reference is None:
        return DEFAULT
    return AxisReference(
        fe_hand=np.asarray(mm.fe_reference if mm.fe_reference else DEFAULT.fe_hand),
        aa_thumb=np.asarray(mm.aa_reference if mm.aa_reference else DEFAULT.aa_thumb),
        name=f"protocol file {mm.source}",
    )


def fit_hand(
    trials: Sequence[Trial | str | os.PathLike],
    *,
    side: Side | None = None,
    marker_map: MarkerMap | str | os.PathLike | None = None,
    weights: Weights | None = None,
    reference: AxisReference | None = None,
    options: SearchOptions | None = None,
    seed: int | np.random.Generator | None = None,
    method: Method | None = None,
    conditioning: ConditioningOptions | None = None,
    constant_axes: AxisReference | None = None,
    search: SearchKind | None = None,
    restarts: int | None = None,
    thresholds: QualityThresholds | None = None,
    repetitions: Repetitions | None = None,
    spec: FitSpec | None = None,
) -> FitResult:
    """Fit the CMC joint model of one hand from one or two repetitions.

    Parameters
    ----------
    trials : sequence of Trial or path
        One or two calibration repetitions of the same hand.
    side : {"right", "left"}, optional
        Default: the protocol file's side, else right.
    marker_map : MarkerMap, ``--map`` string, protocol TOML path, or None
    weights : Weights, optional
        Anatomy cost weights (σ2 = 5°, µd = 5 mm, σd = 5 mm).
    reference : AxisReference, optional
        Hemisphere centres and sign convention (default: the protocol file's, else
        :data:`cmcfit.presets.DEFAULT`, the Cooney preset).
    options : SearchOptions, optional
        The search over axis directions (:func:`cmcfit.fitting.search.search_axes`); default
        ``SearchOptions()``, the ``global`` search over the admissible set. Its ``admissible``
        field sets the set (``Admissible(max_range_deg=..., singularity_margin_deg=...)``;
        ``Admissible(enabled=False)`` is the literal published problem, docs/admissible.md).
    seed : int or numpy.random.Generator, optional
        Default 0. An int ``s``: repetition i searches with the seed sequence (s, i). A
        Generator: ``s`` is one draw from it, recorded in the model file
        (:func:`cmcfit.fitting.spec.hand_seed`).
    method : {"anatomy", "constant", "recon3", "recon2", "anatomy-robust", "hybrid"}, optional
        Default: hybrid (:data:`cmcfit.names.DEFAULT_METHOD`), the two-stage estimator;
        ``"anatomy"`` is the published anatomy cost. How the axes are found
        (:func:`cmcfit.fitting.fit.fit_hand`).
    conditioning : ConditioningOptions, optional
        Static-end clipping and the checks of the motion (default: clip static runs of at
        least 0.5 s under 20 mm/s; warn under 500 usable samples or 10 deg FE or AA range).
    constant_axes : AxisReference, optional
        Axes of the ``constant`` method (default :data:`cmcfit.presets.COONEY`).
    search, restarts : optional
        Shorthand for ``options=SearchOptions(kind=search, restarts=restarts)``; not with
        ``options``.
    thresholds : QualityThresholds, optional
        Thresholds of the verdict (default ``QualityThresholds()``, docs/verdict.md).
    repetitions : {"cross-validate", "joint"}, optional
        How the repetitions are combined (default: ``joint`` for ``hybrid``, ``cross-validate``
        for the others; :func:`cmcfit.fitting.fit.fit_hand`).
    spec : FitSpec, optional
        All of the fit's settings at once (:class:`cmcfit.fitting.spec.FitSpec`); not with
        ``weights``, ``reference``, ``options``, ``seed``, ``method``, ``conditioning``,
        ``constant_axes``, ``search``, ``restarts``, ``thresholds`` or ``repetitions``. Its
        ``reference`` None is the protocol file's, else :data:`cmcfit.presets.DEFAULT`.

    Returns
    -------
    FitResult
        ``quality`` is the verdict on the fit (``ok``, ``warning`` or ``unreliable`` and its
        reasons). ``repetitions[i].conditioning`` says what was clipped from repetition i, its range
        of motion under the fitted model and any warnings
        (:meth:`cmcfit.fitting.conditioning.ConditioningReport.to_dict`).

    Raises
    ------
    InputError
        If a file cannot be read or a mapped marker is not in it.
    FitError
        If a repetition cannot be fitted (too few usable samples, collinear markers, a thumb
        that does not move relative to the hand).
    """
    if not 1 <= len(trials) <= 2:
        raise InputError(None, f"expected one or two repetitions, got {len(trials)}")
    given: dict[str, Any] = {k: v for k, v in (("method", method), ("seed", seed), ("weights", weights),
                               ("reference", reference),
                               ("options", options), ("conditioning", conditioning),
                               ("constant_axes", constant_axes), ("search", search),
                               ("restarts", restarts), ("thresholds", thresholds),
                               ("repetitions", repetitions)) if v is not None}
    if spec is None:
        spec = FitSpec.build(**given)
    elif given:
        raise ValueError(f"Give `spec` or the settings it holds ({', '.join(sorted(given))}), "
                         "not both")
    mm = resolve_map(marker_map)
    side = resolve_side(side, mm)
    spec = spec.with_reference(axis_reference(mm, spec.reference))
    read = [_trial(t) for t in trials]
    prepared = [_prepared(t, mm, side, spec) for t in read]
    result = fit_motions([m for m, _ in prepared], spec, side=side)
    result = _with_conditioning(result, prepared)
    if result.quality is not None:
        extra = segment_reasons([r.segments for _, r in prepared if r.segments is not None],
                                spec.thresholds, borrowed=mm.borrowed())
        if extra:
            result = replace(result, quality=result.quality.with_reasons(extra))
    result = _with_hand_markers(result, read, prepared, mm)
    as_given = None if marker_map is None or isinstance(marker_map, MarkerMap) else str(marker_map)
    result = replace(result, model=replace(result.model, marker_map=mm.to_model(as_given)))
    return with_next_step(result, spec.thresholds)


def _with_hand_markers(
    result: FitResult,
    trials: list[Trial],
    prepared: list[tuple[RelativeMotion, ConditioningReport]],
    mm: MarkerMap,
) -> FitResult:
    """The result with the mean positions of H1, H2, H3 in the hand TCS over the fitted samples
    (``hand_markers_mm`` of the model file, which the exports place on the hand body)."""
    parts = []
    for tr, (motion, report) in zip(trials, prepared):
        m = mm.apply(tr)[report.start:report.stop][motion.keep, :3]
        if motion.mirrored:
            m = mirror_lab(m)
        R, o, _ = hand_tcs(m[:, 0], m[:, 1], m[:, 2], h3_side=mm.h3_side)
        parts.append(points_in_frame(R, o, m))
    H = np.concatenate(parts).mean(axis=0)
    return replace(result, model=replace(result.model, hand_markers_mm=H))


def _with_conditioning(
    result: FitResult, prepared: list[tuple[RelativeMotion, ConditioningReport]]
) -> FitResult:
    """The result with each repetition's conditioning report (and range of motion)."""
    reps = []
    for rep, (motion, report) in zip(result.repetitions, prepared):
        reps.append(replace(rep, conditioning=with_rom(report, result.model.angles(motion))
                            .record()))
    return replace(result, repetitions=tuple(reps))


def angles(
    model: JointModel,
    trial: Trial | str | os.PathLike,
    *,
    marker_map: MarkerMap | str | os.PathLike | None = None,
) -> JointAngles:
    """Apply a fitted model to any trial of the same hand.

    Parameters
    ----------
    model : JointModel
    trial : Trial or path
    marker_map : as in :func:`fit`
        Default: the map the model remembers (its model file's ``marker_map``) when the trial
        has its labels, else the identity map. A map given here wins.

    Returns
    -------
    JointAngles
        One row per sample of the trial; NaN where a marker was missing.

    Raises
    ------
    InputError
        If the protocol file gives a side other than the model's (a left model on a right
        trial gives plausible-looking wrong angles), or the trial cannot be read.
    """
    tr = _trial(trial)
    mm = resolve_map(marker_map) if marker_map is not None else _remembered_map(model, tr)
    if mm.side is not None and mm.side != model.side:
        raise InputError(mm.source, f"protocol says side {mm.side!r} but the model is of a "
                                    f"{model.side} hand: refusing angles of the wrong hand")
    motion = relative_motion(mm.apply(tr), mirror=model.mirrored, source=tr.source,
                             min_samples=1, h3_side=mm.h3_side)
    theta = np.full((tr.n_samples, 3), np.nan)
    theta[motion.keep] = model.angles(motion)
    return JointAngles(time_s=np.asarray(tr.time_s), theta=theta, source=tr.source)


def _remembered_map(model: JointModel, trial: Trial) -> MarkerMap:
    """The map a model remembers, when the trial has its labels (else the identity map: the
    error then names the markers the trial lacks)."""
    if model.marker_map is None:
        return MarkerMap.default()
    mm = MarkerMap.from_model(model.marker_map, source="the model's marker_map")
    have = set(trial.labels)
    if set(mm.labels.values()) <= have or not set(MarkerMap.default().labels.values()) <= have:
        return mm
    return MarkerMap.default()


def save_model(result: FitResult, path: str | os.PathLike) -> None:
    """Write a model file (JSON, schema ``cmcfit.model/1``) atomically."""
    write_json(path, result.to_dict())


def load_model(path: str | os.PathLike) -> JointModel:
    """Read the kinematic model from a model file."""
    return JointModel.from_dict(read_json(path), source=str(Path(path)))
