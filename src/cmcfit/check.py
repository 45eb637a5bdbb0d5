"""What a recording can identify, before (or instead of) a fit (docs/protocol.md).

:func:`check_trials` reads each trial with a marker map and says, without a search:

- ``marker_set``: three markers on each segment, rigid (inter-marker spread, no marker on
  another bone), not collinear (the smallest triangle angle), and the straightness of a T1–T2–T3
  chain (the share of samples in which the three thumb markers lie within ``chain_deg`` of a
  line: a marker chain across the MCP joint, as CMC1–MP1–IP, is straight whenever the MCP is);
- ``movement``: the FE and AA ranges (shortest arcs) under the literature axes
  (:data:`cmcfit.presets.COONEY`) and the principal ranges of the thumb's rotation about its mean
  orientation: a single-plane movement (second principal range below ``min_range_deg`` or
  below :data:`PLANE_SHARE` of the first) identifies one axis, not both;
- ``samples``: samples, usable samples (all six markers), the longest gap;
- ``identifies``: ``{fe, aa, ps}`` booleans, and one ``next_step``.

The thresholds are those of the verdict (:class:`~cmcfit.results.QualityThresholds`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cmcfit.fitting.conditioning import drop_flips, segment_checks
from cmcfit.fitting.costs import arc_range
from cmcfit.fitting.motion import relative_motion
from cmcfit.fitting.verdict import segment_reasons
from cmcfit.io import MarkerMap, Trial, read_trial, resolve_map
from cmcfit.joint import extract_angles, rotation_with_z
from cmcfit.presets import COONEY
from cmcfit.results import QualityThresholds

__all__ = ["CHAIN_DEG", "TrialCheck", "chain_straight_share", "check_trials", "next_step_of"]

#: A T1–T2–T3 chain is straight when its bend at T2 is below this, degrees.
CHAIN_DEG = 20.0
#: A chain straight in more than this share of the samples cannot define the thumb frame.
CHAIN_SHARE = 0.5
#: A movement whose second principal range is below this share of its first (or below
#: ``min_range_deg``) moves in a single plane: a phantom circumduction reaches about 0.5, the
#: isolated flexion and abduction trials of docs/protocol.md 0.16-0.33.
PLANE_SHARE = 0.35
#: Reasons of the segment checks that make a marker set unfit for the method.
_MARKER_CODES = {"non_rigid_segment", "thin_triangle", "degenerate_triangle", "many_frame_jumps"}


def chain_straight_share(thumb: np.ndarray, chain_deg: float = CHAIN_DEG) -> float:
    """Share of the samples in which T1, T2, T3 lie within ``chain_deg`` of a line (the bend
    at T2, 180° minus the angle T1–T2–T3, below ``chain_deg``).

    Parameters
    ----------
    thumb : ndarray, shape (n, 3, 3)
        T1, T2, T3, mm (any frame); rows with a NaN are left out.
    chain_deg : float

    Returns
    -------
    float
        In [0, 1]; NaN without a usable sample.

    >>> t = np.array([[[0, 0, 0], [40, 0, 0], [70, 5, 0]]], dtype=float)
    >>> chain_straight_share(t)
    1.0
    """
    p = np.asarray(thumb, dtype=float).reshape(-1, 3, 3)
    p = p[np.all(np.isfinite(p), axis=(1, 2))]
    if not len(p):
        return float("nan")
    a, b = p[:, 0] - p[:, 1], p[:, 2] - p[:, 1]
    cos = np.sum(a * b, axis=1) / np.maximum(np.linalg.norm(a, axis=1)
                                              * np.linalg.norm(b, axis=1), 1e-12)
    bend = 180.0 - np.rad2deg(np.arccos(np.clip(cos, -1.0, 1.0)))
    return float(np.mean(bend < chain_deg))


@dataclass(frozen=True)
class TrialCheck:
    """What one trial can identify (JSON-ready by :meth:`to_dict`)."""

    source: str
    identifies: dict[str, bool]
    marker_set: dict[str, Any]
    movement: dict[str, Any]
    samples: dict[str, Any]
    needs: tuple[str, ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        return {"source": self.source, "identifies": dict(self.identifies),
                "marker_set": self.marker_set, "movement": self.movement,
                "samples": self.samples}


def _principal_ranges_deg(R: np.ndarray) -> list[float]:
    """5th–95th percentile ranges of the rotation vectors about the mean orientation along
    their principal directions, degrees, largest first."""
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_matrix(R)
    rv = (rot.mean().inv() * rot).as_rotvec()
    rv = rv - rv.mean(axis=0)
    _, _, vt = np.linalg.svd(rv, full_matrices=False)
    proj = rv @ vt.T
    lo, hi = np.percentile(proj, [5, 95], axis=0)
    return sorted((float(np.rad2deg(v)) for v in hi - lo), reverse=True)


def _longest_gap(usable: np.ndarray) -> int:
    gap = best = 0
    for ok in usable:
        gap = 0 if ok else gap + 1
        best = max(best, gap)
    return best


def check_trial(trial: Trial, mm: MarkerMap, side: str,
                thresholds: QualityThresholds | None = None) -> TrialCheck:
    """:func:`check_trials` of one trial read already."""
    th = thresholds or QualityThresholds()
    markers = mm.apply(trial)
    usable = np.all(np.isfinite(markers), axis=(1, 2))
    n_usable = int(usable.sum())
    samples = {"n": int(trial.n_samples), "usable": n_usable,
               "longest_gap": _longest_gap(usable), "rate_hz": float(trial.rate_hz),
               "enough": n_usable >= th.min_samples}
    if n_usable < 3:
        return TrialCheck(trial.source, {"fe": False, "aa": False, "ps": False},
                          {"ok": False, "reasons": [{"code": "few_samples", "message":
                                                     f"{n_usable} usable samples"}]},
                          {}, samples, ("six markers visible in most samples",))
    whole = relative_motion(markers, mirror=(side == "left"), source=trial.source,
                            min_samples=1, h3_side=mm.h3_side)
    seg = segment_checks(markers, whole, trial.rate_hz, max_turn_deg=th.max_turn_deg,
                         source=trial.source)
    reasons = [r.to_dict() for r in segment_reasons([seg], th, borrowed=mm.borrowed())
               if r.code in _MARKER_CODES]
    share = chain_straight_share(markers[usable][:, 3:])
    if share > CHAIN_SHARE:
        reasons.append({"code": "straight_chain", "value": share, "severity": "unreliable",
                        "message": f"T1, T2, T3 lie within {CHAIN_DEG:g}° of a line in "
                                   f"{100 * share:.0f} % of the samples: a chain of markers "
                                   "along the thumb, not a triangle on its metacarpal",
                        "advice": "put T2 and T3 on the head of the thumb metacarpal, radial "
                                  "and ulnar (docs/protocol.md)"})
    ok = not reasons
    kept = drop_flips(whole, seg)  # a flipped run of the thumb frame is not movement
    R_h = rotation_with_z(COONEY.fe_hand)
    R_t = rotation_with_z(COONEY.aa_thumb).T
    theta = extract_angles(kept.R, R_h, R_t)
    fe, aa = (float(np.rad2deg(arc_range(theta[:, k]))) for k in (0, 2))
    principal = _principal_ranges_deg(kept.R)
    single = principal[1] < max(th.min_range_deg, PLANE_SHARE * principal[0])
    movement = {"fe_range_deg": fe, "aa_range_deg": aa, "principal_ranges_deg": principal,
                "single_plane": bool(single), "axes": COONEY.name}
    moves_fe = fe >= th.min_range_deg and (not single or fe >= aa)
    moves_aa = aa >= th.min_range_deg and (not single or aa > fe)
    identifies = {"fe": ok and moves_fe, "aa": ok and moves_aa}
    identifies["ps"] = identifies["fe"] and identifies["aa"]
    needs: list[str] = []
    codes = {r["code"] for r in reasons}
    if "non_rigid_segment" in codes or "straight_chain" in codes:
        needs.append("all three thumb markers on the thumb metacarpal (base, head radial, head "
                     "ulnar), none on a phalanx")
    if {"thin_triangle", "degenerate_triangle", "many_frame_jumps"} & codes:
        needs.append("each segment's third marker at least 10 mm off the line of the other two")
    if not (moves_fe and moves_aa):
        short = "".join(f", at least {th.min_range_deg:g}° of {n} ({n} moved {v:.0f}° here)"
                        for n, v in (("FE", fe), ("AA", aa)) if v < th.min_range_deg)
        plane = " (this one moved in a single plane)" if single else ""
        needs.append(f"a circumduction of the thumb, FE and AA together{short}{plane}")
    if not samples["enough"]:
        needs.append(f"at least {th.min_samples} samples with all six markers")
    return TrialCheck(trial.source, identifies, {"ok": ok, "reasons": reasons}, movement,
                      samples, tuple(needs))


def next_step_of(checks: Sequence[TrialCheck], command: str) -> str:
    """One next step for the checked trials: record again with what is missing, or fit them
    (``command``: the fit's command line), with a second repetition when there is one trial."""
    needs = list(dict.fromkeys(n for c in checks for n in c.needs))
    if needs:
        return (f"record again, with {'; '.join(needs)}; then check the new recording again "
                "(docs/protocol.md)")
    if len(checks) == 1:
        return (f"fit it ({command}), and record a second repetition of the same movement to "
                "fit both")
    return f"fit them ({command})"


def check_trials(
    trials: Sequence[Trial | str | os.PathLike],
    *,
    marker_map: MarkerMap | str | os.PathLike | None = None,
    side: str | None = None,
    thresholds: QualityThresholds | None = None,
) -> dict[str, Any]:
    """What the recordings can identify (module docstring): JSON-ready.

    Parameters
    ----------
    trials : sequence of Trial or path
    marker_map : MarkerMap, ``--map`` string, protocol TOML path, or None
    side : {"right", "left"}, optional
        Default: the map's, else right.
    thresholds : QualityThresholds, optional

    Returns
    -------
    dict
        ``identifies`` ``{fe, aa, ps}`` (every trial identifies it), ``marker_set`` ``{ok,
        reasons}`` (all trials), ``movement`` (the first trial's; each trial's under
        ``trials``), ``samples``, ``next_step`` and ``trials`` (each trial's own).

    Raises
    ------
    InputError
        If a trial cannot be read or lacks a mapped marker.
    """
    mm = resolve_map(marker_map)
    chosen = side or mm.side or "right"
    read = [t if isinstance(t, Trial) else read_trial(t) for t in trials]
    checks = [check_trial(t, mm, chosen, thresholds) for t in read]
    given = "" if marker_map is None or isinstance(marker_map, MarkerMap) else str(marker_map)
    quoted = f"'{given}'" if "," in given else given
    command = " ".join(["cmcfit fit", *(c.source for c in checks),
                        *(["--map", quoted] if given else []), "--side", chosen])
    return {
        "identifies": {k: all(c.identifies[k] for c in checks) for k in ("fe", "aa", "ps")},
        "marker_set": {"ok": all(c.marker_set["ok"] for c in checks),
                       "reasons": [dict(r, source=c.source) for c in checks
                                   for r in c.marker_set["reasons"]]},
        "movement": checks[0].movement,
        "samples": checks[0].samples,
        "next_step": next_step_of(checks, command),
        "trials": [c.to_dict() for c in checks],
    }


def check_lines(report: dict[str, Any]) -> list[str]:
    """The terminal lines of :func:`check_trials`."""
    lines = []
    for t in report["trials"]:
        ids = ", ".join(f"{k.upper()} {'yes' if v else 'no'}" for k, v in t["identifies"].items())
        lines.append(f"{t['source']}: identifies {ids}")
        s = t["samples"]
        lines.append(f"  samples: {s['usable']} of {s['n']} usable, longest gap "
                     f"{s['longest_gap']}")
        ms = t["marker_set"]
        lines.append(f"  marker set: {'ok' if ms['ok'] else 'NOT OK'}")
        for r in ms["reasons"]:
            lines.append(f"    {r['code']}: {r['message']}")
        m = t["movement"]
        if m:
            pr = ", ".join(f"{v:.0f}" for v in m["principal_ranges_deg"])
            lines.append(f"  movement: FE {m['fe_range_deg']:.0f}°, AA {m['aa_range_deg']:.0f}° "
                         f"(literature axes); principal ranges {pr}°"
                         + ("; a single-plane movement" if m["single_plane"] else ""))
    lines.append(f"next step: {report['next_step']}")
    return lines
