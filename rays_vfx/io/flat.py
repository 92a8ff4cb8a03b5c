"""Flat frames ready to render: premultiplied RGBA and depth pulled out of a (multi-part) EXR by its channel
layout, the film's display window, the AOVs, and writing a result back into the input's own layout.

EXR colour is premultiplied by alpha (OpenEXR "Interpreting Deep Pixels"/TechnicalIntroduction), and is kept so.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from rays_vfx.errors import InputError
from rays_vfx.io.exr import ExrPart, FilmWindow, film_window, read_parts, set_attribute, write_parts
from rays_vfx.io.layout import ChannelLayout, ChannelRef, detect_layout
from rays_vfx.io.values import check_rgba
from rays_vfx.io.views import ChannelOrigin, file_views, view_parts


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
    #: A view of a multi-view file (:mod:`rays_vfx.io.views`): its name, and where its parts' channels lie in
    #: the file's ``source`` parts (None: the frame's parts are the file's).
    view: str | None = None
    source: list[ExrPart] | None = None
    origin: dict[tuple[int, int], ChannelOrigin] | None = None

    @property
    def film(self) -> FilmWindow:
        return film_window(self.parts[self.layout.color[0].part].spec)


def read_flat(
    path: Path | str,
    *,
    rgba_layer: str | None = None,
    depth_channel: str | None = None,
    rgba_part: str | None = None,
    depth_part: str | None = None,
) -> FlatFrame:
    """Read a flat EXR and pull out premultiplied RGBA and the raw depth channel (of a multi-view file: its
    default view's; :func:`read_views` reads them all)."""
    options = {
        "rgba_layer": rgba_layer,
        "depth_channel": depth_channel,
        "rgba_part": rgba_part,
        "depth_part": depth_part,
    }
    return next(iter(read_views(path, **options).values()))


def read_views(path: Path | str, *, views: Sequence[str] = (), **options: str | None) -> dict[str, FlatFrame]:
    """Every view of a flat EXR (``views``: only those, in that order) as a frame of its own, the default view
    first; a file that is not multi-view is one frame under the view name ''. Channel ``options`` as for
    :func:`read_flat`, applied within each view."""
    path = Path(path)
    parts = read_parts(path)
    names = file_views(parts)
    if not names:
        if views:
            raise InputError(f"{path}: has no views (no multiView or part view attributes); --views {','.join(views)}")
        return {"": _frame(path, parts, **options)}
    unknown = [v for v in views if v not in names]
    if unknown:
        raise InputError(f"{path}: no view {', '.join(map(repr, unknown))}; the file's views: {', '.join(names)}")
    frames = {}
    for view in views or names:
        own = view_parts(parts, names, view)
        frames[view] = dataclasses.replace(
            _frame(path, own.parts, where=f"{path} (view {view})", **options),
            view=view,
            source=parts,
            origin=own.origin,
        )
    return frames


def _frame(
    path: Path,
    parts: list[ExrPart],
    *,
    where: str | None = None,
    rgba_layer: str | None = None,
    depth_channel: str | None = None,
    rgba_part: str | None = None,
    depth_part: str | None = None,
) -> FlatFrame:
    layout = detect_layout(
        parts,
        Path(where) if where else path,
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
    check_rgba(rgba, where or path)
    return FlatFrame(path=path, parts=parts, layout=layout, rgba=rgba, depth_raw=channel(layout.depth).copy())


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


#: A rendered frame to write: the frame, its RGBA, and the other channels it replaces (the defocused AOVs).
Result = tuple[FlatFrame, np.ndarray, Mapping[ChannelRef, np.ndarray]]


def write_like(
    results: Sequence[Result],
    out_path: Path | str,
    *,
    attributes: Mapping[str, str | float | int] | None = None,
    own_parts: bool = False,
) -> None:
    """Write rendered frames into their input's channel layout at ``out_path``: each result's RGBA and channels
    replace the frame's; every remaining channel is passed through. The views of one multi-view file are
    written back into the file's own parts and views together, or (``own_parts``: one file per view) each
    into its view's parts alone.

    The file is written under a temporary name in the same folder and renamed, so a reader never sees a
    partial frame and a failed write leaves nothing behind.
    """
    out_path = Path(out_path)
    first = results[0][0]
    parts = first.parts if first.source is None or own_parts else first.source
    pixels = rendered_pixels(results, own_parts=own_parts)
    specs = []
    for part in parts:
        spec = oiio.ImageSpec(part.spec)
        for key, value in (attributes or {}).items():
            set_attribute(spec, key, value)
        specs.append(spec)
    write_parts(out_path, specs, pixels, like=None if own_parts and first.source else first.path, attributes=attributes)


def rendered_pixels(results: Sequence[Result], *, own_parts: bool = False) -> list[np.ndarray]:
    """Each output part's pixels (H, W, C): the input's, with each result's RGBA and channels in their places
    (in the file's own parts for the views of a multi-view file, unless ``own_parts``)."""
    first = results[0][0]
    whole = first.source is None or own_parts
    parts = first.parts if whole else first.source
    pixels = [p.pixels.copy() for p in parts]  # type: ignore[union-attr]
    for frame, rgba, channels in results:
        for ref, values in _replacements(frame, rgba, channels).items():
            if whole:
                pixels[ref.part][:, :, ref.channel] = values
            else:
                origin = frame.origin[(ref.part, ref.channel)]  # type: ignore[index]
                pixels[origin.part][:, :, origin.channel] = origin.crop(values)
    return pixels


def frame_from_arrays(
    rgba: np.ndarray, depth: np.ndarray, channel_names: Sequence[str], where: str = "<array>"
) -> FlatFrame:
    """A flat frame held in memory as a one-part EXR would hold it: ``rgba`` (H, W, C) with the channels
    ``channel_names`` (R, G, B, then A and AOVs), ``depth`` (H, W) as its Z. ``where`` names it in errors."""
    spec = oiio.ImageSpec(rgba.shape[1], rgba.shape[0], len(channel_names) + 1, "float")
    spec.channelnames = (*channel_names[:4], "Z", *channel_names[4:])
    colour = min(len(channel_names), 4)
    pixels = np.concatenate([rgba[..., :colour], depth[..., None], rgba[..., colour:]], axis=-1, dtype=np.float32)
    part = ExrPart(0, "rgba", spec, np.ascontiguousarray(pixels))
    return _frame(Path(where), [part])


def _replacements(frame: FlatFrame, rgba: np.ndarray, channels: Mapping[ChannelRef, np.ndarray]) -> dict:
    """The frame's channels a render replaces: its colour, alpha and ``channels``."""
    out: dict[ChannelRef, np.ndarray] = dict(channels)
    out |= {ref: rgba[:, :, k] for k, ref in enumerate(frame.layout.color)}
    if frame.layout.alpha:
        out[frame.layout.alpha] = rgba[:, :, 3]
    return out
