"""Process memory settings for the command line: keep freed memory (glibc's ``mallopt``), and no
transparent huge pages for numpy's arrays. Set once by the command-line entry point.

The filters work on arrays of the log's length (29 MB each for 1 h at 1 kHz) and free most of
them right away. glibc returns such blocks to the kernel (``mmap``'d blocks are unmapped, the heap
top is trimmed), so the next one of the same size comes back as fresh pages that the kernel must
fault in and zero: on the 1 h, 1 kHz every-sample log that was 10-17 % of the Kalman filters'
time (``benchmarks/bench_fuse.py --malloc default``). :func:`keep_freed_memory` tells glibc to serve
large blocks from the heap and to keep what is freed (no ``mmap`` threshold, no trimming), so the
process reuses its pages. The process's peak memory is unchanged; it is simply not handed back
before the command exits. Only :func:`tiltlog.cli.main` calls it: a library import never changes
the allocator of the program that imports it. Elsewhere (not glibc) it does nothing.

:func:`no_numpy_hugepages` turns off numpy's ``madvise(MADV_HUGEPAGE)`` on its large arrays (what
``NUMPY_MADVISE_HUGEPAGE=0`` does at numpy's import; numpy turns it on by default on Linux). Where
the kernel's transparent huge pages are in ``madvise`` mode with ``defrag = madvise`` (this
machine's and CI's), every such fault may compact memory to find a free 2 MB page, synchronously;
the filters and the figures allocate and drop many 29 MB arrays on a 1 h, 1 kHz log. Measured with
``benchmarks/bench_report.py`` (median of 3, interleaved, idle machine): ``tiltlog report`` on the
1 h held-tilt log 6.64 -> 5.20 s, on the every-sample log 6.00 -> 5.47 s. numpy keeps the switch
in a private function (``numpy._core.multiarray._set_madvise_hugepage``, ``numpy.core`` before
2.0): it is used only here, and when it is missing nothing changes. An explicit
``NUMPY_MADVISE_HUGEPAGE`` in the environment is obeyed.
"""

from __future__ import annotations

import ctypes
import os
import sys

__all__ = ["keep_freed_memory", "no_numpy_hugepages"]

# glibc <malloc.h>
_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
_TRIM_NEVER = 2 ** 31 - 1      # the largest value mallopt takes (an int): ~2 GiB kept at the heap top


def keep_freed_memory() -> bool:
    """Ask glibc to keep freed memory for reuse (``M_MMAP_MAX = 0``, no trimming); True when it did."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
        _ = libc.gnu_get_libc_version    # glibc only: musl's mallopt is a no-op stub
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_MAX, 0)) and bool(mallopt(_M_TRIM_THRESHOLD, _TRIM_NEVER))


def _hugepage_switch():
    """numpy's private ``_set_madvise_hugepage`` (None when this numpy has none)."""
    try:
        from numpy._core import multiarray
    except ImportError:                     # numpy < 2.0
        from numpy.core import multiarray
    return getattr(multiarray, "_set_madvise_hugepage", None)


def no_numpy_hugepages() -> bool:
    """Stop numpy from asking for transparent huge pages on its arrays; True when it did.

    False when ``NUMPY_MADVISE_HUGEPAGE`` is set (then that is obeyed) or this numpy has no switch.
    """
    if os.environ.get("NUMPY_MADVISE_HUGEPAGE"):
        return False
    switch = _hugepage_switch()
    if switch is None:
        return False
    switch(False)
    return True
