"""Output paths: inputs are never written, temporaries have exact names.

* :func:`refuse_overwriting_inputs`: an output that is an input of the same job (the same file after symlinks
  and normalisation, or the same inode through a hard link) is refused before anything is read.
* :func:`temporary_path`: the hidden name a frame is written under before it is renamed into place,
  ``.<stem>.tmp<pid><suffix>`` (the suffix picks the writer), shortened to ``.rays-<sha1>.tmp<pid><suffix>``
  where the full name would pass the file system's name limit.
* :func:`remove_stale_temporaries`: temporaries of ``target`` whose writing process is gone, found by exact name.
* :func:`atomic_output`: every file is written under its temporary and renamed into place.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from collections.abc import Iterable, Iterator
from pathlib import Path

from rays_vfx.errors import InputError, OutputError

#: Longest file name most file systems take (ext4, XFS, APFS, NTFS: 255 bytes).
NAME_MAX_BYTES = 255


def _identity(path: Path) -> tuple[str, tuple[int, int] | None]:
    real = os.path.realpath(path)
    try:
        stat = os.stat(real)
        return real, (stat.st_dev, stat.st_ino)
    except OSError:
        return real, None


def refuse_overwriting_inputs(inputs: Iterable[Path | str], outputs: Iterable[Path | str]) -> None:
    """Raise InputError if any output is one of the inputs (same real path, or same device and inode)."""
    paths: dict[str, Path] = {}
    inodes: dict[tuple[int, int], Path] = {}
    for source in inputs:
        real, inode = _identity(Path(source))
        paths[real] = Path(source)
        if inode is not None:
            inodes[inode] = Path(source)
    for target in outputs:
        real, inode = _identity(Path(target))
        source = paths.get(real) or (inodes.get(inode) if inode is not None else None)
        if source is not None:
            raise InputError(
                f"output {target} is the input {source}: rays_vfx never writes over its inputs (choose another -o)"
            )


def _temporary_prefix(target: Path) -> tuple[str, str]:
    """(prefix, suffix) of ``target``'s temporary names: prefix + pid digits + suffix."""
    prefix = f".{target.stem}.tmp"
    if len(f"{prefix}{2**22}{target.suffix}".encode()) > NAME_MAX_BYTES:
        prefix = f".rays-{hashlib.sha1(target.name.encode()).hexdigest()[:16]}.tmp"
    return prefix, target.suffix


def temporary_path(target: Path, pid: int | None = None) -> Path:
    """The hidden temporary ``target`` is written under by process ``pid`` (default: this one)."""
    prefix, suffix = _temporary_prefix(target)
    return target.with_name(f"{prefix}{os.getpid() if pid is None else pid}{suffix}")


def remove_stale_temporaries(target: Path) -> list[Path]:
    """Delete temporaries a killed writer left beside ``target`` (their process is gone); returns them."""
    prefix, suffix = _temporary_prefix(target)
    removed: list[Path] = []
    try:
        entries = list(os.scandir(target.parent))
    except OSError:
        return removed
    for entry in entries:
        name = entry.name
        if not (name.startswith(prefix) and name.endswith(suffix)):
            continue
        pid = name[len(prefix) : len(name) - len(suffix)]
        if pid.isdigit() and not Path(f"/proc/{pid}").exists():
            Path(entry.path).unlink(missing_ok=True)
            removed.append(Path(entry.path))
    return removed


@contextlib.contextmanager
def atomic_output(out_path: Path) -> Iterator[Path]:
    """The one way a file is written: the temporary path to write ``out_path`` under (in its folder, made if
    missing), moved into place when the block ends and removed if it fails. A failed write inside the block (an
    OSError: a read-only folder, a full disk; or the OpenEXR binding's RuntimeError) is an OutputError naming
    ``out_path`` (exit 4)."""
    try:
        out_path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OutputError(f"{out_path}: cannot create the output folder: {error.strerror or error}") from None
    tmp = temporary_path(out_path)
    try:
        try:
            yield tmp
        except (OSError, RuntimeError) as error:
            reason = error.strerror if isinstance(error, OSError) and error.strerror else error
            raise OutputError(f"{out_path}: write failed: {reason}") from None
        try:
            os.replace(tmp, out_path)
        except OSError as error:
            raise OutputError(f"{out_path}: cannot move the finished frame into place: {error.strerror}") from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)


def write_text_atomically(target: Path, text: str) -> None:
    """Write a text file through :func:`atomic_output`."""
    with atomic_output(target) as tmp:
        tmp.write_text(text)
