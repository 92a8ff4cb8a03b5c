"""Flat (single- and multi-part) EXR through OpenImageIO: channel detection, typed arrays out, atomic writes.

Channel naming written by real renderers, detected automatically (explicit overrides win):

* bare ``R G B A`` + ``Z`` (OpenEXR convention, most renderers),
* Blender multilayer ``<ViewLayer>.Combined.R … .A`` + ``<ViewLayer>.Depth.Z``,
* Nuke ``rgba.red … rgba.alpha`` + ``depth.Z``,
* ``depth.Z`` or ``Z`` beside ``R G B A``,

in one part or spread over the parts of a multi-part file (OpenImageIO subimages, picked by part name).
EXR colour is premultiplied by alpha (OpenEXR "Interpreting Deep Pixels"/TechnicalIntroduction), and is kept so.
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from rays_vfx.errors import InputError, MissingFileError, OutputError
from rays_vfx.io.limits import WORKING_SET_FACTOR, memory_budget_mb
from rays_vfx.io.paths import temporary_path

#: Depth at or beyond this value (in the file's units) means "nothing there": infinitely far.
FAR_DEPTH_THRESHOLD = 1e9
#: Nearest depth accepted, metres (nothing is in front of a lens by less).
MIN_DEPTH_M = 1e-4

_COLOR_SUFFIXES = (("R", "G", "B", "A"), ("red", "green", "blue", "alpha"), ("r", "g", "b", "a"))
_DEPTH_NAMES = ("Z", "depth.Z", "depth", "Depth.Z", "depth.z")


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
class ChannelRef:
    """A channel located by part index and channel index within that part."""

    part: int
    channel: int
    name: str


@dataclass(frozen=True)
class ChannelLayout:
    """Which channels hold the colour (R, G, B), the alpha (if any) and the depth."""

    color: tuple[ChannelRef, ChannelRef, ChannelRef]
    alpha: ChannelRef | None
    depth: ChannelRef

    def describe(self, part_names: Sequence[str]) -> str:
        def where(ref: ChannelRef) -> str:
            return f"{part_names[ref.part]}:{ref.name}" if len(part_names) > 1 else ref.name

        alpha = where(self.alpha) if self.alpha else "(none: opaque)"
        return f"colour {', '.join(where(c) for c in self.color)}; alpha {alpha}; depth {where(self.depth)}"


@dataclass(eq=False)
class FlatFrame:
    """A flat frame ready to render: premultiplied RGBA (H, W, 4) float32, raw depth (H, W) float32, over the
    colour part's data window.

    Overscan: the camera's film back spans the *display* window; pixels of a larger data window are real image
    beyond it. :attr:`film` gives the display window's size and where the data window starts relative to it, so
    blur sizes (per pixel of the display width) and view directions are those of the camera."""

    path: Path
    parts: list[ExrPart]
    layout: ChannelLayout
    rgba: np.ndarray
    depth_raw: np.ndarray

    @property
    def film(self) -> FilmWindow:
        spec = self.parts[self.layout.color[0].part].spec
        return FilmWindow(spec.full_width, spec.full_height, spec.x - spec.full_x, spec.y - spec.full_y)


@dataclass(frozen=True)
class FilmWindow:
    """The display window (the film back) in pixels, and the data window's origin relative to it."""

    width_px: int
    height_px: int
    data_x_px: int = 0
    data_y_px: int = 0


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


def _part_index(parts: Sequence[ExrPart], name: str | None, path: Path, what: str) -> list[int]:
    if name is None:
        return list(range(len(parts)))
    hits = [p.index for p in parts if p.name == name]
    if not hits:
        raise InputError(f"{path}: no part named '{name}' for {what}; parts: {[p.name for p in parts]}")
    return hits


def find_color_channels(names: Sequence[str], layer: str | None) -> tuple[list[int], int | None] | None:
    """Indices of R, G, B (and A or None) for a layer prefix ('' = bare), or the first layer found."""
    prefixes = [layer] if layer is not None else _color_prefix_candidates(names)
    for prefix in prefixes:
        dot = f"{prefix}." if prefix else ""
        for suffixes in _COLOR_SUFFIXES:
            wanted = [f"{dot}{s}" for s in suffixes]
            if all(w in names for w in wanted[:3]):
                rgb = [names.index(w) for w in wanted[:3]]
                alpha = names.index(wanted[3]) if wanted[3] in names else None
                return rgb, alpha
    return None


def _color_prefix_candidates(names: Sequence[str]) -> list[str]:
    """Layer prefixes that could hold colour, in order of preference: bare, '*.Combined', 'rgba', others."""
    prefixes: list[str] = []
    for name in names:
        prefix = name.rsplit(".", 1)[0] if "." in name else ""
        if prefix not in prefixes:
            prefixes.append(prefix)

    def rank(prefix: str) -> int:
        if prefix == "":
            return 0
        if prefix.endswith("Combined"):
            return 1
        if prefix.lower() in ("rgba", "beauty"):
            return 2
        return 3

    return sorted(prefixes, key=rank)


