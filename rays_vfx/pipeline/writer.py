"""Overlapping output with compute: a frame's write runs on a background thread while the next frame renders.

EXR compression, OCIO display transforms and the OpenImageIO write release the GIL, so on two cores writing
frame N beside rendering frame N+1 hides most of the write (measured with benchmarks/bench_rack_focus.py). At
most one write is in flight: submitting the next waits for the previous one, so memory stays one frame deep and a
failed write is raised (with its file named by the writer) before anything else is written. Writes stay atomic
(temporary file, then rename), so an interrupted run leaves no partial frame.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from types import TracebackType

from rays_vfx.pipeline.stopwatch import timed

#: A function that performs a frame's write: now (:func:`run_now`) or later (:meth:`BackgroundWriter.submit`).
Deliver = Callable[[Callable[[], object]], None]


def run_now(write: Callable[[], object]) -> None:
    """Perform ``write`` at once, on the calling thread."""
    write()


_DELIVER: contextvars.ContextVar[Deliver] = contextvars.ContextVar("rays_vfx_deliver", default=run_now)


def deliver(write: Callable[[], object]) -> None:
    """Perform a Write node's ``write`` the way the running executor chose (now, unless inside
    :func:`delivering`)."""
    _DELIVER.get()(timed("writing", write))


@contextlib.contextmanager
def delivering(how: Deliver) -> Iterator[None]:
    """Writes inside the block go through ``how`` (a :class:`BackgroundWriter`'s ``submit``, say)."""
    token = _DELIVER.set(how)
    try:
        yield
    finally:
        _DELIVER.reset(token)


class BackgroundWriter:
    """Run writes one at a time on a worker thread; use as a context manager, which waits for the last write."""

    def __init__(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="rays-writer")
        self._pending: Future | None = None

    def submit(self, write: Callable[[], object]) -> None:
        """Wait for the write in flight (raising its error), then start ``write``."""
        self.wait()
        self._pending = self._pool.submit(write)

    def wait(self) -> None:
        """Wait for the write in flight, raising its error."""
        pending, self._pending = self._pending, None
        if pending is not None:
            pending.result()

    def __enter__(self) -> BackgroundWriter:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, traceback: TracebackType | None
    ) -> None:
        try:
            if kind is None:
                self.wait()
            elif self._pending is not None:
                self._pending.exception()  # let the write in flight finish (it is atomic), keep the first error
        finally:
            self._pool.shutdown(wait=True)
