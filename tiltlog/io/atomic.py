"""Atomic file writing: a temp file in the target's directory, renamed into place on success."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import IO, Iterator

__all__ = ["atomic_write", "made_dirs"]


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, mode: str = "w", **open_kwargs) -> Iterator[IO]:
    """Open a temporary file next to ``path``; on success rename it onto ``path``.

    Parameters
    ----------
    path : str or os.PathLike
        Final file name. Its directory must exist.
    mode : {"w", "wb"}
        Text or binary. Text files are UTF-8 with ``\\n`` line ends unless
        ``open_kwargs`` say otherwise.
    **open_kwargs
        Passed to :func:`open` (``encoding``, ``newline``).

    Yields
    ------
    file object
        Write to it; do not close it yourself.

    Notes
    -----
    If the body raises, the temp file is removed and ``path`` is untouched (an
    existing file keeps its old content); nothing half-written is ever visible
    under ``path``. The new file gets the usual permissions (0666 & ~umask), not
    ``mkstemp``'s 0600. An ``OSError`` that names no file (a full disk: ``ENOSPC`` on a write)
    is raised again naming ``path``.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write mode must be 'w' or 'wb', not {mode!r}")
    target = Path(path)
    directory = target.parent if str(target.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=directory)
    try:
        if mode == "w":
            open_kwargs.setdefault("encoding", "utf-8")
            open_kwargs.setdefault("newline", "\n")
        with os.fdopen(fd, mode, **open_kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except OSError as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if exc.filename is None and exc.errno is not None:
            raise OSError(exc.errno, exc.strerror or os.strerror(exc.errno), str(target)) from exc
        raise
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def made_dirs(path: str | os.PathLike) -> Iterator[Path]:
    """Create directory ``path`` (parents included) for the body; if the body raises, remove what was created.

    Only the directories this call made, and only while empty: a failed command (a full disk, a
    bad value found late) leaves no empty directory behind.
    """
    d = Path(path)
    created = [q for q in (d, *d.parents) if not q.exists()]
    d.mkdir(parents=True, exist_ok=True)
    try:
        yield d
    except BaseException:
        for q in created:             # deepest first
            with contextlib.suppress(OSError):
                q.rmdir()
        raise