def find_depth_channel(names: Sequence[str], channel: str | None, color_prefix: str) -> int | None:
    if channel is not None:
        return names.index(channel) if channel in names else None
    view_layer = color_prefix.rsplit(".", 1)[0] if color_prefix.endswith("Combined") else None
    candidates = ([f"{view_layer}.Depth.Z"] if view_layer else []) + list(_DEPTH_NAMES)
    candidates += [n for n in names if re.fullmatch(r".*\.Depth\.Z|.*\.Z", n)]
    for candidate in candidates:
        if candidate in names:
            return names.index(candidate)
    return None


def detect_layout(
    parts: Sequence[ExrPart],
    path: Path,
    *,
    rgba_layer: str | None = None,
    depth_channel: str | None = None,
    rgba_part: str | None = None,
    depth_part: str | None = None,
) -> ChannelLayout:
    """Find the colour, alpha and depth channels. ``rgba_layer`` is a layer prefix ('' for bare R G B A,
    'ViewLayer.Combined', 'rgba'); ``depth_channel`` a full channel name; the part options pick parts by name."""
    color = None
    prefix = ""
    for index in _part_index(parts, rgba_part, path, "colour"):
        names = parts[index].channel_names
        found = find_color_channels(names, rgba_layer)
        if found:
            rgb, alpha = found
            prefix = names[rgb[0]].rsplit(".", 1)[0] if "." in names[rgb[0]] else ""
            color = (index, rgb, alpha)
            break
    if color is None:
        layer = f" layer '{rgba_layer}'" if rgba_layer is not None else ""
        raise InputError(f"{path}: no RGB colour channels{layer} found; channels: {_all_channels(parts)}")
    color_part, rgb, alpha = color

    depth_order = _part_index(parts, depth_part, path, "depth")
    if depth_part is None:  # prefer the colour's own part
        depth_order = [color_part] + [i for i in depth_order if i != color_part]
    depth = None
    for index in depth_order:
        found_depth = find_depth_channel(parts[index].channel_names, depth_channel, prefix)
        if found_depth is not None:
            depth = ChannelRef(index, found_depth, parts[index].channel_names[found_depth])
            break
    if depth is None:
        wanted = f"'{depth_channel}'" if depth_channel else "a depth channel (Z, depth.Z, <layer>.Depth.Z)"
        raise InputError(f"{path}: missing {wanted}; channels: {_all_channels(parts)}")

    spec_c, spec_d = parts[color_part].spec, parts[depth.part].spec
    if (spec_c.width, spec_c.height) != (spec_d.width, spec_d.height):
        raise InputError(
            f"{path}: colour part '{parts[color_part].name}' is {spec_c.width}x{spec_c.height} but depth part "
            f"'{parts[depth.part].name}' is {spec_d.width}x{spec_d.height}"
        )
    names = parts[color_part].channel_names
    refs = tuple(ChannelRef(color_part, c, names[c]) for c in rgb)
    alpha_ref = ChannelRef(color_part, alpha, names[alpha]) if alpha is not None else None
    return ChannelLayout(color=refs, alpha=alpha_ref, depth=depth)  # type: ignore[arg-type]


def _all_channels(parts: Sequence[ExrPart]) -> list[str]:
    if len(parts) == 1:
        return list(parts[0].channel_names)
    return [f"{p.name}:{c}" for p in parts for c in p.channel_names]


def read_flat(
    path: Path | str,
    *,
    rgba_layer: str | None = None,
    depth_channel: str | None = None,
    rgba_part: str | None = None,
    depth_part: str | None = None,
) -> FlatFrame:
    """Read a flat EXR and pull out premultiplied RGBA and the raw depth channel."""
    path = Path(path)
    parts = read_parts(path)
    layout = detect_layout(
        parts,
        path,
        rgba_layer=rgba_layer,
        depth_channel=depth_channel,
        rgba_part=rgba_part,
        depth_part=depth_part,
    )

    def channel(ref: ChannelRef) -> np.ndarray:
        return parts[ref.part].pixels[:, :, ref.channel]  # type: ignore[index]

    rgb = [channel(c) for c in layout.color]
    alpha = channel(layout.alpha) if layout.alpha else np.ones_like(rgb[0])
    rgba = np.ascontiguousarray(np.stack([*rgb, alpha], axis=-1), dtype=np.float32)
    check_rgba(rgba, path)
    return FlatFrame(path=path, parts=parts, layout=layout, rgba=rgba, depth_raw=channel(layout.depth).copy())


#: Largest colour magnitude accepted (scene-linear; the sun in a Cycles render is about 1e5). Beyond it float32
#: sums over a kernel lose every digit of the rest of the frame, and near float32's maximum they overflow.
COLOR_LIMIT = 1e8
#: Alpha may stray this far outside [0, 1] (filtering overshoot) and is clamped; further is an error.
ALPHA_TOLERANCE = 1e-3


