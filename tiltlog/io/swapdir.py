"""A directory whose content changes all at once, and a lock so two runs never write it together.

``report -o DIR`` writes a dozen files; written one by one into ``DIR``, a run killed half-way (or
two runs at once) leaves a ``report.md`` of one log beside figures of another. Instead
(:func:`replace_directory`):

1. :func:`directory_lock` takes a lock file beside ``DIR`` (``.DIR.tiltlog-lock``, a POSIX record
   lock: released by the kernel when its process dies, even by ``kill -9``, and not inherited by
   forked workers) holding the pid of the run. A second run finds it taken and refuses
   (:class:`DirectoryBusy`, naming that pid) before any work.
2. Under the lock, what a dead run left is cleaned up first: its staging directories
   (``.DIR.tiltlog-new-PID-*``) are removed, and a directory it had moved aside
   (``.DIR.tiltlog-old-PID-*``) is put back when ``DIR`` is missing (a crash between the two renames
   of the fallback below), removed otherwise.
3. The new content is written into a fresh staging directory beside ``DIR``. The files in ``DIR``
   that the command does not own (the user's notes, a log kept there) are carried into it as hard
   links (a copy where the file system has none): never modified, never moved.
4. The staging directory is swapped in: one ``renameat2(RENAME_EXCHANGE)`` where Linux offers it,
   else two renames (``DIR`` aside, the new one in) -- ``DIR`` is at every moment the complete old
   content or the complete new one (or, for an instant of the fallback, missing, and restored by the
   next run). Then the old content is removed.

Where a swap cannot be done -- ``DIR`` is a mount point, the current directory (or holds it),
holds a subdirectory or a special file of its own, or its parent cannot be written -- the files are
still written into a staging directory first (inside ``DIR``) and then renamed into place one after
the other, the caller's last file last (for a report: ``report.md``), and the caller is told why
(:attr:`Staged.in_place`).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno
import fcntl
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Iterator

from tiltlog.errors import TiltlogError

__all__ = ["DirectoryBusy", "Staged", "directory_lock", "replace_directory", "lock_path"]

_LOCK = "tiltlog-lock"
_NEW = "tiltlog-new-"
_OLD = "tiltlog-old-"
_HELD: dict[str, list] = {}     # lock file -> [fd, depth]: this process's locks (reentrant)


class DirectoryBusy(TiltlogError):
    """Another run holds the directory's lock (its pid in the message)."""


def _parent_writable(target: Path) -> bool:
    parent = target.parent
    return parent.is_dir() and os.access(parent, os.W_OK | os.X_OK)


def lock_path(target: str | os.PathLike) -> Path:
    """Where the lock of ``target`` lives: beside it (``.NAME.tiltlog-lock``), or inside it when its
    parent cannot be written."""
    t = Path(os.path.realpath(target))
    if _parent_writable(t) or not t.is_dir():
        return t.parent / f".{t.name}.{_LOCK}"
    return t / f".{_LOCK}"


def _pid_in(path: Path) -> str:
    with contextlib.suppress(OSError, ValueError):
        text = path.read_text(encoding="ascii").strip()
        if text.isdigit():
            return text
    return ""


@contextlib.contextmanager
def directory_lock(target: str | os.PathLike) -> Iterator[Path]:
    """Hold the lock of directory ``target`` (reentrant in one process); yields the lock file.

    ``target``'s missing parents are created; when the lock is let go and ``target`` was never
    created, they are removed again (a run that wrote nothing leaves nothing). Once the lock is
    held, what a dead run left beside ``target`` is cleaned up (see the module docstring).

    Raises
    ------
    DirectoryBusy
        Another process holds it: one line naming ``target`` and that run's pid.
    """
    real = Path(os.path.realpath(target))
    path = lock_path(real)
    key = str(path)
    if key in _HELD:
        _HELD[key][1] += 1
        try:
            yield path
        finally:
            _HELD[key][1] -= 1
        return
    created = [q for q in (real.parent, *real.parent.parents) if not q.exists()]
    try:
        real.parent.mkdir(parents=True, exist_ok=True)
        fd = _acquire(path, target)
    except BaseException:
        _remove_empty(created)
        raise
    _HELD[key] = [fd, 1]
    try:
        _clean_stale(real)               # first thing under the lock: what a dead run left
        yield path
    finally:
        del _HELD[key]
        with contextlib.suppress(OSError):
            os.unlink(path)              # still ours: unlinked before the lock is let go
        os.close(fd)                     # releases the lock
        if not real.exists():
            _remove_empty(created)


