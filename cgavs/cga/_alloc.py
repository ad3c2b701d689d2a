"""Opt-in tuning of glibc's allocator for big-batch numpy work.

Every straight-line kernel creates many temporaries of ``8 * batch`` bytes. With glibc's
defaults, blocks above the (dynamic) mmap threshold are returned to the OS when freed and
page-faulted in again on the next call; for 100k-item batches that costs as much as the
arithmetic. ``tune_allocator()`` raises the mmap and trim thresholds (the equivalent of
``MALLOC_MMAP_THRESHOLD_`` / ``MALLOC_TRIM_THRESHOLD_``) so freed blocks are reused. It is a
process-wide setting, so the library never calls it by itself; an application (or the
benchmark) may. On non-glibc platforms it does nothing and returns ``False``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


def tune_allocator(mmap_threshold: int = 32 * 2**20, trim_threshold: int = 512 * 2**20) -> bool:
    """Raise glibc's mmap/trim thresholds (bytes); ``True`` if both settings were accepted."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    ok1 = mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold))
    ok2 = mallopt(_M_TRIM_THRESHOLD, int(trim_threshold))
    return bool(ok1 and ok2)
