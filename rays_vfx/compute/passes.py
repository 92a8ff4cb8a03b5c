"""Compiled per-pixel passes (they live beside their callers: the renderer's planes, layers, fill and convolution,
the deep EXR decoder's byte passes), declared here with the argument types they are compiled for.

Each pass replaces a chain of whole-array numpy/OpenCV operations (one trip through memory each) by a single
pass over the window. Arithmetic is float32 and in the same order as the array expressions documented with each
function, so results agree with them to the last bit or to rounding.

Passes run serial, over a range of rows, and without the GIL; :func:`~rays_vfx.compute.threads.by_rows` shares a
window's rows among the cores on threads, and :func:`~rays_vfx.compute.threads.side_by_side` shares whole pieces
of work (a frame's depth intervals) among them where rows alone leave a core idle. A pass's code is, in order of
preference, the native module built ahead of time (:mod:`.native`: no numba in the process), or numba's JIT
(:mod:`.jit`), its code cached in the user's cache folder, so only the first run on a machine pays for
compiling, and it pays about half: :func:`compiling_ahead` has a second process compile the passes from a frame's
last backwards while the render compiles from its first (docs/performance.md says how long). Importing this
module imports no numba and starts no thread or process.
"""

from __future__ import annotations

import importlib
import subprocess
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from rays_vfx.compute import native
from rays_vfx.compute.precompile import SOURCES, enabled, mark_warm, spawn_compiler, take_early

#: Smallest coverage divided by (premultiplied colour over a vanishing alpha is left at zero weight).
EPS = np.float32(1e-6)
_ONE = np.float32(1)
_ZERO = np.float32(0)
_QUARTER = np.float32(0.25)


class CompiledPass:
    """A compiled pass: its Python source and the argument types it is compiled for (numba signature strings,
    "(f4[:, ::1], i8)"; none for a pass only other passes call). A call runs the native module's code where it
    holds the arguments' types (:func:`rays_vfx.compute.native.functions`), else numba's (made on first use)."""

    def __init__(self, function: Callable, argument_types: tuple[str, ...]) -> None:
        self.function = function
        self.argument_types = argument_types
        self.__doc__ = function.__doc__
        self._dispatcher = None
        self._native: dict[tuple, Callable] | None = None

    @property
    def name(self) -> str:
        return f"{self.function.__module__}:{self.function.__name__}"

    @property
    def dispatcher(self):
        """numba's dispatcher for this pass (numba imported on first use)."""
        if self._dispatcher is None:
            with _MAKING:
                if self._dispatcher is None:
                    from rays_vfx.compute import jit

                    self._dispatcher = jit.dispatcher(self.function)
        return self._dispatcher

    def __call__(self, *args):
        by_type = self._native
        if by_type is None:
            by_type = self._native = native.functions().get(self.name, {})
        if by_type:
            run = by_type.get(native.argument_types(args))
            if run is not None:
                return run(*args)
        return self.dispatcher(*args)

    def is_cached(self) -> bool:
        """Whether numba's cache holds every declared signature for this source (or there is no cache to fill)."""
        from rays_vfx.compute import jit

        return jit.is_cached(self)

    def signatures(self) -> list[tuple]:
        """The declared argument types as numba types: a first call with such arguments looks up this key."""
        from numba.core import sigutils

        return [sigutils.normalize_signature(types)[0] for types in self.argument_types]

    def compile(self) -> None:
        for arguments in self.signatures():
            self.dispatcher.compile(arguments)


#: Every compiled pass that declares its argument types, in the order their modules define them.
PASSES: list[CompiledPass] = []
_MAKING = threading.RLock()  # (a pass typed inside another pass's compile makes its dispatcher there)


def compiled_pass(*argument_types: str) -> Callable[[Callable], CompiledPass]:
    """Declare a compiled pass, with the argument types it is compiled for (numba signature strings), so that
    :func:`compiling_ahead` can compile it before its first call and :mod:`.native` can build it ahead of time."""

    def declare(function: Callable) -> CompiledPass:
        compiled = CompiledPass(function, argument_types)
        if argument_types:
            PASSES.append(compiled)
        return compiled

    return declare


def load_compiled_code() -> None:
    """Load the native module, and import numba's JIT where that lacks a pass declared so far (or there is none):
    a command does so with its modules, while stop signals are held, not at a frame's first call."""
    built = native.functions()
    if any(compiled.name not in built for compiled in PASSES):
        importlib.import_module("rays_vfx.compute.jit")


def import_declaring_modules() -> None:
    """Import every module that declares a pass (those of :data:`rays_vfx.compute.precompile.SOURCES`)."""
    package = Path(__file__).resolve().parents[1]
    for source in SOURCES:
        path = package / source
        for file in sorted(path.rglob("*.py")) if path.is_dir() else [path]:
            parts = file.relative_to(package.parent).with_suffix("").parts
            importlib.import_module(".".join(parts[:-1] if parts[-1] == "__init__" else parts))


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
        built = native.functions()  # (numba is not imported to look for what the native module holds)
        _CACHED.update(name for name in unseen if name in built or by_name[name].is_cached())  # found once
        cold = [name for name in unseen if name not in _CACHED]
        if unseen and not cold and not built and all(name in by_name for name in call_order):
            mark_warm()  # (once a process: later sequences, a Dask worker's frames, find nothing unseen)
            native.build_in_background()  # (from numba's cache, now warm)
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
