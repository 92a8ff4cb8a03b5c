"""Channel conventions: which channels of an EXR's parts hold the colour, the alpha and the depth.

Channel naming written by real renderers, detected automatically (explicit overrides win):

* bare ``R G B A`` + ``Z`` (OpenEXR convention, most renderers),
* Blender multilayer ``<ViewLayer>.Combined.R … .A`` + ``<ViewLayer>.Depth.Z``,
* Nuke ``rgba.red … rgba.alpha`` + ``depth.Z``,
* ``depth.Z`` or ``Z`` beside ``R G B A``,

in one part or spread over the parts of a multi-part file (OpenImageIO subimages, picked by part name).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from rays_vfx.errors import InputError
from rays_vfx.io.exr import ExrPart

_COLOR_SUFFIXES = (("R", "G", "B", "A"), ("red", "green", "blue", "alpha"), ("r", "g", "b", "a"))

#: Depth channel names, in order of preference (bare lowercase last: the colour's lowercase r g b a have it).
_DEPTH_NAMES = ("Z", "depth.Z", "depth", "Depth.Z", "depth.z", "z")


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
