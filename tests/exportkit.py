"""Shared by the export tests: the phantom's two hands fitted, saved, and their angles at 50
samples; the reference marker positions by cmcfit's own forward kinematics."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

import cmcfit
from cmcfit.api import angles, load_model, save_model
from cmcfit.frames import points_in_frame, tcs_from_markers
from cmcfit.io import read_trial, resolve_map
from cmcfit.model import JointModel

#: The mirror as seen in a segment's TCS (docs/export.md): z negated.
F = np.array([1.0, 1.0, -1.0])


@dataclass(frozen=True)
class FittedHand:
    side: str
    model_path: Path
    model: JointModel
    trial: Path
    protocol: Path
    theta: np.ndarray  # (50, 3) radians, as `cmcfit angles` reports them
    index: np.ndarray  # (50,) trial samples they are of

    def thumb_markers_mm(self, theta: np.ndarray | None = None) -> np.ndarray:
        """T1..T3 by the model's forward kinematics, un-mirrored for a left hand, (n, 3, 3) mm."""
        pos = self.model.thumb_markers_in_hand(self.theta if theta is None else theta)
        return pos * F if self.model.mirrored else pos

    def hand_markers_mm(self) -> np.ndarray:
        H = self.model.hand_markers_mm
        assert H is not None
        return H * F if self.model.mirrored else H

    def measured_mm(self) -> np.ndarray:
        """The six markers as recorded (never mirrored), in the hand TCS, at the 50 samples."""
        m = resolve_map(self.protocol).apply(read_trial(self.trial))[self.index]
        R, o, _ = tcs_from_markers(m[:, 0], m[:, 1], m[:, 2])
        return points_in_frame(R, o, m)


def fit_hands(phantom_dir: tuple[Path, dict], tmp: Path) -> dict[str, FittedHand]:
    """Fit both phantom hands and take the angles of each one's first trial at 50 samples."""
    out, truth = phantom_dir
    hands = {}
    for h in truth["hands"]:
        side = h["side"]
        protocol = out / f"protocol_{side}.toml"
        result = cmcfit.fit_hand([out / t for t in h["trials"]], marker_map=protocol)
        path = tmp / f"S01_{side}.json"
        save_model(result, path)
        model = load_model(path)
        trial = out / h["trials"][0]
        ja = angles(model, trial, marker_map=protocol)
        usable = np.flatnonzero(np.isfinite(ja.theta[:, 0]))
        index = usable[np.linspace(0, usable.size - 1, 50).round().astype(int)]
        hands[side] = FittedHand(side=side, model_path=path, model=model, trial=trial,
                                 protocol=protocol, theta=ja.theta[index], index=index)
    return hands
