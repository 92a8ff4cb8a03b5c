"""DPSFBank, Defocus, ColorTransform and Write: the render steps of a graph."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.errors import InputError
from rays_vfx.io.color import ColorOptions, ColorPipeline
from rays_vfx.io.exr import write_like, write_rgba_z
from rays_vfx.io.sequence import frame_path
from rays_vfx.pipeline.job import PlaneOptions, deep_bank, frame_bank, frame_depth_m, nearest_depth, optics_attributes
from rays_vfx.pipeline.node import Node, Plug
from rays_vfx.render.composite import RenderSettings, defocus
from rays_vfx.render.deep import defocus_deep


class DPSFBank(Node):
    """The DPSF bank of a frame's optics over the frame's depths (reused whenever the optics and depths hash the
    same)."""

    inputs = ("optics", "plate")
    frame_dependent = False
    plugs = {
        "coc_step_px": Plug.declared("coc_step_px"),
        "max_planes": Plug.declared("max_planes"),
    }

    def compute(self, inputs: dict[str, Any], frame: int) -> DpsfBank | None:
        optics, plate = inputs["optics"], inputs["plate"]
        if optics is None:
            return None
        planes = PlaneOptions(self.params["coc_step_px"], self.params["max_planes"])
        if plate.deep is not None:
            return deep_bank(optics, plate.deep, planes)
        depth = frame_depth_m(plate.frame, optics, plate.depth)
        frame = plate.frame
        return frame_bank(optics, depth, frame.rgba[..., 3], planes, width=frame.film.width_px, where=str(frame.path))


class Defocus(Node):
    """Defocus the plate through the bank (None passes the plate through: no depth of field)."""

    inputs = ("plate", "bank", "optics")
    frame_dependent = False
    plugs = {"fill_occluded": Plug(bool, True, "extend layers under nearer ones (occlusion compensation)")}

    def compute(self, inputs: dict[str, Any], frame: int) -> np.ndarray:
        plate, bank, optics = inputs["plate"], inputs["bank"], inputs["optics"]
        settings = RenderSettings(fill_occluded=self.params["fill_occluded"])
        if plate.deep is not None:
            if bank is None:
                raise InputError(f"{plate.deep.path}: a deep plate needs optics to be flattened (no fStop = 0)")
            return defocus_deep(plate.deep, bank, settings)
        if bank is None:
            return plate.frame.rgba
        depth = frame_depth_m(plate.frame, optics, plate.depth)
        return defocus(plate.frame.rgba, depth, bank, settings)


class ColorTransform(Node):
    """Convert premultiplied RGBA between two colorspaces of an OCIO config."""

    inputs = ("image",)
    frame_dependent = False
    plugs = {
        "config": Plug(str, "", "OCIO config (empty: $OCIO or the built-in studio config)"),
        "source": Plug(str, "sRGB Encoded Rec.709 (sRGB)", "colorspace of the input"),
    }

    def compute(self, inputs: dict[str, Any], frame: int) -> np.ndarray:
        options = ColorOptions(config=self.params["config"] or None, input_colorspace=self.params["source"])
        return ColorPipeline(options, file_colorspace=None, output_path="x.exr").linearise(inputs["image"])


class Write(Node):
    """Write the image into the plate's channel layout (atomically), with the optics recorded in the header."""

    inputs = ("image", "plate", "optics", "bank")
    plugs = {"path": Plug(str, "", "output EXR file or frame pattern")}

    def writes(self, frame: int) -> list[Path]:
        if not self.params["path"]:
            raise InputError("Write: 'path' is empty: give the output file or frame pattern")
        return [frame_path(self.params["path"], frame)]

    def compute(self, inputs: dict[str, Any], frame: int) -> Path:
        (target,) = self.writes(frame)
        optics, bank = inputs["optics"], inputs["bank"]
        attributes = optics_attributes(optics, bank) if bank is not None else {"rays:method": "none"}
        plate = inputs["plate"]
        if plate.deep is not None:
            attributes["rays:deepSamples"] = len(plate.deep.z)
            write_rgba_z(target, inputs["image"], nearest_depth(plate.deep), attributes)
        else:
            write_like(plate.frame, inputs["image"], target, attributes=attributes)
        return target
