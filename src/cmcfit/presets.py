"""Reference axis directions: the hemisphere centres of the search and the reporting signs.

A reference gives one direction per axis: the FE axis in the hand TCS and the AA axis in the thumb
TCS of the standard marker protocol (design.md §1, Fig. 1 of Chang & Pollard 2008). The search
draws its restarts from the hemisphere around each, and the reported axes are signed into the same
hemispheres, so that positive θ1 is flexion and positive θ3 abduction for every hand (design.md §2).

``PROTOCOL`` is the nominal anatomy of :mod:`cmcfit.simulate` seen through the standard protocol's
technical frames (hand TCS: x distal along the 3rd metacarpal, y radial, z dorsal for a right hand;
thumb TCS: x distal along the 1st metacarpal from T1 to T2, z = x × (T3 − T1)):

* FE axis: palmar and a little proximal-ulnar, so that a positive rotation carries the thumb
  metacarpal across the palm toward the little finger (flexion);
* AA axis: across the metacarpal, so that a positive rotation carries it away from the palm
  (palmar abduction).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["AxisReference", "PROTOCOL", "reference_from"]


def _unit(v: "np.ndarray | list[float] | tuple[float, ...]") -> np.ndarray:
    v = np.asarray(v, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or np.linalg.norm(v) == 0:
        raise ValueError(f"Expected a non-zero finite 3-vector, got {v!r}")
    return v / np.linalg.norm(v)


@dataclass(frozen=True)
class AxisReference:
    """Reference directions of the two axes.

    Parameters
    ----------
    fe_hand : ndarray, shape (3,)
        FE axis reference in the hand TCS (unit).
    aa_thumb : ndarray, shape (3,)
        AA axis reference in the thumb TCS (unit).
    name : str
        Where it comes from (reported in the model file).
    """

    fe_hand: np.ndarray
    aa_thumb: np.ndarray
    name: str = "custom"

    def __post_init__(self) -> None:
        object.__setattr__(self, "fe_hand", _unit(self.fe_hand))
        object.__setattr__(self, "aa_thumb", _unit(self.aa_thumb))

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "fe_axis": [float(x) for x in self.fe_hand],
            "aa_axis": [float(x) for x in self.aa_thumb],
        }


#: Default reference of the standard protocol (see the module docstring).
#: The numbers are the axes of :func:`cmcfit.simulate.nominal_hand` (skew 87°), rounded.
PROTOCOL = AxisReference(
    fe_hand=np.array([-0.445, -0.445, -0.777]),
    aa_thumb=np.array([0.0, -0.9986, 0.0523]),
    name="protocol",
)


def reference_from(
    fe: "np.ndarray | list[float] | None" = None, aa: "np.ndarray | list[float] | None" = None
) -> AxisReference:
    """The default reference with either direction replaced by a user's."""
    if fe is None and aa is None:
        return PROTOCOL
    return AxisReference(
        fe_hand=PROTOCOL.fe_hand if fe is None else np.asarray(fe, dtype=float),
        aa_thumb=PROTOCOL.aa_thumb if aa is None else np.asarray(aa, dtype=float),
        name="custom",
    )
