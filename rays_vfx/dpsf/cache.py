"""DPSF banks already built, kept by value: in memory for the frames of a job (bounded by bytes, see
:mod:`rays_vfx.compute.cache`), and on disk for the next job, so the tasks of a shot on a farm share their banks.

Both are keyed by the same value: the optics' identity (every field, by value), the film width and the plane
diopters. On disk the key also holds the code's identity (:func:`rays_vfx.io.hashing.code_identity`), so a
bank built by other code is not found. Each bank is one ``.npz`` file in ``<user cache>/banks``
(:func:`rays_vfx.compute.precompile.user_cache_folder`), written under a temporary name and renamed (several tasks on
one machine may write at once; the last rename wins, and every one holds the same bank), carrying a SHA-1 of its
arrays: a file that fails the check, or cannot be read, is rebuilt and written again. The folder is held to
``$RAYS_BANK_CACHE_MB`` (default 1024; 0 turns the disk cache off), the least recently used files going first.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import logging
import os
import zipfile
from collections.abc import Callable, Hashable
from pathlib import Path

import numpy as np

from rays_vfx.compute.cache import ByteCache
from rays_vfx.compute.precompile import user_cache_folder
from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.errors import OutputError
from rays_vfx.io.hashing import code_identity
from rays_vfx.io.limits import bank_cache_mb
from rays_vfx.io.paths import atomic_output

LOG = logging.getLogger("rays_vfx")
#: The layout of a bank file; a change to it names new files.
FORMAT = "rays_vfx.bank.1"


class DiskBanks:
    """Banks as files in ``folder``, at most ``budget_bytes`` of them."""

    def __init__(self, folder: Path, budget_bytes: int) -> None:
        self.folder = folder
        self.budget_bytes = budget_bytes
        self.reads = 0

    @classmethod
    def from_environment(cls) -> DiskBanks | None:
        """The user's bank folder with ``$RAYS_BANK_CACHE_MB`` (None where it is 0)."""
        budget = bank_cache_mb() * 2**20
        return cls(user_cache_folder() / "banks", budget) if budget else None

    def path(self, key: Hashable) -> Path:
        digest = hashlib.sha256(repr((FORMAT, _code(), key)).encode()).hexdigest()
        return self.folder / f"{digest[:40]}.npz"

    def load(self, key: Hashable) -> DpsfBank | None:
        """The bank stored under ``key``, or None: not there, unreadable or failing its check (logged)."""
        path = self.path(key)
        try:
            with np.load(path, allow_pickle=False) as stored:
                arrays = {name: stored[name] for name in stored.files}
            os.utime(path)  # recently used
        except FileNotFoundError:
            return None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
            LOG.warning(f"{path}: stored DPSF bank unreadable ({error}); building it again")
            return None
        try:
            bank = _bank(arrays)
        except (KeyError, ValueError, TypeError) as error:
            LOG.warning(f"{path}: stored DPSF bank fails its check ({error}); building it again")
            return None
        self.reads += 1
        return bank

    def save(self, key: Hashable, bank: DpsfBank) -> None:
        """Store ``bank`` under ``key`` (a folder that cannot be written is skipped: logged at debug level), then
        hold the folder to its budget."""
        path = self.path(key)
        arrays = _arrays(bank)
        try:
            with atomic_output(path) as tmp, open(tmp, "wb") as out:
                np.savez(out, **arrays)
        except OutputError as error:
            LOG.debug(f"DPSF bank not kept on disk: {error}")
            return
        self._prune(keep=path)

    def _prune(self, keep: Path) -> None:
        """Remove the least recently used bank files until the folder is within budget (``keep`` stays)."""
        try:
            entries = [
                (e.stat().st_mtime_ns, e.stat().st_size, Path(e.path))
                for e in os.scandir(self.folder)
                if e.name.endswith(".npz") and e.is_file()
            ]
        except OSError:
            return
        held = sum(size for _, size, _ in entries)
        for _, size, path in sorted(entries):
            if held <= self.budget_bytes:
                break
            if path != keep:
                with contextlib.suppress(OSError):  # (another task may have removed it)
                    path.unlink()
                held -= size


@functools.cache
def _code() -> str:
    return code_identity()


def _arrays(bank: DpsfBank) -> dict[str, np.ndarray]:
    """A bank as named arrays, with the SHA-1 of them all under ``checksum``."""
    meta = np.array(
        [
            bank.focus_diopters,
            np.nan if bank.pixel_pitch_rad is None else bank.pixel_pitch_rad,
            np.nan if bank.pupil_diameter_mm is None else bank.pupil_diameter_mm,
        ],
        np.float64,
    )
    arrays = {"diopters": np.asarray(bank.diopters, np.float64), "meta": meta, "method": np.array(bank.method)}
    arrays |= {f"kernel{k}": np.ascontiguousarray(kernel) for k, kernel in enumerate(bank.kernels)}
    return arrays | {"checksum": np.array(_checksum(arrays))}


def _checksum(arrays: dict[str, np.ndarray]) -> str:
    digest = hashlib.sha1()
    for name in sorted(arrays):
        digest.update(f"{name}:{arrays[name].dtype.str}:{arrays[name].shape}".encode())
        digest.update(np.ascontiguousarray(arrays[name]).tobytes())
    return digest.hexdigest()


def _bank(arrays: dict[str, np.ndarray]) -> DpsfBank:
    """The bank the arrays hold; ValueError if their checksum does not match them."""
    checksum = str(arrays.pop("checksum"))
    if checksum != _checksum(arrays):
        raise ValueError("checksum mismatch")
    diopters = arrays["diopters"]
    focus, pitch, pupil = (float(v) for v in arrays["meta"])
    kernels = tuple(arrays[f"kernel{k}"] for k in range(len(diopters)))
    return DpsfBank(
        diopters=diopters,
        kernels=kernels,
        focus_diopters=focus,
        method=str(arrays["method"]),
        pixel_pitch_rad=None if np.isnan(pitch) else pitch,
        pupil_diameter_mm=None if np.isnan(pupil) else pupil,
    )


class BankCache(ByteCache):
    """Banks by (optics identity, width, plane diopters), in memory and, where ``disk`` is given, on disk;
    ``builds`` counts the banks built, ``disk.reads`` those read back."""

    def __init__(self, budget_bytes: int = 256 * 2**20, disk: DiskBanks | None = None) -> None:
        super().__init__(budget_bytes)
        self.builds = 0
        self.disk = disk

    def bank(self, identity: Hashable, width: int, diopters: np.ndarray, build: Callable[[], DpsfBank]) -> DpsfBank:
        key = (identity, width, diopters.tobytes())

        def from_disk_or_built() -> DpsfBank:
            stored = self.disk.load(key) if self.disk is not None else None
            if stored is not None:
                return stored
            self.builds += 1
            bank = build()
            if self.disk is not None:
                self.disk.save(key, bank)
            return bank

        return self.get(key, from_disk_or_built)
