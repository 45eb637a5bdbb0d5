"""Reference axis directions: the constant in vitro axes, the search hemispheres, the signs.

A reference gives one direction per axis: the FE axis in the hand TCS and the AA axis in the thumb
TCS of the standard marker protocol (docs/method.md §1, Fig. 1 of Chang & Pollard 2008). The search
draws its restarts from the hemisphere around each, and the reported axes are signed into the same
hemispheres, so that positive θ1 is flexion and positive θ3 abduction for every hand (docs/conventions.md).

``COONEY`` is the constant-axis preset derived from Cooney et al. (1981): trapezium reference axes
at 48° flexion, 38° abduction and 80° pronation relative to the 3rd metacarpal, converted to the
moving-axis model and to the TCS of the standard protocol (the derivation and its assumptions are
in docs/constant-axes.md). It is the default reference (``DEFAULT``) and the axes of the
``constant`` method.

``PROTOCOL`` is the nominal anatomy of :mod:`cmcfit.simulate` seen through the standard protocol's
technical frames (hand TCS: x distal along the 3rd metacarpal, y radial, z dorsal for a right hand;
thumb TCS: x distal along the 1st metacarpal from T1 to T2, z = x × (T3 − T1)); it lies within
about 10° of ``COONEY``:

* FE axis: palmar and a little proximal-ulnar, so that a positive rotation carries the thumb
  metacarpal across the palm toward the little finger (flexion);
* AA axis: across the metacarpal, so that a positive rotation carries it away from the palm
  (palmar abduction).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["COONEY", "DEFAULT", "PROTOCOL", "AxisReference", "cooney_axes", "reference_from"]


def _unit(v: np.ndarray | list[float] | tuple[float, ...]) -> np.ndarray:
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

    @classmethod
    def from_dict(cls, data: dict) -> AxisReference:
        """Inverse of :meth:`to_dict`; the written directions are kept bit for bit."""
        fe = np.asarray(data["fe_axis"], dtype=float)
        aa = np.asarray(data["aa_axis"], dtype=float)
        ref = cls(fe_hand=fe, aa_thumb=aa, name=str(data["name"]))
        object.__setattr__(ref, "fe_hand", fe)  # already unit: no second normalisation
        object.__setattr__(ref, "aa_thumb", aa)
        return ref


#: Default reference of the standard protocol (see the module docstring).
#: The numbers are the axes of :func:`cmcfit.simulate.nominal_hand` (skew 87°), rounded.
PROTOCOL = AxisReference(
    fe_hand=np.array([-0.445, -0.445, -0.777]),
    aa_thumb=np.array([0.0, -0.9986, 0.0523]),
    name="protocol",
)


def cooney_axes(
    flexion_deg: float = 48.0, abduction_deg: float = 38.0, pronation_deg: float = 80.0
) -> tuple[np.ndarray, np.ndarray]:
    """Constant FE and AA axes from trapezium angles relative to the 3rd metacarpal.

    The trapezium frame is the 3rd-metacarpal frame (hand TCS: x distal, y radial, z dorsal)
    turned by ``R = Rz(abduction) · Ry(flexion) · Rx(pronation)`` — flexion carries the long axis
    palmarly, abduction radially, pronation turns the bone about its own long axis. The FE axis is
    the trapezium's −y axis (a positive rotation carries the metacarpal toward the ulnar side); the
    AA axis, fixed in the metacarpal, is the trapezium's −z axis at the neutral pose, which is
    (0, −1, 0) in the thumb TCS of the standard protocol (T1, T2 radial, T3 ulnar on the dorsal
    surface). See docs/constant-axes.md.

    Returns
    -------
    fe_hand : ndarray, shape (3,)
        FE axis in the hand TCS.
    aa_thumb : ndarray, shape (3,)
        AA axis in the thumb TCS.
    """
    from scipy.spatial.transform import Rotation

    R = Rotation.from_euler("ZYX", [abduction_deg, flexion_deg, pronation_deg],
                            degrees=True).as_matrix()
    return -R[:, 1], np.array([0.0, -1.0, 0.0])


#: Constant in vitro axes after Cooney et al. (1981), the default reference.
#: The numbers are ``cooney_axes()`` at its defaults, written out so that importing the presets
#: does not import scipy (tests/test_joint.py holds the two equal, bit for bit).
COONEY = AxisReference(np.array([-0.46980094799245015, -0.5874114284592254, -0.6589650089199633]),
                       np.array([0.0, -1.0, 0.0]), name="cooney1981")

#: The reference used when none is given.
DEFAULT = COONEY


def reference_from(
    fe: np.ndarray | list[float] | None = None, aa: np.ndarray | list[float] | None = None
) -> AxisReference:
    """The default reference with either direction replaced by a user's."""
    if fe is None and aa is None:
        return DEFAULT
    return AxisReference(
        fe_hand=DEFAULT.fe_hand if fe is None else np.asarray(fe, dtype=float),
        aa_thumb=DEFAULT.aa_thumb if aa is None else np.asarray(aa, dtype=float),
        name="custom",
    )
