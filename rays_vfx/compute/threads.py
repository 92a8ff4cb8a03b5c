"""Sharing a pass's work among the cores: a window's rows (:func:`by_rows`) or whole pieces of work
(:func:`side_by_side`), on threads of the process's own pools (made on first use: importing starts no thread).
Passes run without the GIL, so threads share them; inside a piece of work given to a core, passes run serially."""

from __future__ import annotations

import os
import threading
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor

#: Row ranges of fewer pixels than this run on the calling thread: handing them to another costs more.
PARALLEL_MIN_PIXELS = 1 << 16
_POOLS: dict[str, ThreadPoolExecutor] = {}
#: Set in threads whose passes run serially (:func:`side_by_side`'s): by_rows keeps them on the calling thread.
_SERIAL = threading.local()


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def threads() -> int:
    """Threads a pass called on this thread may use (scipy.fft's ``workers``, :func:`by_rows`' bands): one where
    passes run serially (:func:`side_by_side`'s threads, whose cores are already shared out: FFTs there on every
    core cost 5-15 % a frame in threads competing for two cores), else every core."""
    return 1 if getattr(_SERIAL, "on", False) else _cores()


def by_rows(kernel: Callable, rows: int, pixels: int, *args) -> list:
    """Run a compiled row-range pass ``kernel(*args, first, stop)`` over rows [0, ``rows``): on the calling
    thread for fewer than :data:`PARALLEL_MIN_PIXELS` ``pixels``, else one band of rows per core, the calling
    thread taking the first. Returns each band's result (counts to be summed, say)."""
    bands = min(threads(), rows) if pixels >= PARALLEL_MIN_PIXELS else 1
    if bands <= 1:
        return [kernel(*args, 0, rows)]
    bounds = [rows * k // bands for k in range(bands + 1)]
    others = [_pool("rays-rows", _cores() - 1).submit(kernel, *args, bounds[k], bounds[k + 1]) for k in range(1, bands)]
    return [kernel(*args, bounds[0], bounds[1])] + [band.result() for band in others]


def _serial_thread() -> None:
    _SERIAL.on = True


def _pool(name: str, threads: int, initializer: Callable[[], None] | None = None) -> ThreadPoolExecutor:
    """The process's pool of threads called ``name``, made on first use (importing starts no thread)."""
    if name not in _POOLS:
        _POOLS[name] = ThreadPoolExecutor(max_workers=threads, thread_name_prefix=name, initializer=initializer)
    return _POOLS[name]


def side_by_side(
    items: Iterable[tuple[object, Callable[[], object], int]], ahead: int, most_weight: int
) -> Iterator[tuple[object, object]]:
    """(tag, work()) for each (tag, work, weight) of ``items``, in order, the works run one per core at a time
    while the caller takes the next item (its preparation) and uses the results before: at most ``ahead`` works,
    and while more than one, at most ``most_weight`` of their weights (the memory they hold, say), are pending.
    Inside a work, and in the caller while it iterates, passes run serially (:func:`by_rows`), so the cores
    share whole works instead of rows. A work's exception is raised when its result is due."""
    pool = _pool("rays-side", _cores(), _serial_thread)
    pending: deque[tuple[object, Future, int]] = deque()
    held = 0
    was_serial = getattr(_SERIAL, "on", False)
    _SERIAL.on = True
    try:
        for tag, work, weight in items:
            pending.append((tag, pool.submit(work), weight))
            held += weight
            while len(pending) > ahead or (len(pending) > 1 and held > most_weight):
                tag_done, done, weight_done = pending.popleft()
                held -= weight_done
                yield tag_done, done.result()
        while pending:
            tag_done, done, _ = pending.popleft()
            yield tag_done, done.result()
    finally:
        _SERIAL.on = was_serial
        for _, future, _ in pending:
            future.cancel()
