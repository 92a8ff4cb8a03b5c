"""The compiled passes built ahead of time: one extension module, compiled by numba's AOT compiler (``numba.pycc``)
from the same sources and declared argument types as the JIT's, kept in the user's cache folder and imported
without numba.

A warm one-frame task otherwise spends most of its start-up in numba: importing it (0.2 s), its typing and
lowering registries, loaded with the first cached pass (0.2 s, scipy.linalg among them), and the cached passes
themselves (0.1-0.3 s). The module loads in 1-3 ms, its checksum checked (docs/performance.md has the figures).

* **Same code.** Each declared signature of each pass (:data:`rays_vfx.compute.passes.PASSES`) is exported with the
  return type numba's JIT infers for it; the passes it calls are compiled in. The exported functions release the
  GIL, as the JIT's do (``nogil``), so threads share them; code is for the build machine's CPU, as the JIT's is.
  Frames are the same to the bit (tests/renderer/test_native.py).
* **Same types, or numba.** A pass runs native code only for arguments whose types (dtype, dimensions, layout,
  writability) equal a declared signature's, as numba's dispatcher would type them; anything else goes to numba's
  JIT, which compiles it as before (an extension function does not check what it is given).
* **Found by name.** The module's name hashes the passes' sources, numba, numpy, Python and the CPU
  (:func:`module_name`), so an upgrade or another machine sharing the cache folder never loads a stale module.
  A manifest beside it, written last, lists each pass's exports and their argument types, and the module's
  checksum, checked before it is loaded (a damaged library can crash the process that loads it).
* **Built in the background.** The first render on a machine compiles the JIT's cache; a later one whose cache is
  warm starts :func:`build` in a process of its own, at the lowest priority and left running when the command
  ends (20-30 s of one core). ``python -m rays_vfx.compute.native`` builds it at once (a farm machine image's
  last step). Where it cannot be built (no C compiler, no setuptools) a marker says so, and numba's JIT serves.
* ``$RAYS_NATIVE=0`` neither loads nor builds it.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import json
import logging
import os
import platform
import shutil
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from rays_vfx.compute import precompile

LOG = logging.getLogger("rays_vfx")

#: A build older than this (seconds) without a module is taken for dead, and may be started again.
BUILD_STALE_S = 900
#: Native modules kept in the folder (for other versions of the code, other CPUs sharing it), the newest.
MODULES_KEPT = 8
#: Seconds this process spent loading the native module (for the debug log's breakdown), once loaded.
LOADED_S: list[float] = []
_LOADING = threading.Lock()
_FUNCTIONS: list[dict[str, dict[tuple, Callable]]] = []


def enabled() -> bool:
    """Whether the native module is used and built at all (``$RAYS_NATIVE`` is not 0)."""
    return os.environ.get("RAYS_NATIVE") != "0"


def native_folder() -> Path:
    """Where native modules are kept (in :func:`~rays_vfx.compute.precompile.user_cache_folder`)."""
    return precompile.user_cache_folder() / "native"


def _cpu() -> str:
    """This machine's CPU: model and features (Linux: /proc/cpuinfo's first processor), found without LLVM."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return f"{platform.machine()} {platform.processor()}"
    first = lines[: lines.index("")] if "" in lines else lines
    return " ".join(line for line in first if line.startswith(("vendor_id", "model", "flags", "Features", "CPU")))


def module_name() -> str:
    """The native module's name for this code, numba, numpy, Python and CPU (and numba's CPU settings)."""
    target = [os.environ.get(name, "") for name in ("NUMBA_CPU_NAME", "NUMBA_CPU_FEATURES")]  # (the JIT's too)
    identity = f"{precompile.code_digest()} {np.__version__} {sys.implementation.cache_tag} {_cpu()} {target}"
    return f"rays_passes_{hashlib.sha1(identity.encode()).hexdigest()[:16]}"


def _manifest(name: str) -> Path:
    return native_folder() / f"{name}.json"


def argument_types(args: Sequence[object]) -> tuple:
    """The arguments' types as numba's dispatcher types them, as hashable tags (:func:`_tag`'s for the declared)."""
    return tuple(map(_type_of, args))


