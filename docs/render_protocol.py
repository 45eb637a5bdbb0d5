"""Render docs/protocol.png: the marker placement the method needs, and a chain that fails.

Run: ``python docs/render_protocol.py`` (matplotlib).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

OUT = Path(__file__).resolve().parent / "protocol.png"


def bones(ax, title: str) -> None:
    # 2nd and 3rd metacarpals, thumb metacarpal and phalanges (dorsal view, right hand, schematic)
    for x0, y0, x1, y1 in ((0, 0, 0, 60), (12, -2, 16, 58)):
        ax.plot([x0, x1], [y0, y1], color="0.75", lw=10, solid_capstyle="round", zorder=1)
    ax.plot([-14, -38], [-4, 30], color="0.75", lw=11, solid_capstyle="round", zorder=1)
    ax.plot([-38, -50], [30, 55], color="0.85", lw=8, solid_capstyle="round", zorder=1)
    ax.plot([-50, -58], [55, 72], color="0.85", lw=7, solid_capstyle="round", zorder=1)
    ax.text(-46, 66, "proximal\nphalanx", fontsize=7, color="0.4")
    ax.text(-12, 10, "thumb\nmetacarpal", fontsize=7, color="0.4")
    ax.set_title(title, fontsize=8)
    ax.set_xlim(-72, 32)
    ax.set_ylim(-26, 80)
    ax.set_aspect("equal")
    ax.axis("off")


def mark(ax, pts: dict[str, tuple[float, float]], color: str) -> None:
    for name, (x, y) in pts.items():
        ax.scatter([x], [y], s=60, color=color, zorder=3, edgecolor="k")
        ax.annotate(name, (x, y), xytext=(4, 4), textcoords="offset points", fontsize=8)


def main() -> None:
    fig, axes = plt.subplots(1, 2, figsize=(8, 4.2))
    hand = {"H1": (16, -2), "H2": (14, 58), "H3": (0, 60)}
    bones(axes[0], "what the method needs: three markers on each metacarpal")
    mark(axes[0], hand, "tab:blue")
    mark(axes[0], {"T1": (-18, 2), "T2": (-41, 26), "T3": (-32, 34)}, "tab:orange")
    axes[0].text(-60, -18, "then: a circumduction (FE and AA together), twice", fontsize=8)
    bones(axes[1], "what fails: a chain across the MCP (CMC1-MP1-IP)")
    mark(axes[1], {"H1": (0, 0), "H2": (0, 58), "H3": (14, 58)}, "tab:blue")
    mark(axes[1], {"T1": (-14, -4), "T2": (-38, 30), "T3": (-50, 55)}, "tab:red")
    axes[1].text(-60, -18, "T1-T2-T3 near a line, T3 on another bone", fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT, dpi=110)


if __name__ == "__main__":
    main()
