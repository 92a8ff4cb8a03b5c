"""Caches bounded by bytes: least recently used entries go first once the total passes the budget. Thread-safe
(the background writer and Dask's threads share them). DPSF banks, kernel spectra and node results each have
one, shared by every graph run in the process (the command line, ``rays-vfx run`` and Dask workers alike).

``$RAYS_CACHE_MB`` is the budget of all of them together (:func:`rays_vfx.io.limits.cache_share_bytes`).
"""

from __future__ import annotations

import dataclasses
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Any

import numpy as np


def size_of(value: Any, depth: int = 4) -> int:
    """Bytes held by ``value``'s numpy arrays (in dataclasses, mappings and sequences, ``depth`` levels deep),
    plus a small constant per object."""
    if isinstance(value, np.ndarray):
        return int(value.nbytes)
    if depth == 0 or value is None or isinstance(value, str | bytes | int | float | bool):
        return 64
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        items = [getattr(value, f.name) for f in dataclasses.fields(value)]
    elif isinstance(value, dict):
        items = list(value.values())
    elif isinstance(value, list | tuple):
        items = list(value)
    else:
        items = list(getattr(value, "__dict__", {}).values())
    return 64 + sum(size_of(item, depth - 1) for item in items)


class ByteCache:
    """An LRU cache holding at most ``budget_bytes`` (as :func:`size_of` counts them). (Not cachetools' LRUCache
    with ``getsizeof``: it has no generations, the entries a frame did not reuse dropped after it.)"""

    def __init__(self, budget_bytes: int) -> None:
        self.budget_bytes = budget_bytes
        self._entries: OrderedDict[Hashable, tuple[Any, int]] = OrderedDict()
        self._lock = threading.RLock()
        self._touched: set[Hashable] = set()
        self.held_bytes = 0
        self.misses = 0

    def get(self, key: Hashable, build: Callable[[], Any]) -> Any:
        """The value cached under ``key``, else ``build()`` (cached if it fits)."""
        with self._lock:
            entry = self._entries.get(key)
            if entry is not None:
                self._entries.move_to_end(key)
                self._touched.add(key)
                return entry[0]
        value = build()  # outside the lock: builds of different keys may run side by side
        self.put(key, value)
        return value

    def put(self, key: Hashable, value: Any) -> None:
        size = size_of(value)
        with self._lock:
            self.misses += 1
            if key in self._entries:
                self.held_bytes -= self._entries.pop(key)[1]
            if size > self.budget_bytes:
                return
            self._entries[key] = (value, size)
            self._touched.add(key)
            self.held_bytes += size
            while self.held_bytes > self.budget_bytes:
                _, (_, dropped) = self._entries.popitem(last=False)
                self.held_bytes -= dropped

    def end_generation(self) -> None:
        """Drop the entries not used since the last call (an executor calls it after each frame): what a frame
        reuses from the one before stays, and memory does not grow with the length of a sequence."""
        with self._lock:
            for key in [k for k in self._entries if k not in self._touched]:
                self.held_bytes -= self._entries.pop(key)[1]
            self._touched.clear()

    def __contains__(self, key: Hashable) -> bool:
        with self._lock:
            return key in self._entries

    def __len__(self) -> int:
        with self._lock:
            return len(self._entries)

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()
            self._touched.clear()
            self.held_bytes = 0
