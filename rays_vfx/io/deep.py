"""Deep EXR input: every sample along each pixel's ray (colour, alpha, Z and ZBack), as flat numpy arrays.

OpenImageIO opens and validates the file and names its channels (the same detection and overrides as flat
input). The samples are decoded in bulk, chunk by chunk (:mod:`rays_vfx.io.deep_decode`), and checked,
clamped and gathered into the frame's arrays in one compiled pass: 0.27 s for a 1080p frame of 4.1 million
samples (0.54 s as numpy passes). Layouts the decoder does not handle go through the OpenEXR Python binding's
per-pixel arrays (7 s for such a frame); OpenImageIO's Python DeepData reads one value per call (14 s).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import OpenEXR
import OpenImageIO as oiio

from rays_vfx import params
from rays_vfx.compute.passes import compiled_pass
from rays_vfx.errors import InputError, MissingFileError
from rays_vfx.io.deep_decode import NotDecoded, read_deep_samples
from rays_vfx.io.exr import FilmWindow, film_window, library_error
from rays_vfx.io.layout import find_color_channels, find_depth_channel
from rays_vfx.io.limits import max_deep_samples
from rays_vfx.io.values import ALPHA_TOLERANCE, COLOR_LIMIT, FAR_DEPTH_THRESHOLD, check_rgba

LOG = logging.getLogger("rays_vfx")


@dataclass(frozen=True)
class DeepChannels:
    """Names of a deep image's colour, alpha, front-depth and (optional) back-depth channels."""

    rgba: tuple[str, str, str, str]
    z: str
    zback: str | None


@dataclass(eq=False)
class DeepFrame:
    """Samples of a deep frame: pixel index (row-major over the data window), premultiplied RGBA (N, 4), front and
    back depth (N,). ``film`` is the display window and where the data window lies in it (None: they are the
    same), as for flat frames: the film back spans the display window."""

    path: Path
    height: int
    width: int
    pixel: np.ndarray
    rgba: np.ndarray
    z: np.ndarray
    zback: np.ndarray
    #: The channels the samples were read from, and all of the file's channel names.
    channels: DeepChannels | None = None
    channel_names: tuple[str, ...] = ()
    film: FilmWindow | None = None
    #: The view of a stereo deep file (a part each) this frame is (None: not multi-view).
    view: str | None = None

    @property
    def samples_per_pixel(self) -> float:
        return len(self.pixel) / (self.height * self.width)

    @property
    def film_window(self) -> FilmWindow:
        return self.film or FilmWindow(self.width, self.height)

    def grown(self, margin_px: int) -> DeepFrame:
        """The same samples on a data window grown by at least ``margin_px`` on each side, as far as the display
        window reaches (room for what a blur spreads past the recorded pixels into the picture), its origin on
        the display window's grid of :data:`GRID_PX` (the renderer's coarsest resolution: a frame blurs the same
        wherever its data window lies); the display window stays. A data window that fills the display window is
        returned as it is."""
        film = self.film_window
        left, top = (
            origin - max(origin - margin_px, 0) // GRID_PX * GRID_PX for origin in (film.data_x_px, film.data_y_px)
        )
        right = int(np.clip(film.width_px - film.data_x_px - self.width, 0, margin_px))
        bottom = int(np.clip(film.height_px - film.data_y_px - self.height, 0, margin_px))
        if not (left or top or right or bottom):
            return self
        width = self.width + left + right
        moved = dataclasses.replace(film, data_x_px=film.data_x_px - left, data_y_px=film.data_y_px - top)
        pixel = pad_pixels(self.pixel, self.width, left, top, width)
        return dataclasses.replace(self, height=self.height + top + bottom, width=width, film=moved, pixel=pixel)


#: The grid a grown deep frame's data window starts on, in display pixels (blurs run at down to 1/8 resolution).
GRID_PX = 8


def pad_pixels(pixel: np.ndarray, width: int, left: int, top: int, new_width: int) -> np.ndarray:
    """Row-major pixel indices of a frame ``width`` wide, on a frame ``new_width`` wide that has ``left`` more
    columns on the left and ``top`` more rows above."""
    y, x = np.divmod(pixel, width)
    return (y + top) * new_width + (x + left)


