"""The partial dependence plots of ``cmcfit sensitivity`` (matplotlib, Agg backend, imported
only when drawn).

``report/sensitivity_pdp.png``: one row per output (FE and AA axis angle from the nominal fit,
d, skew, the three RoMs), one column per weight (σ2, µd, σd). Each panel is the partial
dependence of the output on that weight: the draws binned by the weight (ten bins of as many draws each),
and in each bin the mean over the hands and over the other weights' draws (a Latin hypercube
draws the weights independently, so this is the average over the others), with the 10th–90th
percentile band of the hands' values.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cmcfit.io import atomic_write_bytes

__all__ = ["partial_dependence_figure"]

_OUTPUTS = (("fe_from_nominal_deg", "FE axis from nominal (deg)"),
            ("aa_from_nominal_deg", "AA axis from nominal (deg)"), ("d_mm", "d (mm)"),
            ("skew_deg", "skew (deg)"), ("rom_fe_deg", "RoM FE (deg)"),
            ("rom_aa_deg", "RoM AA (deg)"), ("rom_ps_deg", "RoM PS (deg)"))
_WEIGHTS = (("sigma_ps_deg", "sigma_2 (deg)"), ("mu_d_mm", "mu_d (mm)"),
            ("sigma_d_mm", "sigma_d (mm)"))
_BINS = 10


def binned_dependence(x: np.ndarray, y: np.ndarray, bins: int = _BINS) -> np.ndarray:
    """Equal-count bins of the distinct values of ``x`` (the draws; the hands of one draw share
    its value and so its bin): rows (bin centre, mean, 10th, 90th percentile of ``y``).

    Returns
    -------
    ndarray, shape (n_bins, 4)
    """
    values = np.unique(x)
    out = []
    for part in np.array_split(values, min(bins, max(values.size, 1))):
        if part.size == 0:
            continue
        sel = (x >= part[0]) & (x <= part[-1])
        out.append([part.mean(), y[sel].mean(), *np.quantile(y[sel], [0.1, 0.9])])
    return np.array(out)


def partial_dependence_figure(rows: Sequence[dict], path: str | Path) -> Path:
    """Draw the partial dependence of each output on each weight (rows of
    ``sensitivity.csv``) to ``path`` (PNG, folder created); returns ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(_OUTPUTS), len(_WEIGHTS), figsize=(9, 1.9 * len(_OUTPUTS)),
                             sharex="col", squeeze=False)
    for i, (okey, olabel) in enumerate(_OUTPUTS):
        y = np.array([r[okey] for r in rows], dtype=float)
        for j, (wkey, wlabel) in enumerate(_WEIGHTS):
            ax = axes[i][j]
            x = np.array([r[wkey] for r in rows], dtype=float)
            b = binned_dependence(x, y)
            ax.fill_between(b[:, 0], b[:, 2], b[:, 3], color="C0", alpha=0.2, lw=0)
            ax.plot(b[:, 0], b[:, 1], "-o", color="C0", ms=3)
            if i == len(_OUTPUTS) - 1:
                ax.set_xlabel(wlabel, fontsize=8)
            if j == 0:
                ax.set_ylabel(olabel, fontsize=8)
            ax.tick_params(labelsize=7)
    fig.suptitle("Partial dependence on the weights (mean over hands and draws, "
                 "10-90 % band)", fontsize=9)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(out, buf.getvalue())
    return out
