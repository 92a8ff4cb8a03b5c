"""Content hashes of input files (resume and node identities)."""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from rays_vfx.errors import MissingFileError


def file_sha1(path: Path | str) -> str:
    """SHA-1 of a file's bytes; a missing file is an error naming it."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"{path}: no such input frame")
    stat = path.stat()
    return _sha1(str(path.resolve()), stat.st_mtime_ns, stat.st_size, stat.st_ino)


@functools.lru_cache(maxsize=64)
def _sha1(path: str, _mtime: int, _size: int, _inode: int) -> str:
    """The digest, cached while the file's time, size and inode stay the same (the hash of a frame is asked
    for by resume, by the read-ahead and by the read)."""
    digest = hashlib.sha1()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


@functools.cache
def code_identity() -> str:
    """SHA-1 over rays_vfx's own source and data files (names and bytes, built-in nodes and USD schemas
    included): any change to the code that computes pixels changes it, whatever the version number says."""
    from rays_vfx import __version__

    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha1(__version__.encode())
    files = {p.resolve(): p for p in root.rglob("*") if p.suffix in (".py", ".json", ".usda") and p.is_file()}
    for real in sorted(files, key=lambda r: str(files[r].relative_to(root))):
        digest.update(str(files[real].relative_to(root)).encode())
        digest.update(real.read_bytes())
    return digest.hexdigest()
