"""Read: an EXR frame (or a still), flat or deep, with its channel and depth options."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from rays_vfx.errors import InputError
from rays_vfx.io.exr import header_of, is_deep
from rays_vfx.io.flat import read_views
from rays_vfx.io.hashing import file_sha1
from rays_vfx.io.sequence import frame_path, is_sequence
from rays_vfx.io.views import parse_views
from rays_vfx.pipeline.frame import DepthOptions, Plate
from rays_vfx.pipeline.node import Node, Plug


class Read(Node):
    """Read a sharp scene-linear EXR with depth, flat or deep; the path may be a frame pattern (####, %04d, $F4)
    or a still. Its hash covers the file's bytes, so a changed input renders again."""

    prefetch = True
    plugs = {
        "path": Plug(str, "", "EXR file or frame pattern"),
        "rgba_layer": Plug(str, None, "colour layer prefix; None auto-detects"),
        "depth_channel": Plug(str, None, "depth channel name; None auto-detects"),
        "rgba_part": Plug(str, None, "part holding the colour (multi-part EXR); None auto-detects"),
        "depth_part": Plug(str, None, "part holding the depth (multi-part EXR); None auto-detects"),
        "views": Plug(
            str, "", "views of a multi-view EXR to render, comma-separated (empty: every view); the others pass through"
        ),
        "depth_kind": Plug.declared("depth_kind"),
        "depth_unit_m": Plug.declared("depth_unit_m"),
    }

    def depends_on_frame(self) -> bool:
        return is_sequence(self.params["path"])

    def reads(self, frame: int) -> list[Path]:
        return [frame_path(self.params["path"], frame)]

    def sequences(self) -> list[str]:
        return [self.params["path"]] if is_sequence(self.params["path"]) else []

    def hash(self, frame: int, input_hashes) -> str:  # the file's bytes are part of the output's identity
        return f"{super().hash(frame, input_hashes)}:{file_sha1(frame_path(self.params['path'], frame))}"

    def compute(self, inputs: dict[str, Any], frame: int) -> Plate:
        p = self.params
        path = frame_path(p["path"], frame)
        depth = DepthOptions(kind=p["depth_kind"], unit_m=p["depth_unit_m"])
        channels = {"rgba_layer": p["rgba_layer"], "depth_channel": p["depth_channel"]}
        digest = file_sha1(path)
        if is_deep(path):
            if p["rgba_part"] or p["depth_part"]:
                raise InputError(f"{path}: deep input is read from its first part; rgba_part/depth_part do not apply")
            if depth.kind != "planar":
                raise InputError(f"{path}: deep input needs planar depth (Z/ZBack), not depth kind {depth.kind}")
            from rays_vfx.io.deep import read_deep_views  # (the compiled sample gather: deep input only)

            deep = read_deep_views(path, views=parse_views(p["views"]), depth_unit_m=depth.unit_m, **channels)
            plates = [Plate(path, depth, digest, header_of(path), deep=frame) for frame in deep.values()]
            return dataclasses.replace(plates[0], other_views=tuple(plates[1:]))
        frames = read_views(
            path, views=parse_views(p["views"]), rgba_part=p["rgba_part"], depth_part=p["depth_part"], **channels
        )
        plates = [Plate(path, depth, digest, f.parts[f.layout.color[0].part].spec, frame=f) for f in frames.values()]
        return dataclasses.replace(plates[0], other_views=tuple(plates[1:]))