def _type_of(value: object) -> object:
    if isinstance(value, np.ndarray):
        flags = value.flags
        layout = "C" if flags.c_contiguous else "F" if flags.f_contiguous else "A"  # numba's map_layout
        return value.dtype.str, value.ndim, layout, flags.writeable and flags.aligned
    if isinstance(value, bool):
        return "|b1"
    if isinstance(value, int):
        return "<i8"
    if isinstance(value, float):
        return "<f8"
    if isinstance(value, np.generic):
        return value.dtype.str
    if isinstance(value, tuple):
        return ("tuple", *map(_type_of, value))
    return type(value).__qualname__  # (never declared)


def functions() -> dict[str, dict[tuple, Callable]]:
    """Each pass's native functions ("module:function" → {argument types → function}), loaded on first use; empty
    where there is no module for this code and machine (or ``$RAYS_NATIVE`` is 0)."""
    if not _FUNCTIONS:
        with _LOADING:
            if not _FUNCTIONS:
                start = time.perf_counter()
                _FUNCTIONS.append(_load(module_name()) if enabled() else {})
                if _FUNCTIONS[0]:
                    LOADED_S.append(time.perf_counter() - start)
    return _FUNCTIONS[0]


def _load(name: str) -> dict[str, dict[tuple, Callable]]:
    try:
        manifest = json.loads(_manifest(name).read_text())
        path = native_folder() / manifest["file"]
        expected, exports = manifest["sha256"], manifest["passes"]
    except (OSError, ValueError, KeyError, TypeError):  # none yet, or not one this code wrote
        return {}
    try:
        intact = hashlib.sha256(path.read_bytes()).hexdigest() == expected
    except OSError:
        intact = False
    if not intact:  # (removed or damaged since it was built: loading a cut library can crash the process)
        LOG.debug(f"native passes not loaded ({path} is missing or fails its checksum); numba compiles them")
        return {}
    loader = importlib.machinery.ExtensionFileLoader(name, str(path))
    try:
        module = importlib.util.module_from_spec(importlib.util.spec_from_loader(name, loader))
        loader.exec_module(module)
    except ImportError as error:
        LOG.debug(f"native passes not loaded ({error}); numba compiles them")
        return {}
    return {
        pass_name: {_as_key(types): getattr(module, export) for export, types in by_pass}
        for pass_name, by_pass in exports.items()
    }


def _as_key(tag: object) -> object:
    """A manifest's tag (JSON) as :func:`_type_of` gives it."""
    if isinstance(tag, str):
        return tag
    if isinstance(tag, dict):
        return tuple(tag["array"])
    return tuple(map(_as_key, tag))


def _tag(numba_type) -> object:
    """A numba argument type as JSON: an array {"array": [dtype, ndim, layout, writable]}, a tuple ["tuple", ...],
    a scalar its dtype."""
    from numba.core import types
    from numba.np import numpy_support

    if isinstance(numba_type, types.Array):
        dtype = numpy_support.as_dtype(numba_type.dtype).str
        return {"array": [dtype, numba_type.ndim, numba_type.layout, numba_type.mutable and numba_type.aligned]}
    if isinstance(numba_type, types.BaseTuple):
        return ["tuple", *map(_tag, numba_type)]
    return numpy_support.as_dtype(numba_type).str


@contextmanager
def _compiling_as_the_jit_does() -> Iterator[None]:
    """numba.pycc compiled as numba's JIT compiles, while the module builds: its exported wrappers release the GIL,
    as ``nogil`` makes the JIT's (numba.core.compiler.Flags.release_gil; pycc's hold it), and its code is for this
    CPU's model and features, the JIT's target (pycc gives the model alone, whose features a virtual machine may
    not have: illegal instructions)."""
    import numba.pycc.compiler as pycc_compiler
    from numba.core.codegen import AOTCPUCodegen

    flags = pycc_compiler.Flags

    class GilReleasingFlags(flags):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            self.release_gil = True

    features = AOTCPUCodegen._customize_tm_features
    pycc_compiler.Flags = GilReleasingFlags
    AOTCPUCodegen._customize_tm_features = AOTCPUCodegen._get_host_cpu_features
    try:
        yield
    finally:
        pycc_compiler.Flags = flags
        AOTCPUCodegen._customize_tm_features = features