def _remove_empty(dirs: list[Path]) -> None:
    """Remove ``dirs`` (deepest first) where empty: the parents a run made and did not use."""
    for d in dirs:
        with contextlib.suppress(OSError):
            d.rmdir()


def _acquire(path: Path, target) -> int:
    for _ in range(20):                  # a lock file unlinked between our open and our lock: open again
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno not in (errno.EACCES, errno.EAGAIN):
                raise
            pid = _pid_in(path)
            who = f"another tiltlog run (pid {pid})" if pid else "another tiltlog run"
            raise DirectoryBusy(f"{target}: {who} is writing this directory; wait for it to finish or choose "
                                f"another directory (lock {path})") from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            try:
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
            except OSError as exc:       # a full disk: said now, before any work, naming the file
                with contextlib.suppress(OSError):
                    os.unlink(path)
                os.close(fd)
                raise OSError(exc.errno, exc.strerror, str(path)) from None
            return fd
        os.close(fd)
    raise DirectoryBusy(f"{target}: its lock {path} keeps changing; another run is starting and ending there")


@dataclass
class Staged:
    """The staging directory of :func:`replace_directory`: write the new content into :attr:`path`.

    Attributes
    ----------
    path : Path
        Write the new files here (plain files only).
    in_place : str or None
        Why the new files will be renamed into the directory one at a time instead of the
        directory being swapped (None: it is swapped, all at once).
    last : list of str
        Names to move last when in place (``report.md``: a reader sees it only once the rest is there).
    """

    path: Path
    in_place: str | None
    last: list[str] = field(default_factory=list)


def _within(a: Path, b: Path) -> bool:
    """``a`` is ``b`` or below it."""
    return a == b or b in a.parents


def _in_place_reason(target: Path, owned: set[str]) -> str | None:
    if not _parent_writable(target):
        return f"cannot write in its parent {target.parent}/"
    if not target.exists():
        return None
    if os.path.ismount(target):
        return "it is a mount point"
    with contextlib.suppress(OSError):
        if _within(Path(os.path.realpath(os.getcwd())), target):
            return "it is (or holds) the current directory"
    with os.scandir(target) as entries:
        for e in entries:
            if e.name in owned or e.name.startswith((f".{_LOCK}", f".{_NEW}")):
                continue
            if e.is_dir(follow_symlinks=False):
                return f"it holds a directory of yours ({e.name}/)"
            if not (e.is_file(follow_symlinks=False) or e.is_symlink()):
                return f"it holds a special file ({e.name})"
    return None


