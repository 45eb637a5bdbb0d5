"""Where results go: output paths checked before any work, standard output, temporary folders.

The rules (docs/outputs.md):

- every output path is checked before the work starts (:func:`check_outputs`): its folder
  exists (or, for a folder output, can be created) and is writable, it is not a folder, not a
  read-only file, not one of the command's inputs and not another of its outputs — compared
  after symlinks and ``..`` are resolved, and by device and inode for files that exist;
- ``-`` (:data:`STDOUT`) is standard output: :func:`write_output` writes the bytes there;
- a report (page, plotly.js, figures) is written into a temporary folder beside the page and
  moved into place at the end (:func:`staged_folder`), so that an error or Ctrl-C leaves no
  partial report.
"""

from __future__ import annotations

import logging
import os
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
    "STDOUT",
    "Output",
    "check_outputs",
    "is_stdout",
    "map_inputs",
    "move_into_place",
    "report_outputs",
    "staged_folder",
    "write_output",
]

log = logging.getLogger(__name__)

#: The output path that means standard output.
STDOUT = "-"

#: plotly.js beside a report page (:data:`cmcfit.report.html.PLOTLY_JS`).
PLOTLY_JS = "plotly.min.js"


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
    """

    path: Path
    what: str
    folder: bool = False
    stdout_ok: bool = False
    make_parent: bool = False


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


def check_outputs(outputs: Sequence[Output], inputs: Iterable[str | os.PathLike]) -> None:
    """Refuse output paths that cannot be written or would destroy something, before any work.

    Parameters
    ----------
    outputs : sequence of Output
        The command's outputs (None-free).
    inputs : iterable of path-like
        Files (or folders) the command reads.

    Raises
    ------
    InputError
        Naming the path and the problem: ``-`` where standard output is not allowed, or twice;
        a folder where a file goes (or a file where a folder goes); a missing or read-only
        folder; a read-only file; an input; two outputs at one path.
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
        outs.append(Output(folder / figures, f"the figures folder of {what}", folder=True))
    return outs


def map_inputs(marker_map: object) -> list[Path]:
    """The protocol file of a ``--map`` value, if it is one (an input of the command)."""
    if isinstance(marker_map, (str, os.PathLike)):
        text = os.fspath(marker_map)
        if "=" not in text and not text.strip().lower().startswith("preset:"):
            return [Path(text)]
    return []
