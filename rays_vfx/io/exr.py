"""EXR files through OpenImageIO: every part's header and channels as float32 arrays, size checks before
allocating, atomic writes (a temporary file in the destination folder, then a rename), header attributes, and
whether an existing frame is complete. Channel conventions are in :mod:`rays_vfx.io.layout`, frames ready to
render in :mod:`rays_vfx.io.flat`, pixel-value checks in :mod:`rays_vfx.io.values`."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from rays_vfx.errors import InputError, MissingFileError, OutputError
from rays_vfx.io.limits import WORKING_SET_FACTOR, memory_budget_mb
from rays_vfx.io.paths import temporary_path


@dataclass(eq=False)
class ExrPart:
    """One part (OpenImageIO subimage) of an EXR: its header and all its channels as float32 (H, W, C)."""

    index: int
    name: str
    spec: oiio.ImageSpec
    pixels: np.ndarray | None = None

    @property
    def channel_names(self) -> tuple[str, ...]:
        return tuple(self.spec.channelnames)


def _open(path: Path) -> oiio.ImageInput:
    if not path.is_file():
        raise MissingFileError(f"{path}: no such file")
    try:
        inp = oiio.ImageInput.open(str(path))
    except UnicodeDecodeError:
        raise InputError(f"{path}: damaged header (text fields are not UTF-8)") from None
    if inp is None:
        raise InputError(f"{path}: cannot be read as an image: {library_error(oiio) or 'unknown format'}")
    if inp.format_name() != "openexr":
        inp.close()
        raise InputError(f"{path}: is a {inp.format_name()} file, not OpenEXR")
    return inp


def read_parts(path: Path | str, *, pixels: bool = True) -> list[ExrPart]:
    """Read every part's header and, if ``pixels``, all its channels as float32 (H, W, C)."""
    path = Path(path)
    inp = _open(path)
    try:
        parts = _read_open_parts(inp, path, pixels)
    except UnicodeDecodeError:
        raise InputError(f"{path}: damaged header (text fields are not UTF-8)") from None
    finally:
        inp.close()
    if not parts:
        raise InputError(f"{path}: contains no image parts")
    return parts


