"""FFT sizes shared by the wave-optics PSFs and the renderer's convolutions, and the PSFs' FFT threads (the renderer's:
rays_vfx.compute.threads.threads)."""

from __future__ import annotations

import os

#: FFT worker threads (all cores available to this process).
FFT_WORKERS = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def next_smooth_size(n: int) -> int:
    """Smallest m ≥ n whose prime factors are 2, 3, 5 and 7 (the fastest FFT sizes measured here)."""
    m = max(int(n), 1)
    while True:
        r = m
        for p in (2, 3, 5, 7):
            while r % p == 0:
                r //= p
        if r == 1:
            return m
        m += 1
