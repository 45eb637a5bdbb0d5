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

from cmcfit.errors import InputError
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
    "mjcf_text",
    "mot_text",
    "osim_text",
    "urdf_text",
    "write_mjcf",
    "write_mot",
    "write_osim",
    "write_urdf",
]

#: Model formats: name → (file suffix used by ``--format all``, text of a chain).
FORMATS: dict[str, tuple[str, Callable[[Chain], str]]] = {
    "osim": (".osim", osim_text),
    "mjcf": (".mjcf.xml", mjcf_text),
    "urdf": (".urdf", urdf_text),
}


def export_model(model: str | os.PathLike, fmt: str, output: str | os.PathLike) -> list[Path]:
    """Export a model file to one format, or to all of them.

    Parameters
    ----------
    model : path
        Model file (JSON, schema ``cmcfit.model/1``, written by ``cmcfit fit``).
    fmt : {"osim", "mjcf", "urdf", "all"}
    output : path
        The file to write; for ``all``, a folder (created if missing) that gets
        ``STEM.osim``, ``STEM.mjcf.xml`` and ``STEM.urdf``, STEM the model file's stem.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    InputError
        If the model file cannot be read or lacks what an export needs, or ``output`` cannot be
        written. Nothing is left behind then.
    """
    if fmt != "all" and fmt not in FORMATS:
        raise ValueError(f"Expected `fmt` in {sorted(FORMATS)} or 'all', got {fmt!r}")
    chain = chain_from_file(model)
    out = Path(output)
    if fmt == "all":
        if out.exists() and not out.is_dir():
            raise InputError(out, "is a file: --format all writes into a folder")
        stem = Path(model).stem
        todo = [(out / f"{stem}{suffix}", text(chain)) for suffix, text in FORMATS.values()]
        made = not out.exists()
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(out, f"cannot create folder ({exc.strerror or exc})") from None
    else:
        if out.is_dir():
            raise InputError(out, "is a folder: give a file name (or use --format all)")
        todo = [(out, FORMATS[fmt][1](chain))]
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
