"""Models other tools load: OpenSim (``.osim``), MuJoCo (MJCF) and URDF exports of a fitted CMC
joint, and OpenSim motion files (``.mot``) of its angles (docs/export.md).

Every format holds the same chain (:mod:`cmcfit.export.chain`): the fitted model exactly, in
metres, with the coordinates ``cmc_flexion`` (θ1), ``cmc_pronation`` (θ2) and ``cmc_abduction``
(θ3) equal to the angles ``cmcfit angles`` reports, and a left hand exported as a left hand.
Writing needs no simulator; the loaders are only needed to read the files. The chain's frames
are named by direction (``A_handTCS_handFCS`` = ``Ah``, ``A_thumbFCS_thumbTCS`` = ``At``; see
:mod:`cmcfit.export.chain`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from cmcfit.errors import InputError, UnreliableError
from cmcfit.export.chain import (
    BODIES,
    COORDINATES,
    HAND_MARKERS,
    THUMB_MARKERS,
    Chain,
    chain_from_dict,
    chain_from_file,
)
from cmcfit.export.mjcf import mjcf_text, write_mjcf
from cmcfit.export.mot import mot_text, write_mot
from cmcfit.export.osim import osim_text, write_osim
from cmcfit.export.urdf import urdf_text, write_urdf
from cmcfit.io import atomic_write_bytes
from cmcfit.names import EXPORT_SUFFIXES

__all__ = [
    "BODIES",
    "COORDINATES",
    "FORMATS",
    "HAND_MARKERS",
    "THUMB_MARKERS",
    "Chain",
    "chain_from_dict",
    "chain_from_file",
    "export_model",
    "export_verdict_lines",
    "mjcf_text",
    "mot_text",
    "osim_text",
    "urdf_text",
    "verdict_comment",
    "write_mjcf",
    "write_mot",
    "write_osim",
    "write_urdf",
]

#: Model formats: name → (file suffix used by ``--format all``, text of a chain).
FORMATS: dict[str, tuple[str, Callable[[Chain], str]]] = {
    name: (EXPORT_SUFFIXES[name], text)
    for name, text in (("osim", osim_text), ("mjcf", mjcf_text), ("urdf", urdf_text))
}


def _quality(model: str | os.PathLike) -> dict | None:
    from cmcfit.io.results import read_json

    try:
        q = read_json(model).get("quality")
    except (InputError, AttributeError):
        return None
    return q if isinstance(q, dict) else None


def verdict_comment(quality: dict | None) -> str:
    """The verdict and reasons of a model file's ``quality`` as an XML comment (every export
    format is XML), one line per reason; ``--`` is written ``- -`` (XML comments cannot hold
    it)."""
    if not quality:
        lines = ["cmcfit verdict: none (a model file written before verdicts existed)"]
    else:
        lines = [f"cmcfit verdict: {quality.get('verdict')}"]
        for r in quality.get("reasons", []):
            lines.append(f"  {str(r.get('severity', '')).upper()} {r.get('code')}: "
                         f"{r.get('message')}")
            if r.get("advice"):
                lines.append(f"    advice: {r['advice']}")
    text = "\n".join(lines)
    while "--" in text:
        text = text.replace("--", "- -")
    return f"<!--\n{text}\n-->\n"


def _with_comment(text: str, comment: str) -> str:
    """``text`` (an XML document) with ``comment`` before its root element (after the XML
    declaration and the comments that open the file)."""
    end = text.index("?>") + 2 if text.startswith("<?xml") else 0
    while text[end:].lstrip().startswith("<!--"):
        end = text.index("-->", end) + 3
    head, rest = text[:end], text[end:].lstrip("\n")
    return head + ("\n" if head else "") + comment + rest


def export_verdict_lines(model: str | os.PathLike) -> list[str]:
    """What ``cmcfit export`` prints once it has written: the model's verdict when it is not
    ``ok`` (with its reason codes)."""
    q = _quality(model)
    if not q or q.get("verdict") == "ok":
        return []
    codes = ", ".join(dict.fromkeys(str(r.get("code")) for r in q.get("reasons", [])))
    return [(f"cmcfit: the model's verdict is {str(q.get('verdict')).upper()} ({codes}); the "
             "exported files record it")]


def export_model(model: str | os.PathLike, fmt: str, output: str | os.PathLike, *,
                 allow_unreliable: bool = False) -> list[Path]:
    """Export a model file to one format, or to all of them.

    Parameters
    ----------
    model : path
        Model file (JSON, schema ``cmcfit.model/1``, written by ``cmcfit fit``).
    fmt : {"osim", "mjcf", "urdf", "all"}
    output : path
        The file to write; for ``all``, a folder (created if missing) that gets
        ``STEM.osim``, ``STEM.mjcf.xml`` and ``STEM.urdf``, STEM the model file's stem.

    allow_unreliable : bool
        Export a model whose verdict is ``unreliable`` (refused otherwise).

    Every file written records the model's verdict, reasons and advice in an XML comment
    (:func:`verdict_comment`).

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    InputError
        If the model file cannot be read or lacks what an export needs, or ``output`` cannot be
        written. Nothing is left behind then.
    UnreliableError
        If the model's verdict is ``unreliable`` and ``allow_unreliable`` is not given; nothing
        is written.
    """
    if fmt != "all" and fmt not in FORMATS:
        raise ValueError(f"Expected `fmt` in {sorted(FORMATS)} or 'all', got {fmt!r}")
    chain = chain_from_file(model)
    quality = _quality(model)
    if quality and quality.get("verdict") == "unreliable" and not allow_unreliable:
        codes = ", ".join(dict.fromkeys(str(r.get("code")) for r in quality.get("reasons", [])))
        raise UnreliableError(model, f"the model's verdict is unreliable ({codes}): nothing "
                                     "exported (--allow-unreliable exports it anyway, with the "
                                     "verdict recorded in every file)")
    comment = verdict_comment(quality)
    out = Path(output)
    if fmt == "all":
        if out.exists() and not out.is_dir():
            raise InputError(out, "is a file: --format all writes into a folder")
        if not out.exists() and out.name.lower().endswith(
                (*EXPORT_SUFFIXES.values(), ".xml", ".json")):
            raise InputError(out, "looks like a file name: --format all writes three files "
                                  "into a folder (give a folder, or --format osim|mjcf|urdf)")
        stem = Path(model).stem
        todo = [(out / f"{stem}{suffix}", _with_comment(text(chain), comment))
                for suffix, text in FORMATS.values()]
        made = not out.exists()
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(out, f"cannot create folder ({exc.strerror or exc})") from None
    else:
        if out.is_dir():
            raise InputError(out, "is a folder: give a file name (or use --format all)")
        todo = [(out, _with_comment(FORMATS[fmt][1](chain), comment))]
        made = False
    written: list[Path] = []
    new: list[Path] = []
    try:
        for path, text in todo:
            if not path.exists():
                new.append(path)
            atomic_write_bytes(path, text.encode("utf-8"))
            written.append(path)
    except BaseException:
        for path in new:
            path.unlink(missing_ok=True)
        if made:
            out.rmdir()
        raise
    return written