def check_rgba(rgba: np.ndarray, path: Path | str) -> None:
    """Refuse non-finite or absurd premultiplied RGBA (N…, 4), naming the file and pixel count; clamp alpha that
    strays at most :data:`ALPHA_TOLERANCE` outside [0, 1], in place."""
    finite = np.isfinite(rgba).all(axis=-1)
    if not finite.all():
        raise InputError(f"{path}: {int(np.count_nonzero(~finite))} pixel(s) have NaN or infinite colour/alpha")
    huge = np.abs(rgba[..., :3]).max(axis=-1) > COLOR_LIMIT
    if huge.any():
        raise InputError(f"{path}: {int(np.count_nonzero(huge))} pixel(s) have colour beyond ±{COLOR_LIMIT:g}")
    alpha = rgba[..., 3]
    outside = (alpha < -ALPHA_TOLERANCE) | (alpha > 1 + ALPHA_TOLERANCE)
    if outside.any():
        raise InputError(
            f"{path}: alpha outside [0, 1] in {int(np.count_nonzero(outside))} pixel(s) "
            f"({float(alpha.min()):.6g} .. {float(alpha.max()):.6g})"
        )
    np.clip(alpha, 0.0, 1.0, out=alpha)


#: Channel names that carry identities, not light: passed through untouched (cryptomatte, object/material IDs).
_ID_CHANNEL = re.compile(r"(crypto|(^|[._])id([._]|$)|objectid|materialid|object_id|material_id)", re.IGNORECASE)


def aov_channels(frame: FlatFrame) -> list[ChannelRef]:
    """Channels other than colour, alpha and depth in parts the size of the colour's: the AOVs to defocus with
    the beauty's plane weights. ID and cryptomatte channels are left out (passed through untouched)."""
    layout = frame.layout
    taken = {*layout.color, layout.depth, *([layout.alpha] if layout.alpha else [])}
    size = frame.rgba.shape[:2]
    refs = []
    for part in frame.parts:
        if part.pixels is None or part.pixels.shape[:2] != size:
            continue
        for index, name in enumerate(part.channel_names):
            ref = ChannelRef(part.index, index, name)
            if ref not in taken and not _ID_CHANNEL.search(name) and not name.endswith(("ZBack", "depth.Z")):
                refs.append(ref)
    return refs


def depth_to_metres(depth_raw: np.ndarray, alpha: np.ndarray, *, unit_m: float, path: Path) -> np.ndarray:
    """Validate a depth pass and scale it to metres; ≥ 1e9, +inf or zero alpha become +inf (infinitely far).

    NaN, negative or zero depth where something is visible is an error naming the file and the pixel count.
    """
    depth = np.asarray(depth_raw, dtype=np.float32)
    far = (depth >= FAR_DEPTH_THRESHOLD) | (alpha <= 0.0)
    nan = np.isnan(depth) & ~(alpha <= 0.0)
    if nan.any():
        raise InputError(f"{path}: depth is NaN in {int(nan.sum())} pixel(s)")
    non_positive = (depth <= 0.0) & ~far
    if non_positive.any():
        raise InputError(f"{path}: depth is negative or zero in {int(non_positive.sum())} pixel(s)")
    metres = np.where(far, np.float32(np.inf), depth * np.float32(unit_m)).astype(np.float32)
    too_near = metres < MIN_DEPTH_M
    if too_near.any():
        raise InputError(
            f"{path}: depth under {MIN_DEPTH_M * 1e3:g} mm in {int(too_near.sum())} pixel(s) "
            f"(nearest {float(metres.min()):.3g} m; check --depth-unit-m)"
        )
    return metres


def write_like(
    frame: FlatFrame,
    rgba: np.ndarray,
    out_path: Path | str,
    *,
    attributes: Mapping[str, str | float | int] | None = None,
    channels: Mapping[ChannelRef, np.ndarray] | None = None,
) -> None:
    """Write ``rgba`` into the input's channel layout at ``out_path``; ``channels`` replace other channels (the
    defocused AOVs); every remaining channel is passed through.

    The file is written under a temporary name in the same folder and renamed, so a reader never sees a
    partial frame and a failed write leaves nothing behind.
    """
    out_path = Path(out_path)
    pixels = [p.pixels.copy() for p in frame.parts]  # type: ignore[union-attr]
    for ref, values in (channels or {}).items():
        pixels[ref.part][:, :, ref.channel] = values
    for k, ref in enumerate(frame.layout.color):
        pixels[ref.part][:, :, ref.channel] = rgba[:, :, k]
    if frame.layout.alpha:
        pixels[frame.layout.alpha.part][:, :, frame.layout.alpha.channel] = rgba[:, :, 3]
    specs = []
    for part in frame.parts:
        spec = oiio.ImageSpec(part.spec)
        for key, value in (attributes or {}).items():
            set_attribute(spec, key, value)
        specs.append(spec)
    write_parts(out_path, specs, pixels)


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
