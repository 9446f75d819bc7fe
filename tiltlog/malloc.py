"""Keep freed memory in the process: glibc's ``mallopt``, set once by the command-line entry point.

The filters work on arrays of the log's length (29 MB each for 1 h at 1 kHz) and free most of
them right away. glibc returns such blocks to the kernel (``mmap``'d blocks are unmapped, the heap
top is trimmed), so the next one of the same size comes back as fresh pages that the kernel must
fault in and zero: on the 1 h, 1 kHz every-sample log that was 10-17 % of the Kalman filters'
time (``benchmarks/bench_fuse.py --malloc default``). :func:`keep_freed_memory` tells glibc to serve
large blocks from the heap and to keep what is freed (no ``mmap`` threshold, no trimming), so the
process reuses its pages. The process's peak memory is unchanged; it is simply not handed back
before the command exits. Only :func:`tiltlog.cli.main` calls it: a library import never changes
the allocator of the program that imports it. Elsewhere (not glibc) it does nothing.
"""

from __future__ import annotations

import ctypes
import sys

__all__ = ["keep_freed_memory"]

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
        libc.gnu_get_libc_version        # glibc only: musl's mallopt is a no-op stub
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_MAX, 0)) and bool(mallopt(_M_TRIM_THRESHOLD, _TRIM_NEVER))
