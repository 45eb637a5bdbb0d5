"""The layout of a study output folder, in one place: every path and every table title.

``cmcfit study`` writes it (:mod:`cmcfit.study`), the report and the summaries read it
(:mod:`cmcfit.report.data`, :mod:`cmcfit.summary`)::

    study.json                 what the study was (manifest, methods, hands), verdicts
    failures.json              the hands that failed (only when some did)
    models/<subject>_<side>_<method>.json
    hands.csv                  one row per hand and approach (cmcfit.tables.HandRow)
    table2_axes.csv/.md, table3_rom.csv/.md, table4_repeatability.csv/.md, summary.csv/.md

This module imports the standard library only.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

__all__ = ["HANDS_TABLE", "TABLES", "StudyFolder"]

#: The stem of the one-row-per-hand table (CSV only).
HANDS_TABLE = "hands"

#: The study's tables (CSV and Markdown): stem → title, in the order the study writes them.
TABLES: dict[str, str] = {
    "table2_axes": "Table II: axis directions (spherical means, deviations of the hands)",
    "table3_rom": "Table III: range of motion, degrees",
    "table4_repeatability": "Table IV: repeatability between the two repetitions",
    "summary": "Summary per approach",
}


@dataclass(frozen=True)
class StudyFolder:
    """The paths of one study output folder.

    Parameters
    ----------
    root : path-like
        The folder (``cmcfit study -o``).

    Examples
    --------
    >>> f = StudyFolder("out")
    >>> f.model("S01", "right", "anatomy").as_posix(), f.table("table3_rom", ".md").as_posix()
    ('out/models/S01_right_anatomy.json', 'out/table3_rom.md')
    """

    root: Path

    def __init__(self, root: str | os.PathLike) -> None:
        object.__setattr__(self, "root", Path(root))

    @property
    def models(self) -> Path:
        """The folder of the model files."""
        return self.root / "models"

    def model_named(self, name: str) -> Path:
        """The model file of a task named ``<subject>_<side>_<method>``."""
        return self.models / f"{name}.json"

    def model(self, subject: str, side: str, method: str) -> Path:
        """The model file of one hand and approach."""
        return self.model_named(f"{subject}_{side}_{method}")

    @property
    def spec(self) -> Path:
        """``study.json``: what the study was, and the verdicts."""
        return self.root / "study.json"

    @property
    def failures(self) -> Path:
        """``failures.json``: task name → one-line error."""
        return self.root / "failures.json"

    def table(self, stem: str, suffix: str = "") -> Path:
        """A table: its stem (what :func:`cmcfit.io.tables.write_table` takes) or, with
        ``suffix`` (``.csv``, ``.md``), its file."""
        return self.root / f"{stem}{suffix}"

    @property
    def hands(self) -> Path:
        """``hands.csv``."""
        return self.table(HANDS_TABLE, ".csv")

    def files(self) -> list[Path]:
        """Every file of the folder but the models: ``study.json``, ``failures.json``,
        ``hands.csv`` and the tables' CSV and Markdown."""
        return [self.spec, self.failures, self.hands,
                *(self.table(t, s) for t in TABLES for s in (".csv", ".md"))]
