"""Whether a fit's own signs tell the truth, measured on phantom hands (docs/validation.md).

Three questions, asked of per-fit rows (:func:`cmcfit.validation.fit_row`: what a fit shows
beside its true errors, from ``cmcfit validate`` or benchmarks/calibration.py):

* **Cones** (:func:`coverage_rows`): does the calibrated 95 % cone hold the true axis (and, for
  a fit of one repetition, the other repetition's own axis), and how wide is it against the
  true error (sharpness: the median half-angle against three times the median error + 2°)?
* **Verdicts** (:func:`verdict_rows`): does ``ok`` bound the error (no ``ok`` fit with an FE
  error above 10° or an AA error above 20°), are most fits beyond those bounds not ``ok``, and
  do most fits within them stay ``ok``?
* **Methods** (:func:`pooled_rows`): per hand, one method's axis error minus another's, pooled
  over generators and levels, with a 95 % bootstrap interval of the mean.

:func:`recalibrated` recomputes each row's cone and verdict from the row's observables with the
package's constants (:mod:`cmcfit.fitting.cone`), so rows collected once can be read again
after a change of the constants or the thresholds.
"""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from cmcfit.names import DEFAULT_METHOD, PAPER_METHODS
from cmcfit.results import CODES, VERDICTS, QualityThresholds
from cmcfit.stats import mean_interval

if TYPE_CHECKING:  # pragma: no cover
    from cmcfit.fitting.cone import MethodTerms

__all__ = ["BOUNDS_DEG", "COVERAGE_COLUMNS", "POOLED_COLUMNS", "VERDICT_COLUMNS", "coverage_rows",
           "pooled_rows", "read_rows", "recalibrated", "table", "trust_markdown",
           "verdict_rows"]

#: The levels a cone and a verdict are held to (the hard level is shown, not held).
HELD_LEVELS = ("exact", "default", "moderate")

#: The errors an ``ok`` fit promises not to exceed, degrees (docs/validation.md).
BOUNDS_DEG = {"fe": 10.0, "aa": 20.0}

COVERAGE_COLUMNS = ("generator", "level", "approach", "repetitions", "hands",
                    "FE truth in cone", "AA truth in cone", "FE other rep in cone",
                    "AA other rep in cone", "FE cone median deg", "FE err median deg",
                    "AA cone median deg", "AA err median deg", "sharp")

VERDICT_COLUMNS = ("generator", "level", "approach", "ok", "warning", "unreliable",
                   "ok FE err max deg", "ok AA err max deg", "not-ok FE err median deg",
                   "not-ok AA err median deg", "ok beyond bounds", "beyond bounds not ok",
                   "within bounds ok")

POOLED_COLUMNS = ("axis", "approach", "vs", "hands", "mean diff deg", "95% CI deg",
                  "approach mean deg", "vs mean deg")

#: The row keys a cone reads (:class:`cmcfit.fitting.cone.Observed`), beside the repetitions.
_OBSERVED = ("rms_mm", "between_fe_deg", "between_aa_deg", "two_dof_fe_deg", "two_dof_aa_deg")
_INT = {"hand", "seed", "repetitions_fitted", "n_samples", "n_repetitions"}
_TEXT = {"generator", "level", "approach", "verdict", "codes"}


def read_rows(path: str | os.PathLike) -> list[dict]:
    """Per-fit rows written as CSV (numbers back as float, empty cells as NaN)."""
    out = []
    with open(path, newline="", encoding="utf-8") as fh:
        for r in csv.DictReader(fh):
            row: dict[str, Any] = {}
            for k, v in r.items():
                if k is None:  # a row longer than the header
                    continue
                if k in _TEXT:
                    row[k] = v or ""
                elif k in _INT:
                    row[k] = int(float(v)) if v not in ("", None) else 0
                else:
                    try:
                        row[k] = float(v) if v not in ("", None) else float("nan")
                    except ValueError:
                        row[k] = v
            out.append(row)
    return out


