"""Small helpers shared by the XML writers: numbers, rotations, element building."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["element", "num", "quat_wxyz", "to_text", "vec"]


def num(x: float) -> str:
    """A float as the shortest text that reads back to the same double."""
    v = float(x)
    if v == 0.0:
        return "0"
    return repr(v)


def vec(v: np.ndarray) -> str:
    """Space-separated numbers."""
    return " ".join(num(x) for x in np.ravel(v))


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (3, 3), w ≥ 0."""
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    q = np.array([w, x, y, z])
    return q if q[0] >= 0 else -q


def element(parent: ET.Element | None, tag: str, text: str | None = None,
            **attrib: str) -> ET.Element:
    """A new element (appended to ``parent`` if given) with optional text."""
    el = ET.Element(tag, attrib) if parent is None else ET.SubElement(parent, tag, attrib)
    if text is not None:
        el.text = text
    return el


def to_text(root: ET.Element, comment_lines: list[str]) -> str:
    """The document: XML declaration, the comment, the indented tree."""
    ET.indent(root, space="  ")
    body = ET.tostring(root, encoding="unicode")
    note = "\n".join("  " + line.replace("--", "- -") for line in comment_lines)
    return f'<?xml version="1.0" encoding="UTF-8"?>\n<!--\n{note}\n-->\n{body}\n'
