"""Output paths checked before any work: never over an input, always a place that can be written.

Every command that writes (``fuse -o``, ``identify -o/--plot``, ``tune -o``, ``report -o``,
``simulate -o``, ``check --update``) calls :func:`check_outputs` with its inputs and outputs
before it reads or computes anything, so a bad path costs nothing and changes nothing.

An output *is* an input when the two names resolve to the same file (``..``, symlinks:
:func:`os.path.realpath`) or name the same inode (hard links: :func:`os.path.samefile`). Writability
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

__all__ = ["OutputError", "Output", "check_outputs", "same_file"]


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


def _check_file(out: Output, inputs: Sequence[str]) -> None:
    p = Path(out.path)
    label = f"{out.option} {out.path}"
    if p.is_dir():
        raise OutputError(f"{label} is a directory; give a file name")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.exists():
        raise OutputError(f"{label}: directory {parent}/ does not exist (create it first)")
    if not parent.is_dir():
        raise OutputError(f"{label}: {parent} is not a directory")
    for inp in inputs:
        if same_file(out.path, inp):
            raise OutputError(f"{label} is the input {inp}: refusing to write over an input (choose another path)")
    if p.exists() and not os.access(p, os.W_OK):
        raise OutputError(f"{label} exists and is read-only; not replacing it")
    _probe(parent, label)


def _check_dir(out: Output, inputs: Sequence[str]) -> None:
    d = Path(out.path)
    label = f"{out.option} {out.path}"
    if d.exists() and not d.is_dir():
        raise OutputError(f"{label} is a file, not a directory")
    if not d.exists():
        anc = _existing_ancestor(d.parent if str(d.parent) else Path("."))
        if not anc.is_dir():
            raise OutputError(f"{label}: {anc} is not a directory")
        _probe(anc, label)
        return
    for name in out.members:
        member = d / name
        for inp in inputs:
            if member.exists() and same_file(member, inp):
                raise OutputError(f"{label}: it would replace {name}, which is the input {inp}; "
                                  "choose another directory")
    _probe(d, label)


def check_outputs(inputs: Iterable[str | os.PathLike | None], outputs: Iterable[Output]) -> None:
    """Refuse outputs that are inputs, or that cannot be written, before any work.

    Parameters
    ----------
    inputs : iterable of path or None
        Every file the command reads (logs, params files, the expected file); None entries are skipped.
    outputs : iterable of Output
        Every file or directory it writes (None-path outputs are not allowed: leave them out).

    Raises
    ------
    OutputError
        One line naming the option, the path and the problem: an output that resolves to an input
        (symlink, ``..``, hard link), two outputs that are one file, a missing or non-directory
        parent, an existing read-only file, or a directory where nothing can be created.
    """
    ins = [str(i) for i in inputs if i is not None]
    outs = list(outputs)
    for i, a in enumerate(outs):
        for b in outs[i + 1:]:
            if not a.is_dir and not b.is_dir and same_file(a.path, b.path):
                raise OutputError(f"{a.option} and {b.option} name the same file {a.path}")
    for out in outs:
        (_check_dir if out.is_dir else _check_file)(out, ins)
