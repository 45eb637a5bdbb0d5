"""What a researcher looks at: the HTML report of a study or of one hand, and static figures.

* :func:`write_study_report` turns a study output folder (``cmcfit study``) into
  ``report.html`` (with ``plotly.min.js`` beside it, so the page works offline) and
  ``figures/*.png`` / ``*.svg``.
* :func:`write_hand_report` does the same for one fitted hand (``cmcfit fit --report``).

The page data are gathered by :mod:`cmcfit.report.data` (numbers only, no plotting); the page is
written by :mod:`cmcfit.report.html`; the figures by :mod:`cmcfit.report.figures`, the only module
that imports matplotlib, and only when a figure is drawn. Importing this package imports neither
matplotlib nor plotly.
"""

from __future__ import annotations

from cmcfit.report.html import ReportFiles, write_hand_report, write_study_report

__all__ = ["ReportFiles", "write_hand_report", "write_study_report"]
