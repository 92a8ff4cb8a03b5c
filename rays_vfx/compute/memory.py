"""Process memory behaviour for frame-sized buffers.

glibc serves allocations above its mmap threshold (at most 32 MiB) with fresh ``mmap`` pages and returns them to
the kernel on free, so every 1080p RGBA float32 temporary (33 MB) is page-faulted in again. On the virtual
machines measured here that costs 5-15 ms per buffer and, when transparent huge pages are compacted, 0.3-0.5 s
at random (benchmarks/bench_defocus.py: the median 1080p frame takes 0.28 s with it, 0.33 s without, and the
0.6-0.8 s outliers are gone).
:func:`retain_freed_memory` keeps freed memory in the process heap for reuse instead.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
_INT_MAX = 2**31 - 1


def retain_freed_memory() -> bool:
    """Ask glibc malloc to serve every allocation from the heap (no per-allocation mmap) and never trim freed
    memory back to the kernel. Peak memory is unchanged; freed memory is reused rather than released. Returns
    whether it took effect (False off glibc). Called by the CLI, the benchmarks and Dask workers; a library
    embedding rays_vfx may call it at start-up."""
    if not sys.platform.startswith("linux"):
        return False
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError):  # not glibc (musl has no mallopt)
        return False
    return bool(mallopt(_M_MMAP_MAX, 0)) and bool(mallopt(_M_TRIM_THRESHOLD, _INT_MAX))
