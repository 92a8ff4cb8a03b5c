"""Where a job's time goes: seconds per stage (reading, colour, optics, bank, defocus, writing), summed over its
frames from whichever thread did the work, for the debug log's one-line breakdown."""

from __future__ import annotations

import contextlib
import contextvars
import threading
import time
from collections.abc import Callable, Iterator
from typing import TypeVar

T = TypeVar("T")


class Stopwatch:
    """Seconds per stage, thread-safe."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._lock = threading.Lock()

    def add(self, stage: str, seconds: float) -> None:
        with self._lock:
            self.seconds[stage] = self.seconds.get(stage, 0.0) + seconds

    def line(self) -> str:
        """The stages as one line: "read 0.03 s, bank 0.01 s, …"."""
        with self._lock:
            return ", ".join(f"{stage} {value:.2f} s" for stage, value in self.seconds.items())


_CURRENT: contextvars.ContextVar[Stopwatch | None] = contextvars.ContextVar("rays_vfx_stopwatch", default=None)


@contextlib.contextmanager
def timing(stopwatch: Stopwatch) -> Iterator[Stopwatch]:
    """Work timed inside the block (:func:`timed`) is added to ``stopwatch``."""
    token = _CURRENT.set(stopwatch)
    try:
        yield stopwatch
    finally:
        _CURRENT.reset(token)


def timed(stage: str, work: Callable[[], T]) -> Callable[[], T]:
    """``work``, adding its seconds to the stopwatch current where this is called (on whatever thread it runs);
    ``work`` itself where none is."""
    stopwatch = _CURRENT.get()
    if stopwatch is None:
        return work

    def run() -> T:
        start = time.perf_counter()
        try:
            return work()
        finally:
            stopwatch.add(stage, time.perf_counter() - start)

    return run
