"""Whether a log's grid fits in memory, decided before its arrays exist (an absurd ``--rate`` is refused, never killed).

A ``--rate`` of 100 kHz on a 10 min log is a grid of 60 million samples; every command then
holds tens of arrays of that length (the aligned channels, each method's estimate and bias,
the figures' data), and the process was killed by the kernel, or swapped the machine to a halt,
after minutes of work. :func:`check_grid_fits` compares the grid's size times what a command
holds per grid sample with the memory the machine (or its cgroup) has free, and refuses with
both numbers and the fix.
"""

from __future__ import annotations

import os

from tiltlog.errors import GridTooLarge

__all__ = ["BYTES_PER_SAMPLE", "GridTooLarge", "available_bytes", "check_grid_fits"]

#: Peak memory per grid sample of the heaviest command, ``report``: its peak RSS on a 10 min,
#: 1 kHz log grew by 352 MB from ``--rate 1000`` to ``--rate 4000`` (1.8 M samples more: 195 B a
#: sample; ``fuse`` 79 B, ``identify`` 50 B), rounded up. What the raw channels take is already
#: taken when the check runs.
BYTES_PER_SAMPLE = 256


def _read(path: str) -> str | None:
    try:
        with open(path) as f:
            return f.read()
    except OSError:
        return None


def available_bytes() -> int | None:
    """Memory this process can still take, in bytes: the least of the cgroup's headroom and MemAvailable.

    None when neither is known (not Linux): then nothing is refused.
    """
    got: list[int] = []
    limit, used = _read("/sys/fs/cgroup/memory.max"), _read("/sys/fs/cgroup/memory.current")
    if limit is not None and used is not None and limit.strip().isdigit() and used.strip().isdigit():
        got.append(max(0, int(limit) - int(used)))
    info = _read("/proc/meminfo")
    if info is not None:
        for line in info.splitlines():
            if line.startswith("MemAvailable:"):
                parts = line.split()
                if len(parts) >= 2 and parts[1].isdigit():
                    got.append(int(parts[1]) * 1024)
    if not got and hasattr(os, "sysconf"):
        try:
            got.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError):
            pass
    return min(got) if got else None


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB"


def check_grid_fits(n_samples: int, rate_hz: float, source: str = "", *, rate_given: bool = True,
                    available: int | None = None) -> None:
    """Refuse a grid of ``n_samples`` whose arrays would not fit in memory.

    Parameters
    ----------
    n_samples : int
        Grid samples the log would be aligned to.
    rate_hz : float
        The grid's rate (named in the message).
    source : str
        The log, for the message.
    rate_given : bool
        The rate came from ``--rate`` (the message then suggests a lower one).
    available : int, optional
        Bytes available (default: :func:`available_bytes`).

    Raises
    ------
    GridTooLarge
        With the estimate, what is available and the highest rate that fits.
    """
    need = n_samples * BYTES_PER_SAMPLE
    free = available_bytes() if available is None else available
    if free is None or need <= free:
        return
    duration_s = n_samples / rate_hz
    fits_hz = free / BYTES_PER_SAMPLE / duration_s
    fix = (f"choose a lower --rate (at most ~{fits_hz:.3g} Hz fits)" if rate_given
           else f"resample with --rate (at most ~{fits_hz:.3g} Hz fits) or split the log")
    raise GridTooLarge(f"{source + ': ' if source else ''}{n_samples:,} samples at {rate_hz:g} Hz over "
                       f"{duration_s:.0f} s would need ~{_gb(need)} of memory, but {_gb(free)} is available; {fix}")
