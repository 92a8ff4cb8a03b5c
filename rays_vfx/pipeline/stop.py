"""Stopping a run: SIGINT and SIGTERM (a farm stopping the job) unwind like Ctrl-C, so temporary files are
removed on the way out. The command line installs the handler (:func:`install`); commands and executors call
:func:`check` where a library may have swallowed the interrupt; :func:`held` keeps both signals pending while a
block runs (imports that cannot be interrupted cleanly). While numba compiles on the main thread a stop waits
for the compiler to be left (:func:`rays_vfx.compute.jit.defer_stop`). This module imports nothing of rays_vfx.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator

#: The signals that stopped the run, if any (checked after blocks that may swallow the interrupt).
_STOPPED: list[int] = []


def install() -> None:
    """Handle SIGINT and SIGTERM as a stop from now on (on the main thread only; elsewhere nothing)."""
    if threading.current_thread() is threading.main_thread():
        _STOPPED.clear()
        signal.signal(signal.SIGTERM, _stop)
        signal.signal(signal.SIGINT, _stop)


def _stop(signum: int, _frame) -> None:
    _STOPPED.append(signum)
    defer = getattr(sys.modules.get("rays_vfx.compute.jit"), "defer_stop", None)  # (not imported: nothing compiles)
    if defer is not None and defer(signum):
        return
    raise KeyboardInterrupt(f"signal {signum}")


def stopped() -> None:
    """The stop is being reported and the process ends: a further stop signal, or one numba's compiler held back
    (:func:`rays_vfx.compute.jit.defer_stop`), must not raise again as it does (a KeyboardInterrupt that escapes
    the command ends it by SIGINT, not with its exit code)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    deferred = getattr(sys.modules.get("rays_vfx.compute.jit"), "_DEFERRED_STOPS", None)
    if deferred is not None:
        deferred.clear()


def check() -> None:
    """Raise KeyboardInterrupt if a stop signal arrived and something swallowed it."""
    if _STOPPED:
        raise KeyboardInterrupt(f"signal {_STOPPED[0]}")


@contextlib.contextmanager
def held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM (pending, not lost) while the block runs; they are delivered when it ends."""
    signals = {signal.SIGINT, signal.SIGTERM}
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, signals)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