def _rmtree(path: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        if path.is_symlink() or not path.is_dir():
            path.unlink()
        else:
            shutil.rmtree(path)


def _clean_stale(target: Path) -> None:
    """Under the lock: what a dead run left beside (and inside) ``target``."""
    parent = target.parent
    if not parent.is_dir():
        return
    olds = sorted(parent.glob(f".{glob_escape(target.name)}.{_OLD}*"))
    if olds and not os.path.lexists(target):     # died between its two renames: the old content comes back
        os.rename(olds[-1], target)
        olds = olds[:-1]
    for p in [*parent.glob(f".{glob_escape(target.name)}.{_NEW}*"), *olds]:
        if p.is_dir() and not p.is_symlink():
            _rmtree(p)
    if target.is_dir():
        for p in target.glob(f".{_NEW}*"):
            if p.is_dir() and not p.is_symlink():
                _rmtree(p)


def glob_escape(name: str) -> str:
    """``name`` with glob's special characters escaped."""
    import glob

    return glob.escape(name)


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _carry(target: Path, stage: Path, owned: set[str]) -> None:
    """The entries of ``target`` the caller does not own, into ``stage``: hard links (copies where none)."""
    if not target.is_dir():
        return
    with os.scandir(target) as entries:
        for e in entries:
            if e.name in owned or e.name.startswith((f".{_LOCK}", f".{_NEW}")) or os.path.lexists(stage / e.name):
                continue
            src, dst = Path(e.path), stage / e.name
            if e.is_symlink():
                os.symlink(os.readlink(src), dst)
                continue
            try:
                os.link(src, dst, follow_symlinks=False)
            except OSError:
                shutil.copy2(src, dst)


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap ``a`` and ``b`` in one step (Linux ``renameat2``); False where that is not offered."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP, errno.ENOTSUP):   # not on this file system
        return False
    raise OSError(err, os.strerror(err), str(b))


def _swap_in(stage: Path, target: Path) -> None:
    if not os.path.lexists(target):
        os.rename(stage, target)
        return
    if _exchange(stage, target):
        _rmtree(stage)                   # it now holds the old content
        return
    aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.{_OLD}{os.getpid()}-", dir=target.parent))
    os.rmdir(aside)
    os.rename(target, aside)             # if we die here, the next run puts it back
    os.rename(stage, target)
    _rmtree(aside)


def _move_in_place(stage: Path, target: Path, owned: set[str], last: Iterable[str]) -> None:
    last = [n for n in last if (stage / n).exists()]
    names = sorted(n for n in os.listdir(stage) if n not in last) + last
    for name in names:
        os.replace(stage / name, target / name)
    for name in sorted(owned - set(names)):  # what the old content had and the new has not
        p = target / name
        if p.is_symlink() or p.is_file():
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
    _rmtree(stage)


def _mode(target: Path) -> int:
    if target.is_dir():
        return target.stat().st_mode & 0o7777
    umask = os.umask(0)
    os.umask(umask)
    return 0o777 & ~umask


@contextlib.contextmanager
def replace_directory(target: str | os.PathLike, owned: Iterable[str] = (),
                      last: Iterable[str] = ()) -> Iterator[Staged]:
    """Write a directory's new content into a staging directory; on success it replaces the old at once.

    Parameters
    ----------
    target : str or os.PathLike
        The directory (created, parents included, when missing; a symlink to a directory: that
        directory is replaced and the link kept).
    owned : iterable of str
        Names in ``target`` that are the caller's (an earlier run's files): replaced or, when the new
        content lacks them, removed. Everything else in ``target`` is kept as it is.
    last : iterable of str
        When the swap cannot be done: the names moved into place last.

    Yields
    ------
    Staged
        Write the new files into ``Staged.path``. If the body raises (or the process is killed),
        ``target`` keeps its old content and the staging directory is removed (by the next run, after
        a kill).

    Raises
    ------
    DirectoryBusy
        Another run holds the directory's lock.
    """
    real = Path(os.path.realpath(target))
    owned = {n for n in owned if n == os.path.basename(n)}
    with directory_lock(real):
        why = _in_place_reason(real, owned)
        if why is None:
            stage = Path(tempfile.mkdtemp(prefix=f".{real.name}.{_NEW}{os.getpid()}-", dir=real.parent))
        else:
            real.mkdir(exist_ok=True)
            stage = Path(tempfile.mkdtemp(prefix=f".{_NEW}{os.getpid()}-", dir=real))
        try:
            os.chmod(stage, _mode(real))
            staged = Staged(stage, why, list(last))
            yield staged
            if why is None:
                _carry(real, stage, owned)
                _fsync_dir(stage)
                _swap_in(stage, real)
            else:
                _move_in_place(stage, real, owned, staged.last)
            _fsync_dir(real.parent)
        except OSError as exc:           # a full disk: named as the file it would have been, nothing changed
            _rmtree(stage)
            name = exc.filename
            if isinstance(name, str) and _within(Path(name), stage) and Path(name) != stage:
                raise OSError(exc.errno, f"{exc.strerror or exc}; {target} is unchanged",
                              str(Path(target) / Path(name).relative_to(stage))) from None
            raise
        except BaseException:
            _rmtree(stage)
            raise
