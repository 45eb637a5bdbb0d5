"""The reproducibility contract: which results are the same where (docs/reproducibility.md).

Two promises, held by the tests:

- **Same machine, same cmcfit version, same seed** (any number of workers, a process pool or a
  Dask cluster): byte-identical output files.
- **Another machine or CPU** (another vector width, FMA contraction or summation order of the
  compiled kernels; ``NUMBA_CPU_NAME=generic`` shows it on any machine): every reported number
  within :class:`Tolerances`, the same verdict and reason codes, and the study tables equal to
  their printed precision (a cell may differ by one unit of its last printed digit, where the
  value lies at a rounding boundary).

The tolerances follow from the search's convergence: Nelder–Mead stops when its simplex is within
``tol_x`` = 1e-4 rad of its best vertex in every tilt coordinate (``fminsearch``'s TolX), so two
runs whose paths part near convergence — where costs differ only in their last bits — end at
most one final simplex apart: √2 · 1e-4 rad = 0.0081° per axis, stated as 0.01°. The other
numbers are functions of the axes: a range, the skew and the angles move by at most about the
axis angle (0.01°), and d, the locations and the rms by that angle times their lever (measured:
docs/reproducibility.md). The minimised objective is stationary at the answer, so it moves by a
second-order amount; costs are compared relative to the total they belong to, and the anatomy
cost of a fit that minimised another criterion, evaluated away from its stationary point, moves
to first order (``Tolerances.evaluated_cost_rel``).

What is not compared across machines: the route of the search — the number of evaluations,
each restart's start and end point, how many restarts agreed, the other basins it polished — and
wall times and file paths. The answer, its diagnostics and the verdict are.

Examples
--------
>>> a = {"fe_axis": [1.0, 0.0, 0.0], "d_mm": 4.0, "cost": {"total": 1.0, "d": 0.1}}
>>> b = {"fe_axis": [1.0, 1e-6, 0.0], "d_mm": 4.001, "cost": {"total": 1.0 + 1e-9, "d": 0.1}}
>>> compare_models(a, b)
[]
>>> [str(x) for x in compare_models(a, {**b, "d_mm": 4.1})]
['/d_mm: length 0.1 mm > 0.01']
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

__all__ = [
    "ADDED_KEYS",
    "PATH_KEYS",
    "Breach",
    "Tolerances",
    "compare_models",
    "compare_tables",
    "largest_differences",
]


@dataclass(frozen=True)
class Tolerances:
    """How far a reported number may move between machines (docs/reproducibility.md).

    Parameters
    ----------
    axis_deg : float
        Angle between two reports of an axis (or of a frame's rotation), degrees.
    angle_deg : float
        Any other angle: ranges of motion, the skew, angle ranges, θ2 extremes, degrees.
    length_mm : float
        d, locations and marker positions, mm.
    rms_mm : float
        Marker reconstruction rms, mm.
    cost_rel : float
        A cost, relative to the total of the cost it belongs to (the minimised objective, a cost
        and its terms, a cross-validation cost).
    evaluated_cost_rel : float
        The anatomy cost and its terms of a fit that minimised another criterion (``recon3``,
        ``recon2``, ``hybrid``'s AA stage), relative to their total: evaluated away from their
        stationary point, they move to first order with the axes (docs/reproducibility.md).
    cone_deg : float
        A calibrated cone's half-angle and its terms, degrees (model file key ``cone``). Its
        ``two_dof`` term is a factor (at most 3) times the angle between the fit's axis and the
        2-DOF reconstruction polished from it to the warm tolerance (one final simplex,
        0.0081°, apart between machines, beside the axis's own 0.01°): 3 × 0.02° = 0.06°,
        stated as 0.1°.
    other_rel : float
        Any other float (a count-like ratio, a reason's number), relative; with an absolute floor
        of ``other_abs``.
    other_abs : float
    """

    axis_deg: float = 0.01
    angle_deg: float = 0.01
    length_mm: float = 0.01
    rms_mm: float = 0.001
    cost_rel: float = 1e-6
    evaluated_cost_rel: float = 1e-5
    cone_deg: float = 0.1
    other_rel: float = 1e-6
    other_abs: float = 1e-3


#: Keys whose values are the route the search took or the process it ran in, not its answer:
#: not compared across machines (they are equal on one machine).
PATH_KEYS = frozenset({"evaluations", "restarts", "restarts_agreeing", "basins_within_1pct",
                       "optima", "elapsed_s", "search_time_s", "literal_time_s", "wall_s", "pid",
                       "source", "fingerprint", "n_coarse"})
#: Keys a newer model file may hold that an older reference lacks (the model's marker map, the
#: verdict's next step, the repetition a reason is about, the calibrated cone): not compared
#: when the reference has none; compared as any other key when it has them.
ADDED_KEYS = frozenset({"marker_map", "next_step", "repetition", "cone"})
#: Methods whose ``cost`` block (the anatomy cost at the answer) is not what they minimised.
_EVALUATED = frozenset({"recon3", "recon2", "hybrid"})
#: Keys of costs: compared relative to their total.
_COST_KEYS = frozenset({"cost", "search_cost", "objective", "cross_validation", "below_by"})
#: Keys of free text whose numbers are printed values (compared to their printed precision).
_TEXT_KEYS = frozenset({"message", "advice", "why", "reason", "reasons"})


@dataclass(frozen=True)
class Breach:
    """A number outside the contract: where, of what kind, how far, and the limit."""

    path: str
    kind: str
    difference: float
    limit: float
    unit: str = ""

    def __str__(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        return f"{self.path}: {self.kind} {self.difference:.3g}{unit} > {self.limit:.3g}"


def _direction_angle_deg(a, b) -> float:
    """Angle between two signed directions (a reported axis keeps its sign), degrees; 0 between
    two zero vectors, 180 between a zero and a non-zero one."""
    u, v = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    nu, nv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
    if nu == 0 or nv == 0:
        return 0.0 if nu == nv else 180.0
    c = float(u @ v) / (nu * nv)
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


def _rotation_angle_deg(a, b) -> float:
    R = np.asarray(a, dtype=float)[:3, :3].T @ np.asarray(b, dtype=float)[:3, :3]
    return math.degrees(math.acos(min(1.0, max(-1.0, (float(np.trace(R)) - 1.0) / 2.0))))


_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def _printed_equal(a: str, b: str) -> bool:
    """Text equal but for printed numbers, each within one unit of its last printed digit."""
    if _NUMBER.sub("#", a) != _NUMBER.sub("#", b):
        return False
    for x, y in zip(_NUMBER.findall(a), _NUMBER.findall(b)):
        if x == y:
            continue
        if not _within_last_digit(x, y):
            return False
    return True


def _within_last_digit(x: str, y: str) -> bool:
    """Two printed numbers equal, or one unit of the last digit apart (the same precision)."""
    def decimals(s: str) -> int:
        mant = re.split(r"[eE]", s)[0]
        return len(mant.split(".")[1]) if "." in mant else 0

    if decimals(x) != decimals(y) or ("e" in x.lower()) != ("e" in y.lower()):
        return False
    if "e" in x.lower():
        ex, ey = int(re.split(r"[eE]", x)[1]), int(re.split(r"[eE]", y)[1])
        unit = 10.0 ** (min(ex, ey) - decimals(x))
    else:
        unit = 10.0 ** (-decimals(x))
    return abs(float(x) - float(y)) <= unit * (1 + 1e-9)


class _Walk:
    def __init__(self, tol: Tolerances) -> None:
        self.tol = tol
        self.found: list[tuple[str, str, float, float, str]] = []  # path, kind, diff, limit, unit
        self.evaluated = False  # the models' cost blocks are not what their search minimised
        self.in_cost_block = False

    def add(self, path: str, kind: str, diff: float, limit: float, unit: str = "") -> None:
        self.found.append((path, kind, diff, limit, unit))

    def mismatch(self, path: str, what: str) -> None:
        self.found.append((path, what, math.inf, 0.0, ""))

    def walk(self, new, old, path: str, key: str, parent: str, scale: float | None) -> None:
        if key in PATH_KEYS:
            return
        if isinstance(old, dict) and isinstance(new, dict):
            if [k for k in new if k in old or k not in ADDED_KEYS] != list(old):
                self.mismatch(path, f"keys {sorted((set(new) - ADDED_KEYS) ^ set(old))}")
            for k in old:
                if k in new:
                    s = _scale_of(old, k) if k in _COST_KEYS else scale
                    block = k == "cost" and isinstance(old[k], dict) and not self.in_cost_block
                    self.in_cost_block |= block
                    self.walk(new[k], old[k], f"{path}/{k}", k, key, s)
                    self.in_cost_block &= not block
            return
        if isinstance(old, list) and isinstance(new, list):
            if len(new) != len(old):
                self.mismatch(path, f"length {len(new)} against {len(old)}")
                return
            if key in ("A_h", "A_t") and len(old) == 4:
                self.add(path + " (rotation)", "axis", _rotation_angle_deg(new, old),
                         self.tol.axis_deg, "°")
                for i in range(3):
                    self.add(f"{path}[{i}][3]", "length", abs(new[i][3] - old[i][3]),
                             self.tol.length_mm, "mm")
                return
            if _is_axis(key) and len(old) == 3 and all(_is_num(v) for v in old):
                self.add(path, "axis", _direction_angle_deg(new, old), self.tol.axis_deg, "°")
                return
            for i, (a, b) in enumerate(zip(new, old)):
                self.walk(a, b, f"{path}[{i}]", key, parent, scale)
            return
        exact = isinstance(old, (bool, int, str)) and isinstance(new, (bool, int, str))
        if not exact and _is_num(old) and _is_num(new):
            self.number(float(new), float(old), path, key, parent, scale)
        elif isinstance(old, str) and isinstance(new, str) and (key in _TEXT_KEYS
                                                                or parent in _TEXT_KEYS):
            if not _printed_equal(new, old):
                self.mismatch(path, f"text {new!r} against {old!r}")
        elif new != old:
            self.mismatch(path, f"{new!r} against {old!r}")

    def number(self, new: float, old: float, path: str, key: str, parent: str,
               scale: float | None) -> None:
        if math.isnan(new) and math.isnan(old) or new == old:
            diff = 0.0
        else:
            diff = abs(new - old)
        t = self.tol
        if key.startswith("rms") or parent.startswith("rms"):
            self.add(path, "rms", diff, t.rms_mm, "mm")
        elif path.startswith("/cone/"):
            self.add(path, "angle", diff, t.cone_deg, "°")
        elif scale is not None:
            limit = t.evaluated_cost_rel if self.evaluated and self.in_cost_block else t.cost_rel
            self.add(path, "cost", diff / scale if scale > 0 else diff, limit, "relative")
        elif key.endswith("_deg") or parent.endswith("_deg"):
            self.add(path, "angle", diff, t.angle_deg, "°")
        elif key.endswith("_mm") or parent.endswith("_mm"):
            self.add(path, "length", diff, t.length_mm, "mm")
        else:
            limit = max(t.other_rel * abs(old), t.other_abs)
            self.add(path, "other", diff, limit)


def _scale_of(obj: dict, key: str) -> float | None:
    """The magnitude the cost ``obj[key]`` (and every cost below it) is compared to: the total
    of a cost's terms, an objective's value, a cost number itself (or its sibling ``cost``, for
    a difference of costs), the largest entry of a matrix of costs."""
    v = obj[key]
    if isinstance(v, dict):
        for name in ("total", "value"):
            if _is_num(v.get(name)):
                return abs(float(v[name]))
        return None
    if _is_num(v):
        sibling = obj.get("cost")
        return max(abs(float(v)), abs(float(sibling)) if isinstance(sibling, (int, float)) else 0.0)
    if isinstance(v, list):
        return max((abs(float(x)) for x in _flatten(v) if _is_num(x)), default=0.0)
    return None


def _flatten(v) -> Iterator:
    for x in v:
        if isinstance(x, list):
            yield from _flatten(x)
        else:
            yield x


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_axis(key: str) -> bool:
    return key.endswith(("axis", "_axis_hand", "_axis_thumb")) or key in ("zh", "zt")


def _walk(new: dict, old: dict, tol: Tolerances | None) -> _Walk:
    w = _Walk(tol or Tolerances())
    w.evaluated = old.get("method") in _EVALUATED
    w.walk(new, old, "", "", "", None)
    return w


def compare_models(new: dict, old: dict, tol: Tolerances | None = None) -> list[Breach]:
    """Where two model files (as dicts: ``json.load`` of a ``cmcfit.model/1`` file, or
    ``FitResult.to_dict()``) break the cross-machine contract.

    Parameters
    ----------
    new, old : dict
        The two results; ``old`` is the reference (costs are scaled by its totals).
    tol : Tolerances, optional

    Returns
    -------
    list of Breach
        Empty when every number is within its tolerance and everything else (keys, verdicts,
        reason codes, counts, text but for printed numbers) is equal.
    """
    w = _walk(new, old, tol)
    return [Breach(p, k, d, lim, u) for p, k, d, lim, u in w.found if not d <= lim]


def largest_differences(new: dict, old: dict, tol: Tolerances | None = None) -> dict:
    """The largest difference of each kind (axis, angle, length, rms, cost, other) between two
    model dicts, with where it is and its limit: ``{kind: (difference, limit, path)}``; a
    mismatch of something that is not a number is kind ``mismatch`` with an infinite
    difference."""
    out: dict[str, tuple[float, float, str]] = {}
    for p, k, d, lim, _u in _walk(new, old, tol).found:
        kind = k if lim > 0 or math.isfinite(d) else "mismatch"
        if kind not in out or d / (lim or 1.0) > out[kind][0] / (out[kind][1] or 1.0):
            out[kind] = (d, lim, p)
    return out


def compare_tables(new: str, old: str, *, name: str = "table",
                   tol: Tolerances | None = None) -> list[str]:
    """Where two tables (CSV with a header row, or Markdown with ``|`` cells) differ beyond the
    contract.

    A number printed to a chosen precision (fewer than 10 significant digits: the Markdown
    tables, rounded columns) may differ by one unit of its last printed digit, where the value
    lies on a rounding boundary. A number written in full (``hands.csv``, the CSV tables) is
    compared by its column's kind, as :func:`compare_models` compares a model's numbers: axis
    components (``fe_x``, ``mean_y``, ...) to the axis tolerance in radians, ``*_deg`` columns as
    angles, ``rms*`` as rms, ``*_mm`` as lengths, ``cost*`` relative to the row's
    ``cost_total`` (evaluated costs of ``recon3``, ``recon2``, ``hybrid`` rows to first order),
    anything else relative. Every other cell must be equal.

    Returns
    -------
    list of str
        One line per differing cell (empty when the tables agree within the contract).
    """
    t = tol or Tolerances()
    a, b = _cells(new), _cells(old)
    if len(a) != len(b):
        return [f"{name}: {len(a)} rows against {len(b)}"]
    header = b[0] if b and not any("|" in line for line in old.splitlines()[:1]) else []
    out = []
    for i, (ra, rb) in enumerate(zip(a, b)):
        if len(ra) != len(rb):
            out.append(f"{name} row {i + 1}: {len(ra)} cells against {len(rb)}")
            continue
        row = dict(zip(header, rb)) if i > 0 else {}
        for j, (x, y) in enumerate(zip(ra, rb)):
            if x == y:
                continue
            column = header[j] if i > 0 and j < len(header) else ""
            if _full_precision(x) and _full_precision(y):
                ok = _cell_within(float(x), float(y), column, row, t)
            else:
                ok = _printed_equal(x, y)
            if not ok:
                out.append(f"{name} row {i + 1} cell {j + 1}: {x!r} against {y!r}")
    return out


_FULL = re.compile(r"^[-+]?(\d+\.\d+|\d+)([eE][-+]?\d+)?$")
_AXIS_COMPONENT = re.compile(r"^(rep\d+_)?(fe|aa|mean)_[xyz]$")


def _full_precision(cell: str) -> bool:
    """A number written with every digit of its float (10 or more significant digits)."""
    if not _FULL.match(cell):
        return False
    digits = re.split(r"[eE]", cell)[0].lstrip("+-").replace(".", "").lstrip("0")
    return len(digits) >= 10


def _cell_within(x: float, y: float, column: str, row: dict, t: Tolerances) -> bool:
    d = abs(x - y)
    if _AXIS_COMPONENT.match(column):
        return d <= math.radians(t.axis_deg)
    if "rms" in column:
        return d <= t.rms_mm
    if column.startswith("cost") or column.endswith("cost_total"):
        total = row.get("cost_total", "")
        scale = max(abs(y), abs(float(total)) if _FULL.match(total or "") else 0.0)
        limit = t.evaluated_cost_rel if row.get("method") in _EVALUATED else t.cost_rel
        return d <= limit * scale
    if column.endswith("_deg"):
        return d <= t.angle_deg
    if column.endswith("_mm"):
        return d <= t.length_mm
    return d <= max(t.other_rel * abs(y), t.other_abs)


def _cells(text: str) -> list[list[str]]:
    lines = text.splitlines()
    if any(line.lstrip().startswith("|") for line in lines):
        return [[c.strip() for c in line.strip().strip("|").split("|")] if "|" in line
                else [line] for line in lines]
    return [row for row in csv.reader(io.StringIO(text))]
