"""EXR files through OpenImageIO: every part's header and channels as float32 arrays, size checks before
allocating, atomic writes (a temporary file in the destination folder, then a rename), header attributes, and
whether an existing frame is complete. Channel conventions are in :mod:`rays_vfx.io.layout`, frames ready to
render in :mod:`rays_vfx.io.flat`, pixel-value checks in :mod:`rays_vfx.io.values`."""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenEXR
import OpenImageIO as oiio

from rays_vfx.errors import InputError, MissingFileError, OutputError
from rays_vfx.io.limits import WORKING_SET_FACTOR, memory_budget_mb
from rays_vfx.io.paths import atomic_output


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


@dataclass(frozen=True)
class FilmWindow:
    """The display window (the film back) in pixels, and the data window's origin relative to it."""

    width_px: int
    height_px: int
    data_x_px: int = 0
    data_y_px: int = 0
    #: Where the display window starts (OpenEXR's displayWindow min; usually 0, 0).
    display_x_px: int = 0
    display_y_px: int = 0


def film_window(spec: oiio.ImageSpec) -> FilmWindow:
    """The film window of a part's header: its display window and where its data window starts within it."""
    return FilmWindow(
        spec.full_width, spec.full_height, spec.x - spec.full_x, spec.y - spec.full_y, spec.full_x, spec.full_y
    )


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


def write_parts(
    out_path: Path,
    specs: Sequence[oiio.ImageSpec],
    pixels: Sequence[np.ndarray],
    *,
    like: Path | None = None,
    attributes: Mapping[str, str | float | int | tuple] | None = None,
) -> None:
    """Write a (multi-part) EXR atomically (:func:`atomic_output`). With ``like`` (the EXR the specs were read
    from) and the ``attributes`` set on them, a file whose channels are all half or float is written by the
    OpenEXR library itself (:func:`_write_like_source`), else by OpenImageIO."""
    with atomic_output(out_path) as tmp:
        if like is not None and _write_like_source(tmp, like, specs, pixels, attributes or {}):
            return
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


#: Channel formats the OpenEXR binding writes from numpy arrays of these types.
_NUMPY_TYPES = {"half": np.float16, "float": np.float32}
#: Header entries the OpenEXR library derives from the parts it writes.
_DERIVED = frozenset({"channels", "chunkCount", "version", "name"})


def _write_like_source(
    tmp: Path,
    source: Path,
    specs: Sequence[oiio.ImageSpec],
    pixels: Sequence[np.ndarray],
    attributes: Mapping[str, str | float | int | tuple],
) -> bool:
    """Write ``pixels`` into the layout of the EXR ``source`` (its parts, channels and their half/float types,
    windows, tiling, compression and every other header entry), with ``attributes`` added, through the OpenEXR
    Python binding (on every core once :func:`rays_vfx.io.limits.apply_process_limits` ran); False (nothing
    written) where a part is not flat or a channel is neither half nor float or is subsampled.

    OpenImageIO converts a float buffer to a file that mixes half colour and float depth about three times
    slower than the OpenEXR library writes it (1080p RGBA half + Z float, zip: 250 against 75 ms here), and a
    frame's write shares the two cores with the next frame's render."""
    try:
        headers = OpenEXR.File(str(source), header_only=True).parts
    except Exception:  # noqa: BLE001 (the binding raises plain exceptions; OpenImageIO reads such files)
        return False
    if len(headers) != len(specs) or any(spec.deep for spec in specs):
        return False
    parts = []
    for part, spec, values in zip(headers, specs, pixels, strict=True):
        sampled = {c.name: (c.xSampling, c.ySampling) for c in part.header.get("channels", [])}
        names = list(spec.channelnames)
        types = [_NUMPY_TYPES.get(str(spec.channelformat(k))) for k in range(len(names))]
        if sorted(sampled) != sorted(names) or None in types or set(sampled.values()) != {(1, 1)}:
            return False
        header = {key: value for key, value in part.header.items() if key not in _DERIVED}
        header |= _exr_attributes(attributes, header)
        channels = {
            name: np.ascontiguousarray(values[:, :, k]).astype(kind)
            for k, (name, kind) in enumerate(zip(names, types, strict=True))
        }
        parts.append(OpenEXR.Part(header, channels, part.name() or ""))
    OpenEXR.File(parts).write(str(tmp))
    return True


def _exr_attributes(attributes: Mapping[str, str | float | int | tuple], header: Mapping) -> dict:
    """``attributes`` as OpenImageIO writes them into an EXR header: ``oiio:`` entries are not written, and
    ``oiio:ColorSpace`` becomes the ``colorInteropID`` OpenImageIO gives that colourspace unless the header has
    one already."""
    written = {
        key: tuple(float(v) for v in value) if isinstance(value, tuple) else value
        for key, value in attributes.items()
        if not key.startswith("oiio:")
    }
    space = attributes.get("oiio:ColorSpace")
    if isinstance(space, str) and "colorInteropID" not in header:
        interop = _color_config().get_color_interop_id(space)
        if interop:
            written["colorInteropID"] = interop
    return written


@functools.cache
def _color_config() -> oiio.ColorConfig:
    return oiio.ColorConfig()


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
    path: Path | str,
    rgba: np.ndarray,
    z: np.ndarray,
    attributes: Mapping[str, str | float | int],
    film: FilmWindow | None = None,
) -> None:
    """Write a new flat EXR: R G B A as half, Z as float (inf where nothing was seen), zip, atomically, with the
    ``attributes`` as OpenImageIO would write them; ``film`` places the pixels (their data window's origin in the
    display window) and gives the display window (None: both are the pixels' own)."""
    write_rgba_z_views(path, {"": (rgba, z, film)}, attributes)


def write_rgba_z_views(
    path: Path | str,
    views: Mapping[str, tuple[np.ndarray, np.ndarray, FilmWindow | None]],
    attributes: Mapping[str, str | float | int],
) -> None:
    """:func:`write_rgba_z` of one image, or of a stereo frame's views as a part each (named for its view, with
    its ``view`` attribute, as OpenEXR's multi-view multi-part files are): view → (rgba, z, film)."""
    parts = []
    for view, (rgba, z, film) in views.items():
        height, width = z.shape
        film = film or FilmWindow(width, height)
        x, y = film.display_x_px + film.data_x_px, film.display_y_px + film.data_y_px
        display = (
            film.display_x_px,
            film.display_y_px,
            film.display_x_px + film.width_px - 1,
            film.display_y_px + film.height_px - 1,
        )
        header = {
            "compression": OpenEXR.ZIP_COMPRESSION,
            "type": OpenEXR.scanlineimage,
            "dataWindow": (np.array([x, y], np.int32), np.array([x + width - 1, y + height - 1], np.int32)),
            "displayWindow": (np.array(display[:2], np.int32), np.array(display[2:], np.int32)),
        }
        header |= _exr_attributes(attributes, {}) | ({"view": view} if view else {})
        channels = {name: np.ascontiguousarray(rgba[..., k]).astype(np.float16) for k, name in enumerate("RGBA")}
        channels["Z"] = np.ascontiguousarray(z, dtype=np.float32)
        parts.append(OpenEXR.Part(header, channels, view))
    with atomic_output(Path(path)) as tmp:
        OpenEXR.File(parts).write(str(tmp))
