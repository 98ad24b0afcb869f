"""Giving freed heap memory back to the operating system (peak RSS of long runs).

glibc's malloc keeps what a program frees for reuse inside its heap, where it still counts
as resident: after a 4 h session the dropped iSAM2 Bayes tree (~250 MB of small blocks) stays
in the process's RSS, and the plots' allocations then come on top of it. `malloc_trim(0)`
returns every free page of the heap. Elsewhere than glibc (musl, macOS) it is a no-op.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
from functools import cache


@cache
def _malloc_trim():
    name = ctypes.util.find_library("c")
    if not name:
        return None
    try:
        fn = ctypes.CDLL(name).malloc_trim
    except (OSError, AttributeError):  # not glibc
        return None
    fn.argtypes = [ctypes.c_size_t]
    fn.restype = ctypes.c_int
    return fn


def release_freed_memory() -> bool:
    """Collect garbage, then hand the heap's free pages back; True when the allocator could
    (glibc), False where there is no such call."""
    gc.collect()
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True
