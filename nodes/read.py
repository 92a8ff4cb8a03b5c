"""Read: an EXR frame (or a still) with its depth options."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rays_vfx.io.deep import DeepFrame, is_deep, read_deep
from rays_vfx.io.exr import FlatFrame, read_flat
from rays_vfx.io.sequence import frame_path, is_sequence
from rays_vfx.pipeline.job import DepthOptions
from rays_vfx.pipeline.node import Node, Plug


@dataclass(frozen=True)
class Plate:
    """A read frame (flat, or deep with ``frame`` None) and how to read its depth."""

    frame: FlatFrame | None
    depth: DepthOptions
    deep: DeepFrame | None = None


class Read(Node):
    """Read a sharp scene-linear EXR with depth, flat or deep; the path may be a frame pattern (####, %04d, $F4)
    or a still."""

    plugs = {
        "path": Plug(str, "", "EXR file or frame pattern"),
        "rgba_layer": Plug(str, None, "colour layer prefix; None auto-detects"),
        "depth_channel": Plug(str, None, "depth channel name; None auto-detects"),
        "depth_kind": Plug.declared("depth_kind"),
        "depth_unit_m": Plug.declared("depth_unit_m"),
    }

    def depends_on_frame(self) -> bool:
        return is_sequence(self.params["path"])

    def reads(self, frame: int) -> list[Path]:
        return [frame_path(self.params["path"], frame)]

    def hash(self, frame: int, input_hashes) -> str:  # the file's identity is part of the output's
        source = frame_path(self.params["path"], frame)
        stamp = source.stat() if source.is_file() else None
        base = super().hash(frame, input_hashes)
        return f"{base}:{stamp.st_size}:{stamp.st_mtime_ns}" if stamp else base

    def compute(self, inputs: dict[str, Any], frame: int) -> Plate:
        path = frame_path(self.params["path"], frame)
        depth = DepthOptions(kind=self.params["depth_kind"], unit_m=self.params["depth_unit_m"])
        channels = {"rgba_layer": self.params["rgba_layer"], "depth_channel": self.params["depth_channel"]}
        if is_deep(path):
            return Plate(None, depth, read_deep(path, depth_unit_m=depth.unit_m, **channels))
        return Plate(read_flat(path, **channels), depth)
