"""Output paths checked before any work: never over an input, always a place that can be written.

Every command that writes (``fuse -o``, ``identify -o/--plot``, ``tune -o``, ``report -o``,
``simulate -o``, ``check --update``) calls :func:`check_outputs` with its inputs and outputs
before it reads or computes anything, so a bad path costs nothing and changes nothing.

An input is every file it consists of (:func:`input_files`): a log file (and an sqlite database's
``-wal`` / ``-shm`` / ``-journal`` beside it); a rosbag2 directory's ``metadata.yaml``, each storage
file it lists and every other file in it -- and an output anywhere inside an input directory is refused
as well (a new ``.mcap`` there would join the recording). An output *is* an input file when the two
names resolve to the same file (``..``, symlinks: :func:`os.path.realpath`) or name the same inode
(hard links: :func:`os.path.samefile`). Writability
is probed, not guessed from mode bits: a temporary file is created (and removed at once) in the
directory that will receive the output, so a read-only file system, an ACL or a missing execute bit
all show -- and so does the fact that root may write where the mode bits say no.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

from tiltlog.errors import TiltlogError

__all__ = ["OutputError", "Output", "InputFiles", "check_outputs", "input_files", "same_file"]


class OutputError(TiltlogError):
    """An output path that would overwrite an input, or a place that cannot be written."""


@dataclass(frozen=True)
class Output:
    """One output of a command.

    Attributes
    ----------
    path : str
        The path as the user gave it.
    option : str
        The option that named it (``-o``, ``--plot``, ``--expected``), for the message.
    is_dir : bool
        A directory of files (``report -o``); it may be missing (it is created), its files are
        ``members``.
    members : tuple of str
        For a directory: the names of the files the command may write or replace in it.
    """

    path: str
    option: str = "-o"
    is_dir: bool = False
    members: tuple[str, ...] = ()


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """True when ``a`` and ``b`` name one file: same resolved path (``..``, symlinks) or same inode (hard links)."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    with contextlib.suppress(OSError):
        return os.path.samefile(a, b)
    return False


@dataclass(frozen=True)
class InputFiles:
    """The files one input consists of, which no output may replace.

    Attributes
    ----------
    path : str
        The input as the user gave it.
    files : tuple of str
        Every file it is read from or that belongs to it (existing ones only).
    directory : str or None
        For a directory input (a rosbag2): the directory; nothing may be written anywhere inside it.
    """

    path: str
    files: tuple[str, ...]
    directory: str | None = None


_SIDECARS = ("-wal", "-shm", "-journal")  # sqlite3 (a rosbag2 .db3) writes these beside the database


def input_files(path: str | os.PathLike) -> InputFiles:
    """The files of the input ``path``: what an output must never replace (never raises).

    A file: itself, and the sqlite sidecars beside it that exist. A directory (a rosbag2): its
    ``metadata.yaml``, each file the metadata lists (``relative_file_paths``, whatever the storage:
    ``.mcap``, ``.db3``), and every other file directly in it, so that the answer does not depend on the
    directory being a bag tiltlog can read. A path that does not exist: itself (the read will fail).
    """
    p = Path(path)
    if not p.is_dir():
        return InputFiles(str(path), (str(p), *(str(s) for s in (Path(f"{p}{x}") for x in _SIDECARS) if s.exists())))
    from tiltlog.io.rosbag2 import listed_files

    names: list[str] = []
    meta = p / "metadata.yaml"
    if meta.is_file():
        names.append(str(meta))
        names += [str(p / f) for f in listed_files(meta)]
    with contextlib.suppress(OSError), os.scandir(p) as entries:
        names += [e.path for e in entries if not e.is_dir()]
    return InputFiles(str(path), tuple(dict.fromkeys(n for n in names if os.path.lexists(n))), str(p))


