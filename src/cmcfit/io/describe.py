"""What ``cmcfit markers`` reports about a trial: :func:`describe`."""

from __future__ import annotations

import math

import numpy as np

from cmcfit.io.trial import Trial

__all__ = ["describe"]


def describe(trial: Trial) -> dict:
    """What ``cmcfit markers`` reports about a trial: a JSON-ready dict.

    Parameters
    ----------
    trial : Trial

    Returns
    -------
    dict
        ``source``, ``format``, ``labels`` (list, as stored; a repeated label appears once per
        marker), ``rate_hz``, ``units`` (as stored), ``n_samples``, ``duration_s``,
        ``missing_fraction`` (selector → share of samples where the marker is missing; the
        selector is the label, or ``LABEL#k`` for a repeated label, as a marker map names it),
        ``repeated`` (label → count, for labels that repeat), ``presets`` (the built-in marker
        maps whose six labels are all in the file), ``proposed_maps`` (the maps that fit,
        also through ``SUBJECT:LABEL`` prefixes, each with its ``--map`` value and warnings:
        :func:`cmcfit.io.markersets.propose`), ``zero_gaps`` (marker samples at exactly
        (0, 0, 0), read as gaps) and, for C3D, ``processor`` and ``storage``.
    """
    from cmcfit.io.markersets import propose

    gaps = ~np.isfinite(trial.markers).all(axis=2)
    fraction = gaps.mean(axis=0) if trial.n_samples else np.ones(len(trial.labels))
    counts: dict[str, int] = {}
    for label in trial.labels:
        counts[label] = counts.get(label, 0) + 1
    proposals = propose(trial)
    t = np.asarray(trial.time_s, dtype=float)
    duration = float(t[-1] - t[0]) if trial.n_samples > 1 else 0.0
    out: dict = {
        "source": trial.source,
        "format": trial.format,
        "labels": list(trial.labels),
        "rate_hz": float(trial.rate_hz),
        "units": trial.units,
        "n_samples": int(trial.n_samples),
        "duration_s": duration if math.isfinite(duration) else None,
        "missing_fraction": {
            sel: float(f) for sel, f in zip(trial.selectors, fraction.tolist())
        },
        "repeated": {k: v for k, v in counts.items() if v > 1},
        "presets": [p.preset for p in proposals if p.option == f"preset:{p.preset}"],
        "proposed_maps": [p.to_dict() for p in proposals],
        "zero_gaps": int(trial.meta.get("zero_gaps", 0)),
    }
    if trial.format == "c3d":
        out["processor"] = trial.meta.get("processor")
        out["storage"] = trial.meta.get("storage")
    return out
