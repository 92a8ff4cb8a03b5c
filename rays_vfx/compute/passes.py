"""Compiling per-pixel passes with numba (the passes live beside their callers: the renderer's planes, layers,
fill and convolution, the deep EXR decoder's byte passes).

Each pass replaces a chain of whole-array numpy/OpenCV operations (one trip through memory each) by a single
pass over the window. Arithmetic is float32 and in the same order as the array expressions documented with each
function, so results agree with them to the last bit or to rounding.

Passes are compiled serial, over a range of rows, and without the GIL; :func:`~rays_vfx.compute.threads.by_rows`
shares a window's rows among the cores on threads, and :func:`~rays_vfx.compute.threads.side_by_side` shares whole
pieces of work (a frame's depth intervals) among them where rows alone leave a core idle. Serial code compiles three
to four times faster than numba's ``parallel=True`` (whose parfor passes cost 0.3-1 s a kernel). Compiled code is
cached in the user's cache folder (:func:`~rays_vfx.compute.precompile.cache_folder`), so only the first run on a
machine pays for compiling, and it pays about half: each pass declares the argument types it is compiled for, and
:func:`compiling_ahead` has a second process compile them from a frame's last pass backwards while the render
compiles from its first, so a frame waits for about half (docs/performance.md says how long). Importing this module
starts no thread or process.
"""

from __future__ import annotations

import importlib
import subprocess
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numba
import numpy as np
from numba.core import caching, event, sigutils
from numba.core.compiler_lock import global_compiler_lock
from numba.core.registry import CPUDispatcher

from rays_vfx.compute.precompile import cache_folder, enabled, mark_warm, spawn_compiler, take_early

#: Smallest coverage divided by (premultiplied colour over a vanishing alpha is left at zero weight).
EPS = np.float32(1e-6)
_ONE = np.float32(1)
_ZERO = np.float32(0)
_QUARTER = np.float32(0.25)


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


@dataclass(frozen=True)
class CompiledPass:
    """A compiled pass and the argument types it is compiled for (numba signature strings, "(f4[:, ::1], i8)")."""

    dispatcher: CPUDispatcher
    argument_types: tuple[str, ...]

    @property
    def name(self) -> str:
        return f"{self.dispatcher.py_func.__module__}:{self.dispatcher.py_func.__name__}"

    def is_cached(self) -> bool:
        """Whether the cache holds every declared signature for this source (or there is no cache to fill)."""
        cache = self.dispatcher._cache
        if not isinstance(cache, _UserCache):
            return True
        held = {key[0] for key in cache._cache_file._load_index()}  # empty where the source changed
        return all(arguments in held for arguments in self.signatures())

    def signatures(self) -> list[tuple]:
        """The declared argument types as numba types: a first call with such arguments looks up this key."""
        return [sigutils.normalize_signature(types)[0] for types in self.argument_types]

    def compile(self) -> None:
        for arguments in self.signatures():
            self.dispatcher.compile(arguments)


#: Every compiled pass that declares its argument types, in the order their modules define them.
PASSES: list[CompiledPass] = []


def _compiler(parallel: bool) -> Callable[..., Callable[[Callable], Callable]]:
    """numba.njit with the compiled code cached on disk in :func:`cache_folder`, or, where that is not writable,
    compiled afresh in each process. Called with the argument types the pass is compiled for (numba signature
    strings), so that :func:`compiling_ahead` can compile it before its first call."""

    def declare(*argument_types: str) -> Callable[[Callable], Callable]:
        def compile_function(function: Callable) -> Callable:
            dispatcher = numba.njit(parallel=parallel, nogil=True)(function)
            try:
                dispatcher._cache = _UserCache(function)  # what cache=True does, with our locator
            except RuntimeError:  # numba: "cannot cache function ...: no locator available"
                pass
            if argument_types:
                PASSES.append(CompiledPass(dispatcher, argument_types))
            return dispatcher

        return compile_function

    return declare


_jit_serial = _compiler(parallel=False)


def _declared(names: Sequence[str]) -> dict[str, CompiledPass]:
    """Every declared pass by name, the modules of those ``names`` ("module:function") imported first."""
    for name in names:
        importlib.import_module(name.split(":")[0])
    return {compiled.name: compiled for compiled in PASSES}


def compile_passes(names: Sequence[str]) -> None:
    """Compile (into the cache) the passes named "module:function", in that order."""
    by_name = _declared(names)
    for name in names:
        by_name[name].compile()


def compile_cold(call_order: Sequence[str]) -> None:
    """Compile into the cache those of the passes named in ``call_order`` that it lacks, last called first (the
    render compiles from its first), then leave the marker that the cache holds them all
    (:func:`rays_vfx.compute.precompile.mark_warm`)."""
    by_name = _declared(call_order)
    compile_passes([name for name in reversed(call_order) if not by_name[name].is_cached()])
    mark_warm()


#: Passes found in the cache by :func:`compiling_ahead` in this process, and the one compiling process's lock.
_CACHED: set[str] = set()
_AHEAD = threading.Lock()


@contextmanager
def compiling_ahead(call_order: Sequence[str]) -> Iterator[subprocess.Popen | None]:
    """While the block runs, a second process compiles into the cache those of the passes named in
    ``call_order`` ("module:function", the order a frame first calls them) that it lacks, last called first,
    while this one compiles them as a frame first calls them: on a fresh cache the two meet about half way,
    and the first frame waits for half the compilation. The process the command line started at its first
    moment (:func:`rays_vfx.compute.precompile.start_early`) is this one, where there is one. Passes only some inputs
    call (deep, holdouts) are compiled where they are first called. The process is stopped when the block ends
    (what it finished stays cached). Yields it, or None where the cache holds every such pass (or
    ``$RAYS_COMPILE_AHEAD`` is 0)."""
    process = take_early()
    if process is None:
        by_name = {compiled.name: compiled for compiled in PASSES}
        unseen = [name for name in reversed(call_order) if name in by_name and name not in _CACHED]
        _CACHED.update(name for name in unseen if by_name[name].is_cached())  # found once: not read again
        cold = [name for name in unseen if name not in _CACHED]
        if unseen and not cold and all(name in by_name for name in call_order):
            mark_warm()  # (once a process: later sequences, a Dask worker's frames, find nothing unseen)
        if not cold or not enabled() or not _AHEAD.acquire(blocking=False):
            yield None  # (another sequence of this process, a Dask worker's thread, has one running)
            return
        command = "import sys; from rays_vfx.compute.passes import compile_passes; compile_passes(sys.argv[1:])"
        process = spawn_compiler(command, *cold)
    else:
        _AHEAD.acquire()
    try:
        yield process
    finally:
        if process.poll() is None:
            process.terminate()
        process.wait()
        _AHEAD.release()
