"""Multi-view (stereo) EXR files: which view each channel belongs to, and each view's channels as parts of their own.

OpenEXR's conventions ("Storing Multi-View Images in OpenEXR Files"):

* a single-part file lists its views in the ``multiView`` attribute, the first being the default view; a channel
  belongs to the view named by the part of its name before the last (``left.R``, ``forward.left.u``); a channel
  whose name has no such part (``R``, ``disparityL.x``) belongs to the default view;
* a multi-part file gives each part a ``view`` attribute; a part without one belongs to the default view, here
  the first view met in part order.

Each view is presented as parts of its own (:func:`view_parts`): the view's channels with the view taken out of
their names (``left.R`` → ``R``), so channel detection (:mod:`rays_vfx.io.layout`) finds a view's colour and
depth exactly as it finds a plain file's, and can never take another view's. The parts of a multi-part file,
each with its own data window, are placed on one canvas: the union of the file's data windows, in display-window
coordinates, empty (zero) where a part does not reach. So colour, depth and AOV parts of different sizes line
up, and the ten parts of a stereo frame render as its one-part form does.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import OpenImageIO as oiio

from rays_vfx.io.exr import ExrPart


@dataclass(frozen=True)
class ChannelOrigin:
    """Where a view part's channel lies in the file: the part index, the channel index within it, and (for a
    part placed on a canvas) where the part's data window starts on the canvas and its size."""

    part: int
    channel: int
    x_px: int = 0
    y_px: int = 0
    width_px: int | None = None
    height_px: int | None = None

    def crop(self, values: np.ndarray) -> np.ndarray:
        """The part's own data window out of a canvas-sized channel."""
        if self.width_px is None or self.height_px is None:
            return values
        return values[self.y_px : self.y_px + self.height_px, self.x_px : self.x_px + self.width_px]


@dataclass(eq=False)
class ViewParts:
    """A view's channels as parts of their own, and where each channel lies in the file's parts."""

    view: str
    parts: list[ExrPart]
    origin: dict[tuple[int, int], ChannelOrigin]


def file_views(parts: list[ExrPart]) -> list[str]:
    """The file's views, the default first; empty for a file that is not multi-view."""
    listed = parts[0].spec.getattribute("multiView")
    if len(parts) == 1:
        if not listed:
            return []
        return [str(v) for v in ([listed] if isinstance(listed, str) else listed)]
    views: list[str] = []
    for part in parts:
        view = part.spec.getattribute("view")
        if view and str(view) not in views:
            views.append(str(view))
    return views


def parse_views(text: str | None) -> list[str]:
    """View names from a comma-separated list (the ``--views`` flag, the Read node's plug); empty: every view."""
    return [view.strip() for view in (text or "").split(",") if view.strip()]


def channel_view(name: str, views: list[str]) -> tuple[str, str]:
    """(view, name without the view) of a single-part file's channel: ``forward.left.u`` → (left, forward.u)."""
    pieces = name.split(".")
    if len(pieces) >= 2 and pieces[-2] in views:
        return pieces[-2], ".".join(pieces[:-2] + pieces[-1:])
    return views[0], name


def view_parts(parts: list[ExrPart], views: list[str], view: str) -> ViewParts:
    """``view``'s channels as parts of their own (see the module docstring); a part none of whose channels
    belong to the view is left out."""
    out: list[ExrPart] = []
    origin: dict[tuple[int, int], ChannelOrigin] = {}
    left, top = min(p.spec.x for p in parts), min(p.spec.y for p in parts)
    width = max(p.spec.x + p.spec.width for p in parts) - left
    height = max(p.spec.y + p.spec.height for p in parts) - top
    for part in parts:
        if len(parts) > 1:
            own = str(part.spec.getattribute("view") or views[0])
            chosen = [(k, n) for k, n in enumerate(part.channel_names) if own == view]
        else:
            named = ((k, *channel_view(n, views)) for k, n in enumerate(part.channel_names))
            chosen = [(k, name) for k, own, name in named if own == view]
        if not chosen:
            continue
        spec = oiio.ImageSpec(part.spec)
        spec.channelnames = tuple(name for _, name in chosen)
        spec.channelformats = tuple(part.spec.channelformat(k) for k, _ in chosen)
        spec.nchannels = len(chosen)
        index = len(out)
        pixels = None if part.pixels is None else np.ascontiguousarray(part.pixels[..., [k for k, _ in chosen]])
        placed = {}
        if len(parts) > 1:  # on the canvas
            x, y = part.spec.x - left, part.spec.y - top
            placed = {"x_px": x, "y_px": y, "width_px": part.spec.width, "height_px": part.spec.height}
            if pixels is not None:
                canvas = np.zeros((height, width, len(chosen)), np.float32)
                canvas[y : y + part.spec.height, x : x + part.spec.width] = pixels
                pixels = canvas
            spec.x, spec.y, spec.width, spec.height = left, top, width, height
        out.append(ExrPart(index=index, name=part.name, spec=spec, pixels=pixels))
        origin |= {(index, j): ChannelOrigin(part.index, k, **placed) for j, (k, _) in enumerate(chosen)}
    return ViewParts(view, out, origin)


#: Nuke's view placeholders in a file name: %V the view's name, %v its first letter.
_VIEW_PLACEHOLDER = re.compile(r"%[Vv]")


def has_view_placeholder(pattern: str) -> bool:
    """Whether an output pattern writes one file per view (``%V`` or ``%v`` in it, as Nuke's Write node)."""
    return bool(_VIEW_PLACEHOLDER.search(str(pattern)))


def with_view(pattern: str, view: str) -> str:
    """``pattern`` with its view placeholders filled for ``view`` (%V: the name, %v: its first letter)."""
    return _VIEW_PLACEHOLDER.sub(lambda m: view if m[0] == "%V" else view[:1], str(pattern))