def build() -> Path:
    """Build the native module for this code and machine into :func:`native_folder` (its manifest's path): every
    declared signature of every pass, compiled for this CPU. Written to a temporary folder and renamed, the
    manifest last, so a process that finds the manifest finds the module whole."""
    import warnings

    from rays_vfx.compute import passes

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba.pycc's pending deprecation
        from numba.pycc import CC
    passes.import_declaring_modules()
    name = module_name()
    folder = native_folder()
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder, prefix=".build-") as scratch:
        module = CC(name)
        module.output_dir = scratch
        module.target_cpu = "host"  # (numba's name for this CPU, $NUMBA_CPU_NAME honoured, as its JIT does)
        exports: dict[str, list] = {}
        for compiled in passes.PASSES:
            for index, arguments in enumerate(compiled.signatures()):
                compiled.dispatcher.compile(arguments)  # (from numba's cache, or compiled): the return type
                signature = compiled.dispatcher.overloads[arguments].signature
                export = f"{compiled.function.__module__.replace('.', '_')}__{compiled.function.__name__}__{index}"
                module.export(export, signature)(compiled.function)
                exports.setdefault(compiled.name, []).append([export, list(map(_tag, arguments))])
        with _compiling_as_the_jit_does():
            module.compile()
        built = next(Path(scratch).glob(f"{name}.*"))
        digest = hashlib.sha256(built.read_bytes()).hexdigest()
        os.replace(built, folder / built.name)
        manifest = Path(scratch) / "manifest.json"
        manifest.write_text(json.dumps({"file": built.name, "sha256": digest, "passes": exports}))
        os.replace(manifest, _manifest(name))
    _prune(folder)
    return _manifest(name)


def _prune(folder: Path) -> None:
    """Keep the :data:`MODULES_KEPT` newest modules in ``folder`` (other versions', other CPUs' sharing it), and
    remove what builds that were killed left."""
    for scratch in folder.glob(".build-*"):
        if time.time() - scratch.stat().st_mtime > BUILD_STALE_S:
            shutil.rmtree(scratch, ignore_errors=True)
    manifests = sorted(folder.glob("rays_passes_*.json"), key=lambda path: path.stat().st_mtime, reverse=True)
    for manifest in manifests[MODULES_KEPT:]:
        for path in folder.glob(f"{manifest.stem}.*"):
            if path != manifest:
                path.unlink(missing_ok=True)
        manifest.unlink(missing_ok=True)  # (last: a module is whole while its manifest is there)


def _build_marker(name: str) -> Path:
    return native_folder() / f"{name}.building"


def build_in_background() -> None:
    """Start :func:`build` in a process of its own, at the lowest priority and left running when this command
    ends, unless the module is there, is being built, or failed to build for this code (or ``$RAYS_NATIVE`` is
    0, or the cache folder is not writable)."""
    if not enabled():
        return
    name = module_name()
    marker = _build_marker(name)
    try:
        if _manifest(name).exists():
            return
        if marker.exists():
            if marker.read_text().startswith("failed") or time.time() - marker.stat().st_mtime < BUILD_STALE_S:
                return
        native_folder().mkdir(parents=True, exist_ok=True)
        marker.write_text(f"building: process {os.getpid()}\n")
    except OSError:
        return
    command = "import os; os.nice(19); from rays_vfx.compute.native import _build_or_mark; _build_or_mark()"
    precompile.spawn_compiler(command, detached=True)


def _build_or_mark() -> None:
    """:func:`build`, run by :func:`build_in_background`; where it fails, the marker stays and says why, and the
    build is not tried again for this code (numba's JIT serves)."""
    marker = _build_marker(module_name())
    try:
        build()
    except Exception as error:  # (no C compiler, no setuptools)
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text(f"failed: {type(error).__name__}: {error}\n")
        return
    marker.unlink(missing_ok=True)


if __name__ == "__main__":
    print(build())