def detect_deep_channels(
    names: list[str], path: Path, *, rgba_layer: str | None = None, depth_channel: str | None = None
) -> DeepChannels:
    """The deep image's channels, found as for flat input (bare R G B A, '<layer>.R', Blender and Nuke layer
    names; ``rgba_layer`` and ``depth_channel`` override). ZBack is the depth channel's sibling
    ('Z' → 'ZBack', 'depth.Z' → 'depth.ZBack'); without it every sample is a point sample."""
    found = find_color_channels(names, rgba_layer)
    if found is None:
        layer = f" layer '{rgba_layer}'" if rgba_layer is not None else ""
        raise InputError(f"{path}: deep image has no RGB colour channels{layer}; channels: {names}")
    rgb, alpha = found
    if alpha is None:
        raise InputError(f"{path}: deep image lacks an alpha channel beside {names[rgb[0]]}; channels: {names}")
    color_name = names[rgb[0]]
    prefix = color_name.rsplit(".", 1)[0] if "." in color_name else ""
    depth = find_depth_channel(names, depth_channel, prefix)
    if depth is None:
        wanted = f"'{depth_channel}'" if depth_channel else "a depth channel (Z, depth.Z, <layer>.Z)"
        raise InputError(f"{path}: deep image lacks {wanted}; channels: {names}")
    z = names[depth]
    zback = f"{z}Back" if f"{z}Back" in names else None
    r, g, b = (names[i] for i in rgb)
    return DeepChannels((r, g, b, names[alpha]), z, zback)


def deep_header(path: Path | str, part: int = 0) -> oiio.ImageSpec:
    """The header of a deep EXR's part ``part``, validated by OpenImageIO."""
    return deep_headers(path)[part]


