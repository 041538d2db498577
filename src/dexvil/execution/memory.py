"""Keep freed memory in the process: glibc's malloc otherwise hands large blocks back to the kernel.

A training step allocates and frees tens of MB of activations; by default glibc
serves blocks above its mmap threshold with fresh mmaps and trims the heap, so
every step page-faults its buffers in again and spends much of the step in the
kernel. With mmap off and trimming off the memory is reused (`benchmarks/bench_train.py`
measures the gain).
PyTorch has no caching allocator on CPU, and jemalloc/tcmalloc would need
LD_PRELOAD before start, so dexvil sets glibc's own two knobs (`mallopt`).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4  # <malloc.h>
_NEVER_TRIM = 2**31 - 1  # bytes free at the heap top before it is trimmed: 2 GiB, the most an int holds


@functools.cache
def keep_freed_memory() -> bool:
    """Stop glibc from returning freed memory to the kernel (once per process); False where it is not glibc."""
    name = ctypes.util.find_library("c")
    try:
        mallopt = ctypes.CDLL(name).mallopt
    except (OSError, AttributeError, TypeError):  # not glibc (macOS, musl without mallopt, Windows)
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(_M_MMAP_MAX, 0)) and bool(mallopt(_M_TRIM_THRESHOLD, _NEVER_TRIM))
