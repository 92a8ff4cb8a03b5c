"""Compiling a frame's passes from a command's first moment, before numba and the renderer are imported.

On a fresh cache a render's first frame waits for numba to compile the passes it calls, and a second process
shares that work (:func:`rays_vfx.compute.passes.compiling_ahead`). Started as the command starts instead of at the
first frame, that process is about 0.9 s further on when the frame begins (960×540: the first frame waits
3.04 s more than a warm one, 3.24 s when the process starts with the frame; medians of four interleaved
pairs). Whether to start it is decided without importing numba: a marker in the cache folder, named for the
numba installation, the Python version and the bytes of the passes' sources, says that the cache held every
pass a frame calls when that was last checked (9 ms to find). This module imports nothing heavy.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parents[1]
#: The sources of every compiled pass (a change to any of them names a new marker and a new native module).
SOURCES = ("compute", "renderer", "io/deep.py", "io/deep_decode.py")
#: The process started by :func:`start_early` until :func:`rays_vfx.compute.passes.compiling_ahead` adopts it.
_EARLY: list[subprocess.Popen] = []


def user_cache_folder() -> Path:
    """rays_vfx's folder in the user's cache: ``$RAYS_CACHE_DIR``, else ``$XDG_CACHE_HOME/rays_vfx`` or
    ``~/.cache/rays_vfx``; never inside the installed package (which ``pip uninstall`` would leave cluttered)."""
    explicit = os.environ.get("RAYS_CACHE_DIR")
    if explicit:
        return Path(explicit)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "rays_vfx"


def cache_folder() -> Path:
    """Where compiled passes are kept (in :func:`user_cache_folder`)."""
    return user_cache_folder() / "numba"


@functools.cache
def code_digest() -> str:
    """A digest of the passes' sources (:data:`SOURCES`), the numba installation and the Python version: what
    compiled code was compiled from (numba is not imported)."""
    numba = Path(importlib.util.find_spec("numba").origin)  # type: ignore[arg-type,union-attr] (not imported)
    digest = hashlib.sha1(f"{numba} {numba.stat().st_mtime_ns} {sys.version}".encode())  # (an upgrade rewrites it)
    for name in SOURCES:
        for path in sorted((_PACKAGE / name).rglob("*.py")) if (_PACKAGE / name).is_dir() else [_PACKAGE / name]:
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def frame_passes_marker() -> Path:
    """The file whose presence says the cache holds every pass a frame calls, for this code and numba."""
    return cache_folder() / f"frame-passes-{code_digest()}"


def enabled() -> bool:
    """Whether passes are compiled ahead at all (``$RAYS_COMPILE_AHEAD`` is not 0)."""
    return os.environ.get("RAYS_COMPILE_AHEAD") != "0"


def start_early() -> subprocess.Popen | None:
    """Start compiling the passes a frame calls in a second process, unless the marker says the cache holds
    them (or compiling ahead is off, or there is no cache folder to fill). The process is adopted by the
    sequence's :func:`~rays_vfx.compute.passes.compiling_ahead`, or stopped by :func:`stop_early`."""
    if not enabled() or _EARLY:
        return None
    try:
        if frame_passes_marker().exists():
            return None
        cache_folder().mkdir(parents=True, exist_ok=True)
    except OSError:  # nowhere writable: numba then compiles in each process
        return None
    command = (
        "from rays_vfx.renderer.composite import FRAME_CALL_ORDER; from rays_vfx.compute.passes import compile_cold; "
        "compile_cold(FRAME_CALL_ORDER)"
    )
    _EARLY.append(spawn_compiler(command))
    return _EARLY[-1]


def spawn_compiler(command: str, *args: str, detached: bool = False) -> subprocess.Popen:
    """A second Python process running ``command`` (with ``args``) that imports this package as this one does;
    ``detached``, in a session of its own (a stop sent to this command's process group does not reach it)."""
    env = dict(
        os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(_PACKAGE.parent), os.environ.get("PYTHONPATH")]))
    )
    return subprocess.Popen(
        [sys.executable, "-c", command, *args],
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=detached,
    )


def mark_warm() -> None:
    """Leave the marker that the cache holds every pass a frame calls (nowhere writable: none)."""
    try:
        frame_passes_marker().touch()
    except OSError:
        pass


def take_early() -> subprocess.Popen | None:
    """The process :func:`start_early` started, handed over (None if none)."""
    return _EARLY.pop() if _EARLY else None


def stop_early() -> None:
    """Stop the process :func:`start_early` started, if nothing adopted it (a command that failed first)."""
    process = take_early()
    if process is not None:
        if process.poll() is None:
            process.terminate()
        process.wait()