def _inside(path: str | os.PathLike, directory: str) -> bool:
    """True when ``path`` is ``directory`` or below it (both resolved: symlinks, ``..``)."""
    d = os.path.realpath(directory)
    real = os.path.realpath(path)
    return real == d or real.startswith(d.rstrip(os.sep) + os.sep)


def _refuse_input(label: str, path: str | os.PathLike, inputs: Sequence[InputFiles]) -> None:
    """An :class:`OutputError` when ``path`` is one of the inputs' files or lies inside an input directory."""
    for inp in inputs:
        for f in inp.files:
            if same_file(path, f):
                what = f"the input {inp.path}" if f == inp.path else f"{f}, a file of the input {inp.path}"
                raise OutputError(f"{label} is {what}: refusing to write over an input (choose another path)")
        if inp.directory is not None and _inside(path, inp.directory):
            raise OutputError(f"{label} is inside the input directory {inp.path}: refusing to write into an "
                              "input (choose a path outside it)")


def _probe(directory: Path, label: str) -> None:
    """Create and remove a temp file in ``directory``; an :class:`OutputError` if that fails."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".tiltlog-probe.", dir=directory)
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise OutputError(f"{label}: cannot write in {directory}/ ({reason.lower()})") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(tmp)


def _existing_ancestor(p: Path) -> Path:
    q = p
    while not q.exists():
        if q.parent == q:
            break
        q = q.parent
    return q


def _check_file(out: Output, inputs: Sequence[InputFiles]) -> None:
    p = Path(out.path)
    label = f"{out.option} {out.path}"
    if p.is_dir():
        raise OutputError(f"{label} is a directory; give a file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise OutputError(f"{label}: directory {parent}/ does not exist (create it first)")
    if not parent.is_dir():
        raise OutputError(f"{label}: {parent} is not a directory")
    _refuse_input(label, out.path, inputs)
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputError(f"{label} exists and is read-only; not replacing it")
    _probe(parent, label)


def _check_dir(out: Output, inputs: Sequence[InputFiles]) -> None:
    d = Path(out.path)
    label = f"{out.option} {out.path}"
    if d.exists() and not d.is_dir():
        raise OutputError(f"{label} is a file, not a directory")
    _refuse_input(label, d, inputs)
    if not d.exists():
        anc = _existing_ancestor(d.parent if str(d.parent) else Path("."))
        if not anc.is_dir():
            raise OutputError(f"{label}: {anc} is not a directory")
        _probe(anc, label)
        return
    for name in out.members:
        member = d / name
        for inp in inputs:
            for f in inp.files:
                if os.path.lexists(member) and same_file(member, f):
                    shown = f"the input {inp.path}" if f == inp.path else f"{f}, a file of the input {inp.path}"
                    raise OutputError(f"{label}: it would replace {name}, which is {shown}; "
                                      "choose another directory")
    _probe(d, label)


def check_outputs(inputs: Iterable[str | os.PathLike | None], outputs: Iterable[Output]) -> None:
    """Refuse outputs that are inputs, or that cannot be written, before any work.

    Parameters
    ----------
    inputs : iterable of path or None
        Every input the command reads (logs -- files or rosbag2 directories --, params files, the
        expected file); None entries are skipped. Each stands for all of its files (:func:`input_files`).
    outputs : iterable of Output
        Every file or directory it writes (None-path outputs are not allowed: leave them out).

    Raises
    ------
    OutputError
        One line naming the option, the path and the problem: an output that resolves to a file of an
        input (symlink, ``..``, hard link) or lies inside an input directory, two outputs that are one file, a missing or non-directory
        parent, an existing read-only file, or a directory where nothing can be created.
    """
    ins = [input_files(i) for i in inputs if i is not None]
    outs = list(outputs)
    for i, a in enumerate(outs):
        for b in outs[i + 1:]:
            if not a.is_dir and not b.is_dir and same_file(a.path, b.path):
                raise OutputError(f"{a.option} and {b.option} name the same file {a.path}")
    for out in outs:
        (_check_dir if out.is_dir else _check_file)(out, ins)
