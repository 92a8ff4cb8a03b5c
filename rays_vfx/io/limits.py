"""Limits: the memory budget and the deep-sample cap (environment variables, checked when read), and the
process-wide settings the command line and the executors apply when they start. Importing rays_vfx changes
nothing outside it; :func:`apply_process_limits` does, on purpose, once.

Environment:

* ``RAYS_MEMORY_BUDGET_MB`` (default 8192): memory a job may plan to use, MiB, 256 … 16 777 216. Rendering a
  frame holds about :data:`WORKING_SET_FACTOR` times its decoded float32 size (layers, pyramids, FFT buffers;
  measured at 4K: 1.8 GiB for a 141 MiB RGBA frame). OpenImageIO refuses headers declaring more than half of it.
* ``RAYS_MAX_DEEP_SAMPLES`` (default 60 000 000): most samples one deep frame may hold (about 40 bytes each).
* ``RAYS_BANK_CACHE_MB`` (default 1024): DPSF banks kept on disk for the next task (0: none; see
  :mod:`rays_vfx.dpsf.cache`).
"""

from __future__ import annotations

import os

from rays_vfx.compute.memory import retain_freed_memory
from rays_vfx.errors import InputError

WORKING_SET_FACTOR = 14
_BUDGET = ("RAYS_MEMORY_BUDGET_MB", 8192, 256, 1 << 24)
_DEEP = ("RAYS_MAX_DEEP_SAMPLES", 60_000_000, 1, 1 << 40)
_BANKS = ("RAYS_BANK_CACHE_MB", 1024, 0, 1 << 24)
_CACHE = ("RAYS_CACHE_MB", 2048, 0, 1 << 24)
#: Each in-memory cache's share of $RAYS_CACHE_MB.
_CACHE_SHARES = {"banks": 1 / 8, "spectra": 1 / 2, "results": 3 / 8}


def _whole_number(variable: str, default: int, low: int, high: int) -> int:
    text = os.environ.get(variable, "").strip()
    if not text:
        return default
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"environment variable {variable}={text!r}: expected a whole number") from None
    if not (low <= value <= high) or value != int(value):
        raise InputError(f"environment variable {variable}={text!r}: expected a whole number in [{low}, {high}]")
    return int(value)


def cache_share_bytes(name: str) -> int:
    """The budget of the process's in-memory cache ``name`` ("banks", "spectra" or "results"): its share of
    $RAYS_CACHE_MB, checked (0 turns caching off)."""
    return int(_whole_number(*_CACHE) * 2**20 * _CACHE_SHARES[name])


def memory_budget_mb() -> int:
    """$RAYS_MEMORY_BUDGET_MB, checked."""
    return _whole_number(*_BUDGET)


def max_deep_samples() -> int:
    """$RAYS_MAX_DEEP_SAMPLES, checked."""
    return _whole_number(*_DEEP)


def bank_cache_mb() -> int:
    """$RAYS_BANK_CACHE_MB, checked: the DPSF banks kept on disk (0: none)."""
    return _whole_number(*_BANKS)


def check_environment() -> None:
    """Read every environment variable rays_vfx uses, so a bad one fails before any work."""
    memory_budget_mb()
    max_deep_samples()
    bank_cache_mb()
    cache_share_bytes("banks")


def apply_process_limits() -> None:
    """What the command line and each executor's worker set for the whole process, at start:

    * OpenImageIO's limits, in code so the environment cannot loosen them (reliability_anchors.md §0.2): image
      size half the memory budget, 32768 px per side, 512 channels, and no fallback readers (a file is read by
      the reader its name and magic choose, or not at all);
    * freed memory stays in the heap (:func:`rays_vfx.compute.memory.retain_freed_memory`);
    * the OpenEXR library compresses a frame's chunks on every core (its binding starts with none: a 1080p
      frame's write, 135 → 75 ms here).
    """
    import OpenEXR
    import OpenImageIO as oiio

    OpenEXR.set_global_thread_count(os.cpu_count() or 1)

    oiio.attribute("limits:imagesize_MB", memory_budget_mb() // 2)
    oiio.attribute("limits:resolution", 32768)
    oiio.attribute("limits:channels", 512)
    oiio.attribute("try_all_readers", 0)
    retain_freed_memory()
