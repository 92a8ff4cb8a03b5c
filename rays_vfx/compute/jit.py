"""numba's side of the compiled passes: a pass's dispatcher, compiled serial and without the GIL, its code cached
in the user's cache folder (:func:`~rays_vfx.compute.precompile.cache_folder`); the seconds spent in numba's
compiler; stop signals held back while it runs. Imported on a pass's first call that the native module
(:mod:`.native`) does not answer, or where passes are compiled.

Passes are compiled serial: :func:`~rays_vfx.compute.threads.by_rows` shares a window's rows among the cores on
threads. Serial code compiles three to four times faster than numba's ``parallel=True`` (whose parfor passes cost
0.3-1 s a kernel).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numba
from numba.core import caching, event, types
from numba.core.compiler_lock import global_compiler_lock
from numba.core.registry import CPUDispatcher
from numba.extending import typeof_impl

from rays_vfx.compute.passes import CompiledPass
from rays_vfx.compute.precompile import cache_folder

#: Stop signals that arrived while the main thread compiled, raised as it leaves the compiler.
_DEFERRED_STOPS: list[int] = []


def defer_stop(signum: int) -> bool:
    """Whether a stop signal arriving now (on the main thread) must wait until numba's compiler is left: raised
    inside it (its callbacks from LLVM cannot pass an exception on) the stop is lost and the pass left without
    code, a broken render. If so it is raised as the compiler is left (:class:`_StopAfterCompiling`)."""
    if not global_compiler_lock.is_locked():  # (held by this thread)
        return False
    _DEFERRED_STOPS.append(signum)
    return True


class _StopAfterCompiling(event.Listener):
    """Raises a stop that :func:`defer_stop` held back, on the main thread, as it leaves numba's compiler."""

    def on_start(self, _event: event.Event) -> None:
        pass

    def on_end(self, _event: event.Event) -> None:
        if _DEFERRED_STOPS and threading.current_thread() is threading.main_thread():
            if not global_compiler_lock.is_locked():  # the outermost compile is over
                raise KeyboardInterrupt(f"signal {_DEFERRED_STOPS.pop()}")


event.register("numba:compiler_lock", _StopAfterCompiling())


class _CompilerTime(event.Listener):
    """Seconds spent inside numba's compiler (compiling, or loading a pass from the cache), every thread's."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._local = threading.local()

    def on_start(self, _event: event.Event) -> None:
        depth = getattr(self._local, "depth", 0)
        if depth == 0:
            self._local.start = time.perf_counter()
        self._local.depth = depth + 1

    def on_end(self, _event: event.Event) -> None:
        self._local.depth -= 1
        if self._local.depth == 0:
            self.seconds += time.perf_counter() - self._local.start


COMPILER_TIME = _CompilerTime()
event.register("numba:compiler_lock", COMPILER_TIME)


class _UserCacheLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
    """numba's cache locator for rays_vfx's own passes only: the folder of :func:`cache_folder`."""

    def __init__(self, py_func: Callable, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = str(cache_folder() / self.get_suitable_cache_subpath(py_file))

    def get_cache_path(self) -> str:
        return self._cache_path

    @classmethod
    def from_function(cls, py_func: Callable, py_file: str):
        locator = cls(py_func, py_file)
        try:
            locator.ensure_cache_path()
        except OSError:  # nowhere writable: numba then compiles in each process
            return None
        return locator


class _UserCacheImpl(caching.CompileResultCacheImpl):
    _locator_classes = [_UserCacheLocator]


class _UserCache(caching.FunctionCache):
    _impl_class = _UserCacheImpl


def dispatcher(function: Callable) -> CPUDispatcher:
    """numba.njit of ``function`` (serial, without the GIL), its code cached on disk in :func:`cache_folder`, or,
    where that is not writable, compiled afresh in each process."""
    compiled = numba.njit(nogil=True)(function)
    try:
        compiled._cache = _UserCache(function)  # what cache=True does, with our locator
    except RuntimeError:  # numba: "cannot cache function ...: no locator available"
        pass
    return compiled


def is_cached(compiled: CompiledPass) -> bool:
    """Whether the cache holds every declared signature of ``compiled`` (or there is no cache to fill)."""
    cache = compiled.dispatcher._cache
    if not isinstance(cache, _UserCache):
        return True
    held = {key[0] for key in cache._cache_file._load_index()}  # empty where the source changed
    return all(arguments in held for arguments in compiled.signatures())


@typeof_impl.register(CompiledPass)
def _typeof_pass(value: CompiledPass, _context) -> types.Dispatcher:
    """A pass called from another pass's compiled code is its dispatcher there."""
    return types.Dispatcher(value.dispatcher)
