"""Hand freed heap pages back to the OS between navigator runs (glibc's malloc_trim).

Why: a torch step allocates and frees many small tensors on the worker thread; glibc keeps the
freed pages in its arenas, and the navigator's RSS rose in allocator-sized steps over a 2,000
episode soak (docs/RESULTS.md). Trimming after each run returns them. A no-op where the C library
has no malloc_trim (musl, macOS).
"""

from __future__ import annotations

import ctypes
import ctypes.util

_libc_name = ctypes.util.find_library("c")
_trim = getattr(ctypes.CDLL(_libc_name), "malloc_trim", None) if _libc_name else None


def release_freed_memory() -> bool:
    """Return freed heap memory to the OS; True when the C library could."""
    if _trim is None:
        return False
    _trim(0)
    return True
