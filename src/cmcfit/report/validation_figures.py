"""The figure of ``cmcfit validate`` (matplotlib, Agg backend, imported only when drawn).

``validation_axes.png`` and ``.svg``: per error (FE axis, AA axis, d, skew, RoM FE, RoM AA, RoM PS), one
panel; in each, every approach at every artifact level, one point per hand, with the mean.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cmcfit.io import atomic_write_bytes
from cmcfit.report.data import METHOD_COLORS

__all__ = ["axis_error_figure"]

_PANELS = (("fe_axis_err_deg", "FE axis error (deg)"), ("aa_axis_err_deg", "AA axis error (deg)"),
           ("d_err_mm", "d error (mm)"), ("skew_err_deg", "skew error (deg)"),
           ("rom_fe_err_deg", "RoM FE error (deg)"), ("rom_aa_err_deg", "RoM AA error (deg)"),
           ("rom_ps_err_deg", "RoM PS error (deg)"))


def axis_error_figure(rows: Sequence[dict], path: str | Path) -> list[Path]:
    """Draw the validation errors (rows of :func:`cmcfit.validation.hand_errors`) to ``path``
    (PNG) and the same name with ``.svg``; returns both paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    levels = list(dict.fromkeys(r["level"] for r in rows))
    methods = list(dict.fromkeys(r["approach"] for r in rows))
    fig, axes = plt.subplots(len(_PANELS), 1, figsize=(8, 2.2 * len(_PANELS)), sharex=True)
    width = 0.8 / max(len(methods), 1)
    for ax, (key, label) in zip(axes, _PANELS):
        for j, m in enumerate(methods):
            for i, lv in enumerate(levels):
                v = np.array([r[key] for r in rows if r["level"] == lv and r["approach"] == m])
                x = i + (j - (len(methods) - 1) / 2) * width
                jitter = np.linspace(-0.3, 0.3, v.size) * width if v.size > 1 else np.zeros(1)
                ax.plot(x + jitter, v, "o", ms=3, alpha=0.6,
                        color=METHOD_COLORS.get(m, "k"), label=m if i == 0 else None)
                ax.plot([x - width / 2, x + width / 2], [v.mean()] * 2, "-",
                        color=METHOD_COLORS.get(m, "k"), lw=2)
        if not key.endswith("axis_err_deg"):
            ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set_ylabel(label, fontsize=8)
    axes[0].legend(fontsize=7, ncol=len(methods), loc="upper left")
    axes[-1].set_xticks(range(len(levels)), levels)
    axes[-1].set_xlabel("artifact level")
    fig.tight_layout()
    out = Path(path)
    written = []
    for target, fmt in ((out, "png"), (out.with_suffix(".svg"), "svg")):
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=110)
        atomic_write_bytes(target, buf.getvalue())
        written.append(target)
    plt.close(fig)
    return written
