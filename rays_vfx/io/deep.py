"""Deep EXR input: every sample along each pixel's ray (colour, alpha, Z and ZBack), as flat numpy arrays.

OpenImageIO opens and validates the file and names its channels (the same detection and overrides as flat
input). The samples themselves are taken through the OpenEXR Python binding, which returns each channel as
per-pixel arrays: OpenImageIO's Python DeepData reads one value per call (about 0.4 µs each, 14 s for a 1080p
frame at 3 samples per pixel), too slow for frames.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenEXR
import OpenImageIO as oiio

from rays_vfx.errors import InputError, MissingFileError
from rays_vfx.io.exr import FAR_DEPTH_THRESHOLD, library_error

#: Most samples a deep frame may hold ($RAYS_MAX_DEEP_SAMPLES): about 40 bytes each while rendering.
MAX_DEEP_SAMPLES = int(os.environ.get("RAYS_MAX_DEEP_SAMPLES", "60000000"))


@dataclass(eq=False)
class DeepFrame:
    """Samples of a deep frame: pixel index (row-major), premultiplied RGBA (N, 4), front and back depth (N,)."""

    path: Path
    height: int
    width: int
    pixel: np.ndarray
    rgba: np.ndarray
    z: np.ndarray
    zback: np.ndarray

    @property
    def samples_per_pixel(self) -> float:
        return len(self.pixel) / (self.height * self.width)


def is_deep(path: Path | str) -> bool:
    """Whether the file's first part is deep (False for unreadable files: the flat reader reports those)."""
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        library_error(oiio)
        return False
    try:
        return bool(inp.spec().deep)
    finally:
        inp.close()


def read_deep(path: Path | str, *, depth_unit_m: float = 1.0) -> DeepFrame:
    """Read a deep EXR's R G B A Z (ZBack optional) samples; depth in metres, far samples dropped."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"{path}: no such file")
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise InputError(f"{path}: cannot be read as an image: {library_error(oiio)}")
    spec = inp.spec()
    inp.close()
    if not spec.deep:
        raise InputError(f"{path}: is not a deep image")
    names = list(spec.channelnames)
    for needed in ("R", "G", "B", "A", "Z"):
        if needed not in names:
            raise InputError(f"{path}: deep image lacks channel {needed}; channels: {names}")
    try:
        part = OpenEXR.File(str(path)).parts[0]
        channels = part.channels
        rgba_cells = channels["RGBA"].pixels if "RGBA" in channels else None
        z_cells = channels["Z"].pixels
        zback_cells = channels["ZBack"].pixels if "ZBack" in channels else z_cells
    except Exception as error:  # the binding raises plain exceptions for damaged files
        raise InputError(f"{path}: damaged or truncated deep image: {error}") from None
    height, width = z_cells.shape
    counts = np.fromiter((len(c) for c in z_cells.ravel()), dtype=np.int64, count=height * width)
    total = int(counts.sum())
    if total > MAX_DEEP_SAMPLES:
        raise InputError(
            f"{path}: {total} deep samples, more than the {MAX_DEEP_SAMPLES} allowed (RAYS_MAX_DEEP_SAMPLES)"
        )
    if rgba_cells is None:
        raise InputError(f"{path}: deep colour channels must be R G B A")
    pixel = np.repeat(np.arange(height * width), counts)
    if total == 0:
        raise InputError(f"{path}: deep image has no samples")
    rgba = np.concatenate([np.asarray(c, np.float32).reshape(-1, 4) for c in rgba_cells.ravel()])
    z = np.concatenate([np.asarray(c, np.float32) for c in z_cells.ravel()])
    zback = np.concatenate([np.asarray(c, np.float32) for c in zback_cells.ravel()])
    bad = ~np.isfinite(z) | (z <= 0) | ~np.isfinite(rgba).all(axis=1)
    if bad.any():
        raise InputError(f"{path}: {int(bad.sum())} deep sample(s) have NaN, infinite colour or non-positive depth")
    keep = z < FAR_DEPTH_THRESHOLD
    zback = np.maximum(zback, z)
    return DeepFrame(path, height, width, pixel[keep], rgba[keep], z[keep] * np.float32(depth_unit_m),
                     np.minimum(zback[keep], FAR_DEPTH_THRESHOLD) * np.float32(depth_unit_m))  # fmt: skip


def write_deep(path: Path | str, height: int, width: int, samples: list[list[tuple[float, ...]]]) -> Path:
    """Write a deep EXR from per-pixel sample tuples (R, G, B, A, Z, ZBack), row-major (for tests and tools)."""
    rgba = np.empty((height, width), dtype=object)
    z = np.empty((height, width), dtype=object)
    zback = np.empty((height, width), dtype=object)
    for index, pixel_samples in enumerate(samples):
        data = np.asarray(pixel_samples, dtype=np.float32).reshape(-1, 6)
        y, x = divmod(index, width)
        rgba[y, x], z[y, x], zback[y, x] = data[:, :4].copy(), data[:, 4].copy(), data[:, 5].copy()
    header = {"compression": OpenEXR.ZIPS_COMPRESSION, "type": OpenEXR.deepscanline}
    OpenEXR.File(header, {"RGBA": rgba, "Z": z, "ZBack": zback}).write(str(path))
    return Path(path)
