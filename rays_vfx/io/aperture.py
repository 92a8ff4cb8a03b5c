"""Aperture images (``--aperture-image``, ``rays:lens:bokehKernel``): any image OpenImageIO reads (EXR, PNG,
TIFF…), grey or colour, as the pupil's transmission spanning the pupil's diameter. Values are taken as they are
stored (a mask is 0 and 1 in any encoding) and scaled so the brightest is 1; three or more channels give a
colour aperture (per-channel bokeh)."""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from rays_vfx.errors import InputError, MissingFileError
from rays_vfx.io.exr import library_error

#: Largest aperture image accepted, pixels per side.
MAX_SIDE_PX = 4096


def read_aperture(path: Path | str) -> tuple[np.ndarray, str]:
    """(transmission (h, w) or (h, w, 3) in [0, 1], read-only; a name carrying the file's content hash)."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"{path}: no such aperture image")
    stat = path.stat()
    return _read(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=4)
def _read(path: str, _mtime: int, _size: int) -> tuple[np.ndarray, str]:
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise InputError(f"{path}: cannot be read as an aperture image: {library_error(oiio)}")
    try:
        spec = inp.spec()
        if spec.deep or max(spec.width, spec.height) > MAX_SIDE_PX or min(spec.width, spec.height) < 2:
            raise InputError(f"{path}: an aperture image must be flat, 2 to {MAX_SIDE_PX} px per side")
        pixels = inp.read_image(0, 0, 0, spec.nchannels, "float")
        if pixels is None:
            raise InputError(f"{path}: damaged aperture image: {library_error(inp)}")
    finally:
        inp.close()
    data = np.asarray(pixels, dtype=np.float64).reshape(spec.height, spec.width, spec.nchannels)
    data = data[..., :3] if spec.nchannels >= 3 else data[..., 0]
    if not np.isfinite(data).all() or data.min() < 0 or data.max() <= 0:
        raise InputError(f"{path}: an aperture image needs finite, non-negative values, not all zero")
    data = data / data.max()
    data.flags.writeable = False
    digest = hashlib.sha1(data.tobytes()).hexdigest()[:12]
    return data, f"{Path(path).name} (sha1 {digest})"
