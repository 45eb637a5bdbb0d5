"""Where results go: output paths checked before any work, standard output, temporary folders.

The rules (docs/outputs.md):

- every output path is checked before the work starts (:func:`check_outputs`): its folder
  exists (or, for a folder output, can be created) and is writable, it is not a folder, not a
  read-only file, not one of the command's inputs and not another of its outputs — compared
  after symlinks and ``..`` are resolved, and by device and inode for files that exist;
- an output that exists is replaced only if cmcfit wrote it (:func:`written_by_cmcfit`, by the
  mark each of its files carries; :func:`folder_written_by_cmcfit` for a folder) or ``force``
  is given: nothing of the user's is overwritten;
- ``-`` (:data:`STDOUT`) is standard output: :func:`write_output` writes the bytes there;
- a report (page, plotly.js, figures) is written into a temporary folder beside the page and
  moved into place at the end (:func:`staged_folder`), so that an error or Ctrl-C leaves no
  partial report.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import signal
import sys
import threading
import uuid
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from cmcfit.errors import InputError
from cmcfit.io._common import atomic_write_bytes

__all__ = [
    "FIGURE_TAG",
    "FOLDER_KINDS",
    "GENERATOR_META",
    "PLOTLY_MARK",
    "STDOUT",
    "Output",
    "check_not_foreign",
    "check_outputs",
    "folder_written_by_cmcfit",
    "is_stdout",
    "map_inputs",
    "move_into_place",
    "report_outputs",
    "staged_folder",
    "write_output",
    "written_by_cmcfit",
]

log = logging.getLogger(__name__)

#: The output path that means standard output.
STDOUT = "-"

#: plotly.js beside a report page (:data:`cmcfit.report.html.PLOTLY_JS`).
PLOTLY_JS = "plotly.min.js"

#: The tag in the head of every report page cmcfit writes.
GENERATOR_META = '<meta name="generator" content="cmcfit">'

#: The comment at the end of the plotly.js that cmcfit writes beside a report page.
PLOTLY_MARK = b"\n/* plotly.js written here by cmcfit for its report pages */\n"

#: The creator of every figure cmcfit draws: the PNG's ``Software`` text, the SVG's creator.
FIGURE_TAG = "cmcfit"

#: Folder outputs recognised as cmcfit's by what they hold (:func:`folder_written_by_cmcfit`).
FOLDER_KINDS = ("study", "simulate", "demo", "validate", "sensitivity", "figures")

#: The lock file of a study's output folder (:data:`cmcfit.study.LOCK_NAME`).
_LOCK = ".cmcfit-study.lock"

#: How much of a file's start (and end) is read to tell whether cmcfit wrote it, bytes.
_SNIFF = 65536


def is_stdout(path: str | os.PathLike | None) -> bool:
    """True if ``path`` is ``-`` (standard output)."""
    return path is not None and os.fspath(path) == STDOUT


@dataclass(frozen=True)
class Output:
    """One output of a command, as :func:`check_outputs` checks it.

    Attributes
    ----------
    path : Path
        Where it goes.
    what : str
        How the message names it: the flag (``-o``, ``--report``) or a file beside it
        (``plotly.js beside --report``).
    folder : bool
        A folder the command fills (created if missing), not a file.
    stdout_ok : bool
        ``-`` is allowed (standard output).
    make_parent : bool
        The file's folder is created if missing (else it must exist).
    kind : str or None
        For a folder: what the command writes into it (one of :data:`FOLDER_KINDS`); an
        existing folder that holds files must then be one cmcfit wrote
        (:func:`folder_written_by_cmcfit`). None: any existing folder is written into (its
        files are checked one by one, as outputs of their own).
    within : bool
        A file of a folder output of the same command (a study's ``hands.csv``): replaced when
        that folder is cmcfit's, so not checked on its own.
    """

    path: Path
    what: str
    folder: bool = False
    stdout_ok: bool = False
    make_parent: bool = False
    kind: str | None = None
    within: bool = False


def _key(path: Path) -> tuple:
    """What identifies a path: its device and inode if it exists, else its resolved spelling."""
    try:
        st = path.stat()
    except OSError:
        return ("path", os.path.realpath(path))
    return ("inode", st.st_dev, st.st_ino)


def _writable_folder(folder: Path) -> bool:
    return os.access(folder, os.W_OK | os.X_OK)


def _read_only(path: Path) -> bool:
    """A file that may not be replaced: no write permission bit, or not writable by us."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return False
    return not (mode & 0o222) or not os.access(path, os.W_OK)


def _nearest_existing(path: Path) -> Path:
    p = Path(os.path.abspath(path))
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_outputs(outputs: Sequence[Output], inputs: Iterable[str | os.PathLike], *,
                  force: bool = False) -> None:
    """Refuse output paths that cannot be written or would destroy something, before any work.

    Parameters
    ----------
    outputs : sequence of Output
        The command's outputs (None-free).
    inputs : iterable of path-like
        Files (or folders) the command reads.
    force : bool
        Replace existing files (and write into existing folders) that cmcfit did not write
        (``--force``). Inputs, read-only files and the other rules still hold.

    Raises
    ------
    InputError
        Naming the path and the problem: ``-`` where standard output is not allowed, or twice;
        a folder where a file goes (or a file where a folder goes); a missing or read-only
        folder; a read-only file; an input; two outputs at one path; without ``force``, an
        existing file that cmcfit did not write, or an existing folder of a ``kind`` that holds
        files and is not cmcfit's.
    """
    input_keys: dict[tuple, Path] = {}
    for p in inputs:
        input_keys.setdefault(_key(Path(p)), Path(p))
    seen: dict[tuple, Output] = {}
    n_stdout = 0
    for out in outputs:
        path = out.path
        if is_stdout(path):
            if not out.stdout_ok:
                raise InputError(None, f"{out.what} cannot be standard output ('-')")
            n_stdout += 1
            if n_stdout > 1:
                raise InputError(None, "only one output can be standard output ('-')")
            continue
        if out.folder and path.exists() and not path.is_dir():
            raise InputError(path, f"{out.what} is a file, not a folder")
        key = _key(path)
        if key in input_keys:
            same = os.fspath(input_keys[key]) == os.fspath(path)
            raise InputError(path, f"{out.what} is an input of the command"
                                   f"{'' if same else f' ({input_keys[key]})'}: refusing to "
                                   "overwrite it")
        if key in seen:
            raise InputError(path, f"{out.what} is also {seen[key].what}: give them "
                                   "different paths")
        seen[key] = out
        if out.folder or out.make_parent:
            if out.folder and path.exists() and not path.is_dir():
                raise InputError(path, f"{out.what} is a file, not a folder")
            if not out.folder and path.is_dir():
                raise InputError(path, f"{out.what} is a folder: give a file name")
            base = _nearest_existing(path if out.folder else path.parent)
            if not base.is_dir():
                raise InputError(path, f"{out.what}: {base} is not a folder")
            if not _writable_folder(base):
                raise InputError(path, f"{out.what}: folder {base} is not writable")
            if not out.folder and path.exists() and _read_only(path):
                raise InputError(path, f"{out.what} is read-only: refusing to replace it")
            continue
        if path.is_dir():
            raise InputError(path, f"{out.what} is a folder: give a file name")
        parent = Path(os.path.abspath(path)).parent
        if not parent.is_dir():
            raise InputError(path, f"{out.what}: folder {parent} does not exist")
        if not _writable_folder(parent):
            raise InputError(path, f"{out.what}: folder {parent} is not writable")
        if path.exists() and _read_only(path):
            raise InputError(path, f"{out.what} is read-only: refusing to replace it")
    # an output folder must not hold an input (it would be written over or beside it)
    for out in outputs:
        if out.folder and not is_stdout(out.path):
            root = os.path.realpath(out.path)
            for p in input_keys.values():
                if os.path.realpath(p) == root:
                    raise InputError(out.path, f"{out.what} is an input of the command: "
                                               "refusing to write into it")
    if not force:
        for out in outputs:
            check_not_foreign(out)


def check_not_foreign(out: Output) -> None:
    """Refuse an existing output that cmcfit did not write (without ``--force``).

    Raises
    ------
    InputError
        ``<path>: -o exists and was not written by cmcfit: refusing to replace it (--force to
        replace)``, or for a folder ``... is a folder that cmcfit did not write and is not
        empty: refusing to write into it (--force to write into it)``.
    """
    path = out.path
    if is_stdout(path) or out.within or not os.path.lexists(path):
        return
    if out.folder:
        if out.kind is None or not path.is_dir() or folder_written_by_cmcfit(path, out.kind):
            return
        if out.kind == "figures":  # replaced as a whole
            raise InputError(path, f"{out.what} exists and was not written by cmcfit: refusing "
                                   "to replace it (--force to replace)")
        raise InputError(path, f"{out.what} is a folder that cmcfit did not write and is not "
                               "empty: refusing to write into it (--force to write into it)")
    if not written_by_cmcfit(path):
        raise InputError(path, f"{out.what} exists and was not written by cmcfit: refusing to "
                               "replace it (--force to replace)")


# ------------------------------------------------------------------ files cmcfit wrote itself


_ANGLES_HEADERS = (b"time_s,fe_deg,ps_deg,aa_deg", b"time_s,fe_deg,ps_deg,aa_deg,flags")
_JSON_SCHEMA = re.compile(rb'\A\s*\{[^{}]*?"schema"\s*:\s*"cmcfit\.[a-z]+/\d+"')
_XML_EXPORT = re.compile(rb"\A<\?xml[^>]*\?>\s*<!--\s*cmcfit [A-Za-z ]{2,24} export of ")
_PAGE_FOOTER = '<footer><p class="meta">cmcfit \u2014 Chang &amp; Pollard'.encode()


def _ends(path: Path) -> tuple[bytes, bytes, int]:
    """The first and last :data:`_SNIFF` bytes of a file, and its size."""
    with open(path, "rb") as fh:
        head = fh.read(_SNIFF)
        size = os.fstat(fh.fileno()).st_size
        if size <= _SNIFF:
            return head, head, size
        fh.seek(max(size - _SNIFF, _SNIFF))
        return head, fh.read(), size


def _installed_plotly(size: int, path: Path) -> bool:
    """True if ``path`` (of ``size`` bytes) is the installed plotly package's plotly.min.js."""
    try:
        from importlib import resources

        src = Path(str(resources.files("plotly").joinpath("package_data", PLOTLY_JS)))
        if src.stat().st_size != size:
            return False
        return src.read_bytes() == path.read_bytes()
    except (ModuleNotFoundError, OSError):
        return False


def _first_line(head: bytes) -> bytes:
    return head.split(b"\n", 1)[0].rstrip(b"\r")


def written_by_cmcfit(path: str | os.PathLike) -> bool:
    """True if the file at ``path`` is one cmcfit wrote, by the mark it carries.

    The marks (docs/outputs.md, "Files cmcfit did not write"):

    - a JSON object whose ``schema`` is ``cmcfit.<kind>/<n>`` (model, study, truth files);
    - an angles CSV whose header row is exactly ``time_s,fe_deg,ps_deg,aa_deg`` (``,flags``);
    - a ``.mot`` file with the ``cmcfit_samples_left_out=`` line in its header;
    - an OpenSim, MuJoCo or URDF export whose first comment starts ``cmcfit <format> export
      of``;
    - a report page with :data:`GENERATOR_META` in its head (or cmcfit's page footer);
    - a plotly.min.js ending in :data:`PLOTLY_MARK`, or the installed plotly package's own;
    - a PNG or SVG figure whose creator is :data:`FIGURE_TAG`.

    Anything else, and a path that is not a readable regular file, is False.
    """
    p = Path(path)
    try:
        if not p.is_file():
            return False
        head, tail, size = _ends(p)
    except OSError:
        return False
    name = p.name.lower()
    if _JSON_SCHEMA.match(head):
        return True
    if _first_line(head) in _ANGLES_HEADERS:
        return True
    if b"\ncmcfit_samples_left_out=" in head.split(b"endheader", 1)[0]:
        return True
    if _XML_EXPORT.match(head):
        return True
    if GENERATOR_META.encode() in head or _PAGE_FOOTER in tail:
        return True
    if name.endswith(".js"):
        return tail.endswith(PLOTLY_MARK) or _installed_plotly(size, p)
    return _is_own_figure(head)


def _is_own_figure(head: bytes) -> bool:
    if head.startswith(b"\x89PNG"):
        return b"tEXtSoftware\x00" + FIGURE_TAG.encode() in head
    if b"<svg" in head:
        return f"<dc:title>{FIGURE_TAG}</dc:title>".encode() in head
    return False


def _holds_files(folder: Path) -> bool:
    """True if ``folder`` holds a file (or anything but a folder) at any depth."""
    for _, _, files in os.walk(folder):
        if files:
            return True
    return False


def _own_json(path: Path, schema: str) -> bool:
    try:
        head = _ends(path)[0] if path.is_file() else b""
    except OSError:
        return False
    return re.match(rb'\A\s*\{[^{}]*?"schema"\s*:\s*"' + re.escape(schema.encode()) + rb'"',
                    head) is not None


def _starts_with(path: Path, prefix: bytes) -> bool:
    try:
        return path.is_file() and _ends(path)[0].startswith(prefix)
    except OSError:
        return False


def folder_written_by_cmcfit(folder: str | os.PathLike, kind: str) -> bool:
    """True if the existing ``folder`` may be written into by a command writing ``kind``.

    A folder that holds no file (at any depth) may always be. Otherwise it must be one cmcfit
    wrote, by what it holds: ``study``: a ``study.json`` of schema ``cmcfit.study/1``, or the
    lock of a study (``.cmcfit-study.lock``); ``simulate``: a ``truth.json`` of schema
    ``cmcfit.truth/1``; ``demo``: either in ``phantom/`` or ``study/``; ``validate``: a
    ``validation.md`` or ``validation.csv`` as ``cmcfit validate`` writes them;
    ``sensitivity``: a ``summary.md`` as ``cmcfit sensitivity`` writes it, a nominal fit in
    ``nominal/``, or the lock of a run; ``figures``: figures only, every one cmcfit's
    (:func:`written_by_cmcfit`).
    """
    from cmcfit.results import STUDY_SCHEMA, TRUTH_SCHEMA

    root = Path(folder)
    if not _holds_files(root):
        return True
    if kind in ("study", "sensitivity") and (root / _LOCK).is_file():
        return True  # a study or sensitivity run holds the folder (or was killed holding it)
    if kind == "study":
        return _own_json(root / "study.json", STUDY_SCHEMA)
    if kind == "simulate":
        return _own_json(root / "truth.json", TRUTH_SCHEMA)
    if kind == "demo":
        return (_own_json(root / "phantom" / "truth.json", TRUTH_SCHEMA)
                or _own_json(root / "study" / "study.json", STUDY_SCHEMA))
    if kind == "validate":
        return (_starts_with(root / "validation.md", b"Validation against ground truth:")
                or _starts_with(root / "validation.csv", b"level,sta_mm,noise_mm,hand,approach,"))
    if kind == "sensitivity":
        if _starts_with(root / "summary.md", b"# Sensitivity to the weights:"):
            return True
        return any(_starts_with(p, b"{") and b'"fingerprint"' in _ends(p)[1]
                   for p in sorted((root / "nominal").glob("*.json")))
    if kind == "figures":
        for base, _, files in os.walk(root):
            for f in files:
                if not written_by_cmcfit(Path(base) / f):
                    return False
        return True
    raise ValueError(f"Expected `kind` one of {', '.join(FOLDER_KINDS)}, got {kind!r}")


def write_output(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically, or to standard output if ``path`` is ``-``."""
    if is_stdout(path):
        stream = sys.stdout.buffer
        stream.write(data)
        stream.flush()
        return
    if Path(path).exists() and _read_only(Path(path)):
        raise InputError(path, "is read-only: refusing to replace it")
    atomic_write_bytes(Path(path), data)


@contextmanager
def _no_interrupt() -> Iterator[None]:
    """Hold SIGINT (and SIGTERM) back while a few renames run (main thread, POSIX only)."""
    if threading.current_thread() is not threading.main_thread() or \
            not hasattr(signal, "pthread_sigmask"):
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def move_into_place(stage: Path, moves: Sequence[tuple[str, Path]]) -> None:
    """Move ``stage/name`` to ``target`` for each ``(name, target)``, the last one last.

    A folder target that exists is replaced as a whole (the old one removed after the new one
    is in place). Signals are held back during the renames.
    """
    with _no_interrupt():
        for name, target in moves:
            src = stage / name
            if src.is_dir():
                old = None
                if target.exists():
                    old = target.with_name(f".{target.name}.{uuid.uuid4().hex[:12]}.old")
                    os.replace(target, old)
                os.replace(src, target)
                if old is not None:
                    shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(src, target)


@contextmanager
def staged_folder(beside: Path) -> Iterator[Path]:
    """A new temporary folder in ``beside``'s folder, removed on exit whatever happens.

    Write into it, then :func:`move_into_place` what it holds before leaving the block.
    """
    parent = Path(os.path.abspath(beside)).parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(beside, f"cannot create its folder ({exc.strerror or exc})") from None
    stage = parent / f".{beside.name}.{uuid.uuid4().hex[:12]}.tmp"
    try:
        stage.mkdir()
    except OSError as exc:
        raise InputError(beside, f"cannot write in {parent} ({exc.strerror or exc})") from None
    try:
        yield stage
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def report_outputs(page: Path, *, figures: str | None, what: str = "--report") -> list[Output]:
    """The outputs of a report page: the page, plotly.js beside it and its figures folder.

    Parameters
    ----------
    page : Path
        The page (its folder is created if missing).
    figures : str or None
        Name of the figures folder beside the page, or None without figures.
    what : str
        How messages name the page.
    """
    folder = page.parent
    outs = [Output(page, what, make_parent=True),
            Output(folder / PLOTLY_JS, f"{PLOTLY_JS} beside {what}", make_parent=True)]
    if figures is not None:
        outs.append(Output(folder / figures, f"the figures folder of {what}", folder=True,
                           kind="figures"))
    return outs


def map_inputs(marker_map: object) -> list[Path]:
    """The protocol file of a ``--map`` value, if it is one (an input of the command)."""
    if isinstance(marker_map, (str, os.PathLike)):
        text = os.fspath(marker_map)
        if "=" not in text and not text.strip().lower().startswith("preset:"):
            return [Path(text)]
    return []