def _f(row: dict, key: str) -> float:
    v = row.get(key, float("nan"))
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def recalibrated(rows: Sequence[dict], thresholds: QualityThresholds | None = None, *,
                 calibration: Mapping[str, MethodTerms] | None = None) -> list[dict]:
    """The rows with the cone (``cone_fe_deg``, ``cone_aa_deg``) and the verdict (``verdict``,
    ``codes``) the package's constants (or ``calibration``'s) and ``thresholds`` give from each
    row's observables: the other codes are kept, ``wide_cone`` is decided again."""
    from cmcfit.fitting.cone import Observed, calibrated_cone
    from cmcfit.fitting.verdict import cone_reasons

    th = thresholds or QualityThresholds()
    out = []
    for r in rows:
        r = dict(r)
        seen = Observed.from_dict({**{k: _f(r, k) for k in _OBSERVED},
                                   "repetitions": int(r.get("n_repetitions") or 2)})
        cone = calibrated_cone(str(r["approach"]), seen, calibration=calibration)
        codes = [c for c in str(r.get("codes", "")).split() if c != "wide_cone"]
        if cone is not None:
            r["cone_fe_deg"], r["cone_aa_deg"] = cone.fe_deg, cone.aa_deg
            codes += [x.code for x in cone_reasons(cone, th)]
        else:
            r["cone_fe_deg"] = r["cone_aa_deg"] = float("nan")
        r["codes"] = " ".join(codes)
        r["verdict"] = VERDICTS[max((VERDICTS.index(CODES[c]) for c in codes), default=0)]
        out.append(r)
    return out


def _groups(rows: Sequence[dict], keys: Sequence[str]) -> dict[tuple, list[dict]]:
    out: dict[tuple, list[dict]] = {}
    for r in rows:
        out.setdefault(tuple(r[k] for k in keys), []).append(r)
    return out


def _col(sel: Sequence[dict], key: str) -> np.ndarray:
    return np.array([_f(r, key) for r in sel], dtype=float)


def _share(inside: np.ndarray) -> float:
    return float(np.mean(inside)) if inside.size else float("nan")


def coverage_rows(rows: Sequence[dict], cone: str = "cone") -> list[dict]:
    """Per generator, level, approach and repetitions fitted: the share of fits whose cone
    (columns ``{cone}_fe_deg``, ``{cone}_aa_deg``) holds the true axis and the other
    repetition's own axis (fits of one repetition), the median half-angles against the median
    true errors, and whether the cone is sharp (median half-angle ≤ 3 × median error + 2°, both
    axes)."""
    out = []
    for key, sel in _groups([r for r in rows if np.isfinite(_f(r, f"{cone}_fe_deg"))],
                            ("generator", "level", "approach", "repetitions_fitted")).items():
        cells: dict[str, Any] = dict(zip(COVERAGE_COLUMNS[:4], key))
        cells["hands"] = len(sel)
        sharp = True
        for ax in ("fe", "aa"):
            half, err = _col(sel, f"{cone}_{ax}_deg"), _col(sel, f"{ax}_err_deg")
            other = _col(sel, f"other_{ax}_deg")
            A = ax.upper()
            cells[f"{A} truth in cone"] = _share(err <= half)
            known = np.isfinite(other)
            cells[f"{A} other rep in cone"] = (_share(other[known] <= half[known])
                                              if known.any() else float("nan"))
            cells[f"{A} cone median deg"] = float(np.median(half))
            cells[f"{A} err median deg"] = float(np.median(err))
            sharp &= bool(np.median(half) <= 3 * np.median(err) + 2)
        cells["sharp"] = "yes" if sharp else "no"
        out.append(cells)
    return out