def _read_open_parts(inp: oiio.ImageInput, path: Path, pixels: bool) -> list[ExrPart]:
    parts: list[ExrPart] = []
    index = 0
    while inp.seek_subimage(index, 0):
        spec = inp.spec()
        if spec.deep:
            raise InputError(f"{path}: part {index} is deep; flat input expected here")
        name = spec.getattribute("name") or spec.getattribute("oiio:subimagename") or f"part{index}"
        part = ExrPart(index=index, name=str(name), spec=oiio.ImageSpec(spec))
        if pixels:
            _check_budget(path, part)
            data = inp.read_image(index, 0, 0, spec.nchannels, "float")
            if data is None or inp.has_error:
                raise InputError(f"{path}: part '{part.name}' is damaged or truncated: {library_error(inp)}")
            part.pixels = np.ascontiguousarray(
                np.asarray(data, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
            )
        parts.append(part)
        index += 1
    return parts


def library_error(source) -> str:
    """OpenImageIO's pending error (from the module or an ImageInput/ImageOutput) as one line; a damaged file
    can make the message itself undecodable."""
    try:
        message = source.geterror()
    except UnicodeDecodeError:
        return "(the library's message is not valid text: the file is damaged)"
    lines: list[str] = []
    for line in str(message).strip().splitlines():
        if line.strip() and line.strip() not in lines:
            lines.append(line.strip())
    return "; ".join(lines)


def _check_budget(path: Path, part: ExrPart) -> None:
    """Refuse, before allocating, a frame whose render would not fit the memory budget."""
    spec = part.spec
    decoded_mb = spec.width * spec.height * spec.nchannels * 4 / 2**20
    budget = memory_budget_mb()
    if decoded_mb * WORKING_SET_FACTOR > budget:
        raise InputError(
            f"{path}: part '{part.name}' is {spec.width}x{spec.height}x{spec.nchannels}; rendering it needs about "
            f"{decoded_mb * WORKING_SET_FACTOR:.0f} MiB, over the {budget} MiB budget (RAYS_MEMORY_BUDGET_MB)"
        )


def set_attribute(spec: oiio.ImageSpec, key: str, value) -> None:
    """A header attribute: a number, a string, or a tuple of floats (float[n], as ``chromaticities``)."""
    if isinstance(value, tuple):
        spec.attribute(key, oiio.TypeDesc(f"float[{len(value)}]"), tuple(float(v) for v in value))
    else:
        spec.attribute(key, value)


def header_of(path: Path | str, part_name: str | None = None) -> oiio.ImageSpec:
    """The header of an image's part named ``part_name`` (default: the first), flat or deep."""
    inp = _open(Path(path))
    try:
        index = 0
        while inp.seek_subimage(index, 0):
            spec = inp.spec()
            name = spec.getattribute("name") or spec.getattribute("oiio:subimagename") or f"part{index}"
            if part_name in (None, str(name)):
                return oiio.ImageSpec(spec)
            index += 1
        return oiio.ImageSpec(inp.spec(0, 0))
    finally:
        inp.close()


def write_parts(out_path: Path, specs: Sequence[oiio.ImageSpec], pixels: Sequence[np.ndarray]) -> None:
    """Write a (multi-part) EXR atomically: temporary file in the destination folder (made if missing), then
    rename."""
    try:
        out_path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OutputError(f"{out_path}: cannot create the output folder: {error.strerror}") from None
    tmp = temporary_path(out_path)
    try:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None:
            raise OutputError(f"{out_path}: cannot create an image writer: {library_error(oiio)}")
        ok = out.open(str(tmp), list(specs)) if len(specs) > 1 else out.open(str(tmp), specs[0])
        for index, (spec, data) in enumerate(zip(specs, pixels, strict=True)):
            if index > 0:
                ok = ok and out.open(str(tmp), spec, "AppendSubimage")
            ok = ok and out.write_image(np.ascontiguousarray(data, dtype=np.float32))
        ok = out.close() and ok
        if not ok:
            raise OutputError(f"{out_path}: write failed: {library_error(out) or library_error(oiio)}")
        try:
            os.replace(tmp, out_path)
        except OSError as error:
            raise OutputError(f"{out_path}: cannot move the finished frame into place: {error.strerror}") from None
    finally:
        if tmp.exists():
            tmp.unlink()


def is_complete(path: Path | str) -> bool:
    """Whether an existing image opens and every part's pixels decode (a frame truncated after it was written,
    by a failed copy or a full disk elsewhere, does not)."""
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        oiio.geterror()
        return False
    try:
        index = 0
        while inp.seek_subimage(index, 0):
            spec = inp.spec()
            data = inp.read_native_deep_image(index, 0) if spec.deep else inp.read_image(index, 0, 0, -1, "half")
            if data is None or inp.has_error:
                inp.geterror()
                return False
            index += 1
        return index > 0
    finally:
        inp.close()


def recorded_attribute(path: Path | str, name: str) -> str | None:
    """A header attribute of an existing image of any format OpenImageIO reads (None if absent or unreadable)."""
    path = Path(path)
    if not path.is_file():
        return None
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        oiio.geterror()  # clear it: an unreadable old output is simply rendered again
        return None
    try:
        value = inp.spec().getattribute(name)
        return None if value is None else str(value)
    finally:
        inp.close()


def write_rgba_z(
    path: Path | str, rgba: np.ndarray, z: np.ndarray, attributes: Mapping[str, str | float | int]
) -> None:
    """Write a new flat EXR: R G B A as half, Z as float (inf where nothing was seen), atomically."""
    height, width = z.shape
    spec = oiio.ImageSpec(width, height, 5, oiio.HALF)
    spec.channelnames = ("R", "G", "B", "A", "Z")
    spec.channelformats = (oiio.HALF,) * 4 + (oiio.FLOAT,)
    spec.attribute("compression", "zip")
    for key, value in attributes.items():
        set_attribute(spec, key, value)
    write_parts(Path(path), [spec], [np.concatenate([rgba, z[..., None]], axis=-1)])
