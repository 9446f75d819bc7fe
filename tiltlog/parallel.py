"""Work on a second core: a call run in a forked child process, its result piped back.

``report`` overlaps the slow parts of one run -- reading the log with importing scipy and
matplotlib, drawing figures with running the filters -- by forking. A forked child starts with
the parent's memory (no log or estimate is copied to start it), computes one call and sends the
result back: a pickle (protocol 5) through a pipe, its numpy arrays out of band -- on Linux in an
anonymous shared-memory file (``memfd``) the parent maps (the arrays are used where the child put
them, no second copy), else as raw bytes through the pipe straight into their final buffers.

:class:`ForkedCall` always delivers ``fn(*args)``: when forking is unavailable or disabled,
when ``fork`` fails, or when the child dies or fails with anything but a
:class:`~tiltlog.errors.TiltlogError`, :meth:`ForkedCall.result` calls ``fn`` in the parent
instead (the serial path; a bug then raises here with its own traceback). A ``TiltlogError``
raised in the child is raised again by :meth:`~ForkedCall.result`. The child never writes files
or prints; whatever it sends is used by the parent, which does all the writing.

Forking is used on Linux-like systems with at least two usable CPUs (the affinity mask, capped by
a cgroup CPU quota; macOS: ``fork`` without ``exec`` is unsafe there, Windows: no ``fork``);
``TILTLOG_SERIAL=1`` in the environment turns it off.
"""

from __future__ import annotations

import io
import mmap
import os
import pickle
import signal
import struct
import sys
from typing import Any, Callable

from tiltlog.errors import TiltlogError

__all__ = ["ForkedCall", "fork_enabled"]

_HEADER = struct.Struct("<ccQI")  # status, where the buffers are, pickle length, number of out-of-band buffers
_LENGTH = struct.Struct("<Q")
_OK, _RAISED = b"o", b"e"
_IN_PIPE, _IN_SHM = b"p", b"s"
_CHUNK = 1 << 20
_SHM_MIN_BYTES = 1 << 20  # smaller results go through the pipe
_ALIGN = 64


def _usable_cpus() -> int:
    """CPUs this process may run on: its affinity, capped by a cgroup CPU quota (containers)."""
    try:
        n = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        n = os.cpu_count() or 1
    quota = _cgroup_quota_cpus()
    return n if quota is None else min(n, quota)