def deep_headers(path: Path | str) -> list[oiio.ImageSpec]:
    """Every part's header of a deep EXR, validated by OpenImageIO (each part must be deep)."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"{path}: no such file")
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise InputError(f"{path}: cannot be read as an image: {library_error(oiio)}")
    specs = []
    try:
        while inp.seek_subimage(len(specs), 0):
            specs.append(oiio.ImageSpec(inp.spec()))
    finally:
        inp.close()
    if not specs or not all(spec.deep for spec in specs):
        raise InputError(f"{path}: is not a deep image (every part deep)")
    return specs


def read_deep_views(path: Path | str, *, views: Sequence[str] = (), **options: Any) -> dict[str, DeepFrame]:
    """Every view of a deep EXR (OpenEXR's multi-part stereo files: a part per view, each with its ``view``
    attribute; ``views``: only those, in that order) as a frame of its own; a file without views is one frame
    under ''. ``options`` as for :func:`read_deep`."""
    path = Path(path)
    specs = deep_headers(path)
    names = _views_of(specs)
    if not names:
        if views:
            raise InputError(f"{path}: has no views (parts with a view attribute each); --views {','.join(views)}")
        return {"": read_deep(path, **options)}
    unknown = [v for v in views if v not in names]
    if unknown:
        raise InputError(f"{path}: no view {', '.join(map(repr, unknown))}; the file's views: {', '.join(names)}")
    data = path.read_bytes()  # (read once for every part)
    return {
        view: dataclasses.replace(
            _read_part(path, names.index(view), specs[names.index(view)], data, **options), view=view
        )
        for view in views or names
    }


def deep_file_views(path: Path | str) -> list[str]:
    """The views of a deep EXR: its parts' ``view`` attributes where there are several parts, each with its own
    view (else none)."""
    return _views_of(deep_headers(path))


def _views_of(specs: Sequence[oiio.ImageSpec]) -> list[str]:
    names = [str(spec.getattribute("view") or "") for spec in specs]
    return names if len(names) > 1 and all(names) and len(set(names)) == len(names) else []


def read_deep(
    path: Path | str,
    *,
    depth_unit_m: float = params.default("depth_unit_m"),
    rgba_layer: str | None = None,
    depth_channel: str | None = None,
    part: int = 0,
) -> DeepFrame:
    """Read a deep EXR's (scanline or tiled) colour, alpha, Z and optional ZBack samples (of its part ``part``);
    depth in metres, far samples dropped. Other channels are ignored (the output is flat RGBA + Z). A frame may
    hold no samples (a holdout's element out of frame); a plate needs some (the Defocus node says so)."""
    path = Path(path)
    return _read_part(
        path,
        part,
        deep_header(path, part),
        None,
        depth_unit_m=depth_unit_m,
        rgba_layer=rgba_layer,
        depth_channel=depth_channel,
    )


def _read_part(
    path: Path,
    part: int,
    spec: oiio.ImageSpec,
    data: bytes | None,
    *,
    depth_unit_m: float = params.default("depth_unit_m"),
    rgba_layer: str | None = None,
    depth_channel: str | None = None,
) -> DeepFrame:
    """:func:`read_deep` of part ``part`` with its header ``spec`` (and the file's bytes, where already read)."""
    names = list(spec.channelnames)
    channels = detect_deep_channels(names, path, rgba_layer=rgba_layer, depth_channel=depth_channel)
    wanted = [*channels.rgba, channels.z] + ([channels.zback] if channels.zback else [])
    try:
        counts, columns = read_deep_samples(path, wanted, max_deep_samples(), part, data)
    except NotDecoded as why:
        LOG.warning(
            f"{path}: {why}: read through the OpenEXR binding, one Python object per pixel (about 20× "
            "slower than the bulk decoder)"
        )
        counts, columns = _binding_samples(path, wanted, part)
    total = int(counts.sum())
    if total > max_deep_samples():
        raise InputError(
            f"{path}: {total} deep samples, more than the {max_deep_samples()} allowed (RAYS_MAX_DEEP_SAMPLES)"
        )
    height, width = counts.shape
    if (width, height) != (spec.width, spec.height):
        raise InputError(
            f"{path}: deep samples cover {width}x{height} pixels, the header's data window {spec.width}x{spec.height}"
        )
    zback = columns[5] if channels.zback else columns[4]
    pixel, rgba = np.empty(total, np.int64), np.empty((total, 4), np.float32)
    z, zback_out = np.empty(total, np.float32), np.empty(total, np.float32)
    limits = (np.float32(FAR_DEPTH_THRESHOLD), np.float32(COLOR_LIMIT), np.float32(0.5 + ALPHA_TOLERANCE))
    kept = _gather(
        counts.reshape(-1), *columns[:5], zback, *limits, np.float32(depth_unit_m), pixel, rgba, z, zback_out
    )
    if kept < 0:
        _refuse(path, np.stack(columns[:4], axis=-1), columns[4])
    if kept < total:  # far samples dropped
        pixel, rgba, z, zback_out = pixel[:kept], rgba[:kept], z[:kept], zback_out[:kept]
    return DeepFrame(path, height, width, pixel, rgba, z, zback_out, channels, tuple(names), film_window(spec))


@compiled_pass(
    "(i8[::1], f4[::1], f4[::1], f4[::1], f4[::1], f4[::1], f4[::1], f4, f4, f4, f4, i8[::1], f4[:, ::1], f4[::1], "
    "f4[::1])"
)
def _gather(counts, r, g, b, a, z, zback, far, colour_limit, half_alpha_range, unit, pixel, rgba, z_out, zback_out):  # noqa: E501  # pragma: no cover
    kept, sample = 0, 0
    for p in range(counts.size):
        for _ in range(counts[p]):
            front, alpha = z[sample], a[sample]
            colour = (r[sample], g[sample], b[sample])
            if not (np.float32(0.0) < front < np.inf and abs(alpha - np.float32(0.5)) <= half_alpha_range):
                return -1  # (NaN fails every comparison)
            for c in colour:
                if not abs(c) <= colour_limit:
                    return -1
            if front < far:
                back = zback[sample]
                back = back if back >= front else front  # (a NaN ZBack: a point sample)
                pixel[kept] = p
                rgba[kept, 0], rgba[kept, 1], rgba[kept, 2] = colour
                rgba[kept, 3] = min(max(alpha, np.float32(0.0)), np.float32(1.0))
                z_out[kept], zback_out[kept] = front * unit, min(back, far) * unit
                kept += 1
            sample += 1
    return kept


def _refuse(path: Path, rgba: np.ndarray, z: np.ndarray) -> None:
    """Raise the error that the first bad sample among ``rgba`` (N, 4) and ``z`` (N,) calls for."""
    bad = ~np.isfinite(z) | (z <= 0) | ~np.isfinite(rgba).all(axis=1)
    if bad.any():
        raise InputError(f"{path}: {int(bad.sum())} deep sample(s) have NaN, infinite colour or non-positive depth")
    check_rgba(rgba, path)
    raise InputError(f"{path}: deep samples out of range")  # (check_rgba raises first)


def _binding_samples(path: Path, names: list[str], part: int = 0) -> tuple[np.ndarray, list[np.ndarray]]:
    """(sample counts (H, W), one float32 array of row-major samples per channel of ``names``) through the OpenEXR
    binding's per-pixel arrays: the layouts :func:`read_deep_samples` does not decode (multi-part, mip-mapped)."""
    try:
        found = OpenEXR.File(str(path), separate_channels=True).parts[part].channels
        cells = [found[name].pixels for name in names]
    except Exception as error:  # the binding raises plain exceptions for damaged files
        raise InputError(f"{path}: damaged or truncated deep image: {error}") from None
    counts = np.fromiter((0 if c is None else len(c) for c in cells[0].ravel()), np.int64, count=cells[0].size)
    filled = counts > 0
    total = int(counts.sum())
    columns = []
    for channel in cells:
        try:
            values = np.concatenate(channel.ravel()[filled]).astype(np.float32) if total else np.zeros(0, np.float32)
        except (TypeError, ValueError):  # a channel with a different sample count somewhere
            raise InputError(f"{path}: deep channels disagree on sample counts") from None
        if len(values) != total:
            raise InputError(f"{path}: deep channels disagree on sample counts ({len(values)} against {total})")
        columns.append(values)
    return counts.reshape(cells[0].shape), columns


def write_deep(
    path: Path | str,
    height: int,
    width: int,
    samples: list[list[tuple[float, ...]]],
    *,
    layer: str = "",
    tile_px: int | None = None,
    data_origin_px: tuple[int, int] = (0, 0),
    display_size_px: tuple[int, int] | None = None,
) -> Path:
    """Write a deep EXR from per-pixel sample tuples (R, G, B, A, Z, ZBack), row-major, as scanlines or square
    tiles, with channels '<layer>.R' … '<layer>.ZBack' (bare names for no layer), its data window at
    ``data_origin_px`` (x, y) in a display window of ``display_size_px`` (width, height; default the data
    window's); for tests and tools."""
    cells = {name: np.empty((height, width), dtype=object) for name in ("R", "G", "B", "A", "Z", "ZBack")}
    for index, pixel_samples in enumerate(samples):
        data = np.asarray(pixel_samples, dtype=np.float32).reshape(-1, 6)
        y, x = divmod(index, width)
        for column, cell in enumerate(cells.values()):
            cell[y, x] = data[:, column].copy()
    x, y = data_origin_px
    display_width, display_height = display_size_px or (x + width, y + height)
    header: dict = {
        "compression": OpenEXR.ZIPS_COMPRESSION,
        "type": OpenEXR.deepscanline,
        "dataWindow": (np.array([x, y], np.int32), np.array([x + width - 1, y + height - 1], np.int32)),
        "displayWindow": (np.array([0, 0], np.int32), np.array([display_width - 1, display_height - 1], np.int32)),
    }
    if tile_px:
        tiles = OpenEXR.TileDescription()
        tiles.xSize = tiles.ySize = tile_px
        header.update(type=OpenEXR.deeptile, tiles=tiles)
    dot = f"{layer}." if layer else ""
    OpenEXR.File(header, {f"{dot}{name}": cell for name, cell in cells.items()}).write(str(path))
    return Path(path)