def verdict_rows(rows: Sequence[dict], bounds: dict[str, float] | None = None) -> list[dict]:
    """Per generator, level and approach (fits of two repetitions): the verdict counts, the
    largest errors of the ``ok`` fits, the median errors of the others, and the three shares
    the verdict is held to (``bounds``, default :data:`BOUNDS_DEG`): ``ok`` fits beyond the
    bounds (count), fits beyond the bounds that are not ``ok``, fits within them that are
    ``ok``."""
    b = bounds or BOUNDS_DEG
    out = []
    for key, sel in _groups([r for r in rows if int(r.get("repetitions_fitted", 2)) == 2],
                            ("generator", "level", "approach")).items():
        v = np.array([str(r["verdict"]) for r in sel])
        fe, aa = _col(sel, "fe_err_deg"), _col(sel, "aa_err_deg")
        beyond = (fe > b["fe"]) | (aa > b["aa"])
        ok = v == "ok"

        def top(x: np.ndarray, m: np.ndarray, f: Any) -> float:
            return float(f(x[m])) if m.any() else float("nan")

        out.append(dict(zip(VERDICT_COLUMNS, (
            *key, int(ok.sum()), int((v == "warning").sum()), int((v == "unreliable").sum()),
            top(fe, ok, np.max), top(aa, ok, np.max), top(fe, ~ok, np.median),
            top(aa, ~ok, np.median), int((ok & beyond).sum()),
            _share(~ok[beyond]) if beyond.any() else float("nan"),
            _share(ok[~beyond]) if (~beyond).any() else float("nan")))))
    return out


def pooled_rows(rows: Sequence[dict], approach: str, versus: Sequence[str],
                levels: Sequence[str] = HELD_LEVELS, n_boot: int = 10000,
                seed: int = 0) -> list[dict]:
    """Per axis, ``approach``'s error minus each of ``versus``'s on the same hands (fits of two
    repetitions), pooled over every generator and the ``levels``: mean and 95 % bootstrap
    interval of the per-hand difference (``n_boot`` resamples of the hands); negative is
    closer to the truth. A hand is its generator, level, ``seed`` (0 when the rows have none)
    and ``hand``."""
    two = [r for r in rows if int(r.get("repetitions_fitted", 2)) == 2 and r["level"] in levels]
    by = {(r["generator"], r["level"], int(r.get("seed", 0)), int(r["hand"]), r["approach"]): r
          for r in two}
    hands = sorted({k[:4] for k in by})
    out = []
    for ax in ("fe", "aa"):
        for other in versus:
            pairs = [(by[h + (approach,)], by[h + (other,)]) for h in hands
                     if h + (approach,) in by and h + (other,) in by]
            if not pairs:
                continue
            a = np.array([_f(p, f"{ax}_err_deg") for p, _ in pairs])
            b = np.array([_f(q, f"{ax}_err_deg") for _, q in pairs])
            d = a - b
            lo, hi = mean_interval(d, n_boot, seed)
            out.append(dict(zip(POOLED_COLUMNS, (ax.upper(), approach, other, len(pairs),
                                                 float(d.mean()), f"[{lo:+.2f}, {hi:+.2f}]",
                                                 float(a.mean()), float(b.mean())))))
    return out


def _fmt(v: Any, missing: str) -> str:
    if isinstance(v, (float, np.floating)):
        return missing if np.isnan(v) else f"{v:.2f}"
    return str(v)


def table(rows: Sequence[dict], columns: Sequence[str], *, missing: str = "–") -> str:
    """``rows`` as a Markdown table of ``columns``: floats to two decimals, NaN as
    ``missing``."""
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_fmt(r[c], missing) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def trust_markdown(rows: Sequence[dict], *, default: str = DEFAULT_METHOD,
                   published: Sequence[str] = PAPER_METHODS) -> str:
    """The three tables (coverage, verdict against error, the pooled comparison of
    ``default`` against ``published``) as Markdown."""
    text = ("Calibrated 95 % cones: the share of fits whose cone holds the true axis (and, "
            "fitted on one repetition, the other repetition's own axis), and the median "
            "half-angle against the median true error (sharp: ≤ 3 × error + 2°).\n\n"
            + table(coverage_rows(rows), COVERAGE_COLUMNS))
    text += ("\nVerdict against error (fits of two repetitions; bounds FE 10°, AA 20°).\n\n"
             + table(verdict_rows(rows), VERDICT_COLUMNS))
    pooled = pooled_rows(rows, default, [p for p in published if p != default])
    if pooled:
        text += ("\nPooled paired comparison over the generators and the levels "
                 f"{', '.join(HELD_LEVELS)}: per hand, {default}'s axis error minus the "
                 "other's, degrees (negative: closer to the truth).\n\n"
                 + table(pooled, POOLED_COLUMNS))
    return text