def _cgroup_quota_cpus() -> int | None:
    """The CPU quota of this (container's) cgroup, rounded up to whole CPUs; None when there is none."""
    try:
        with open("/sys/fs/cgroup/cpu.max") as f:  # cgroup v2: "max 100000" or "200000 100000"
            quota, period = f.read().split()[:2]
        return None if quota == "max" else max(1, -(-int(quota) // int(period)))
    except (OSError, ValueError):
        pass
    try:  # cgroup v1: a quota of -1 is none
        with open("/sys/fs/cgroup/cpu/cpu.cfs_quota_us") as fq, open("/sys/fs/cgroup/cpu/cpu.cfs_period_us") as fp:
            quota_us, period_us = int(fq.read()), int(fp.read())
        return None if quota_us <= 0 else max(1, -(-quota_us // period_us))
    except (OSError, ValueError):
        return None


def fork_enabled() -> bool:
    """True when :class:`ForkedCall` runs its call in a child process (see the module docstring)."""
    if os.environ.get("TILTLOG_SERIAL", "") not in ("", "0"):
        return False
    if not hasattr(os, "fork") or sys.platform == "darwin" or sys.platform.startswith("win"):
        return False
    return _usable_cpus() >= 2


def _debug(message: str) -> None:
    if os.environ.get("TILTLOG_DEBUG"):
        print(f"tiltlog: debug: {message}", file=sys.stderr)


class ForkedCall:
    """``fn(*args, **kwargs)``, computed in a forked child when possible; :meth:`result` returns it.

    Parameters
    ----------
    fn : callable
        Runs in the child on a copy of the parent's memory; its result must pickle. It must not
        write files or print (the parent does the writing).
    *args, **kwargs
        Passed to ``fn`` (not pickled: the child inherits them).
    nice : int
        Added to the child's niceness: work that is not on the critical path leaves the cores to
        the work that is.

    Attributes
    ----------
    forked : bool
        True when a child was started.
    fallback : str or None
        Why the result was (or will be) computed in the parent instead, when it was.
    """

    def __init__(self, fn: Callable[..., Any], /, *args, nice: int = 0, **kwargs) -> None:
        self._call = (fn, args, kwargs)
        self._pid: int | None = None
        self._read: int | None = None
        self._shm: int | None = None
        self._done = False
        self._value: Any = None
        self.fallback: str | None = None
        if not fork_enabled():
            self.fallback = "forking is off here"
            return
        try:
            r, w = os.pipe()
        except OSError as exc:
            self.fallback = f"no pipe: {exc}"
            return
        _set_pipe_size(r)
        shm = _memfd()
        for stream in (sys.stdout, sys.stderr):  # nothing buffered may be written twice
            try:
                stream.flush()
            except (AttributeError, OSError, ValueError):
                pass
        try:
            pid = os.fork()
        except OSError as exc:
            for fd in (r, w, shm):
                if fd is not None:
                    os.close(fd)
            self.fallback = f"fork failed: {exc}"
            return
        if pid == 0:  # the child: compute, send, leave without running the parent's exit handlers
            code = 1
            try:
                os.close(r)
                if nice:
                    os.nice(nice)
                code = _child(w, shm, fn, args, kwargs)
            finally:
                os._exit(code)
        os.close(w)
        self._pid, self._read, self._shm = pid, r, shm

    @property
    def forked(self) -> bool:
        return self._pid is not None

    def result(self) -> Any:
        """The call's value (waits for the child; computes it here when there is no child or it failed).

        Raises
        ------
        TiltlogError
            When the call raised one (in the child or here).
        """
        if self._done:
            return self._value
        if self._pid is not None:
            try:
                status, value = self._receive()
            except Exception as exc:  # the child died or sent something unreadable
                self._abandon(f"the child failed: {type(exc).__name__}: {exc}")
            else:
                self._reap()
                if status == _RAISED:
                    raise value
                return self._finish(value)
        fn, args, kwargs = self._call
        return self._finish(fn(*args, **kwargs))

    def cancel(self) -> None:
        """Stop the child, if it is still running, and forget its result."""
        if self._pid is not None:
            self._abandon("cancelled", kill=True)
        self._done = True

    def _finish(self, value: Any) -> Any:
        self._done, self._value, self._call = True, value, None
        return value

    def _abandon(self, why: str, kill: bool = False) -> None:
        self.fallback = why
        _debug(f"computing in the parent: {why}")
        if kill:
            try:
                os.kill(self._pid, signal.SIGKILL)
            except OSError:
                pass
        self._reap()

    def _reap(self) -> None:
        for fd in (self._read, self._shm):
            if fd is not None:
                os.close(fd)
        self._read = self._shm = None
        if self._pid is not None:
            try:
                os.waitpid(self._pid, 0)
            except ChildProcessError:
                pass
            self._pid = None

    def _receive(self) -> tuple[bytes, Any]:
        with os.fdopen(self._read, "rb", buffering=0, closefd=False) as f:
            status, where, n_pickle, n_buffers = _HEADER.unpack(_read_exactly(f, _HEADER.size))
            lengths = [_LENGTH.unpack(_read_exactly(f, _LENGTH.size))[0] for _ in range(n_buffers)]
            data = _read_exactly(f, n_pickle)
            if where == _IN_SHM:
                # a private (copy-on-write) mapping: the arrays behave as the parent's own memory, also
                # in children forked later; they keep the mapping alive, the file goes with its descriptor
                shared = memoryview(mmap.mmap(self._shm, _offsets(lengths)[-1], flags=mmap.MAP_PRIVATE))
                buffers = [shared[a : a + n] for a, n in zip(_offsets(lengths), lengths)]
            else:
                buffers = []
                for n in lengths:
                    buf = bytearray(n)
                    _read_into(f, memoryview(buf))
                    buffers.append(buf)
        return status, pickle.loads(data, buffers=buffers)


def _memfd() -> int | None:
    """An anonymous shared-memory file the child can fill and the parent map (Linux), or None."""
    try:
        return os.memfd_create("tiltlog-forked-call", os.MFD_CLOEXEC)
    except (AttributeError, OSError):
        return None


def _offsets(lengths: list[int]) -> list[int]:
    """Start of each buffer in the shared file (64-byte aligned), and the file's size last."""
    out, at = [], 0
    for n in lengths:
        out.append(at)
        at += -(-n // _ALIGN) * _ALIGN
    return out + [max(at, 1)]


def _child(w: int, shm: int | None, fn, args, kwargs) -> int:
    """Run the call and send the outcome; the exit status (0 sent, 1 failed)."""
    try:
        signal.signal(signal.SIGINT, signal.SIG_DFL)  # Ctrl-C ends the child at once, no traceback
        try:
            status, value = _OK, fn(*args, **kwargs)
        except TiltlogError as exc:
            status, value = _RAISED, exc
        buffers: list[pickle.PickleBuffer] = []
        data = pickle.dumps(value, protocol=5, buffer_callback=buffers.append)
        raws = [b.raw() for b in buffers]
        lengths = [raw.nbytes for raw in raws]
        where = _IN_SHM if shm is not None and sum(lengths) >= _SHM_MIN_BYTES else _IN_PIPE
        if where == _IN_SHM:
            offsets = _offsets(lengths)
            os.ftruncate(shm, offsets[-1])
            with mmap.mmap(shm, offsets[-1]) as mm:
                for a, raw in zip(offsets, raws):
                    mm[a : a + raw.nbytes] = raw
        with os.fdopen(w, "wb", buffering=0) as f:
            f.write(_HEADER.pack(status, where, len(data), len(raws)))
            for n in lengths:
                f.write(_LENGTH.pack(n))
            _write_all(f, memoryview(data))
            if where == _IN_PIPE:
                for raw in raws:
                    _write_all(f, raw)
        return 0
    except BaseException:  # anything else: the parent computes it again (and sees the error itself)
        return 1


def _set_pipe_size(fd: int) -> None:
    """A 1 MiB pipe on Linux (64 KiB by default): fewer switches between the processes for big arrays."""
    try:
        import fcntl

        fcntl.fcntl(fd, getattr(fcntl, "F_SETPIPE_SZ", 1031), _CHUNK)
    except (ImportError, OSError):
        pass


def _write_all(f: io.RawIOBase, view: memoryview) -> None:
    view = view.cast("B")
    for start in range(0, view.nbytes, _CHUNK):
        chunk = view[start : start + _CHUNK]
        while chunk.nbytes:
            chunk = chunk[f.write(chunk) :]


def _read_into(f: io.RawIOBase, view: memoryview) -> None:
    got = 0
    while got < view.nbytes:
        n = f.readinto(view[got:])
        if not n:
            raise EOFError(f"the child's pipe closed after {got} of {view.nbytes} bytes")
        got += n


def _read_exactly(f: io.RawIOBase, n: int) -> bytes:
    buf = bytearray(n)
    _read_into(f, memoryview(buf))
    return bytes(buf)
