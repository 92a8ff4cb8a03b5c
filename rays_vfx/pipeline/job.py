"""One frame, end to end: read an EXR, choose planes, build the lens's DPSF bank, defocus, write an EXR."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from rays_vfx import __version__
from rays_vfx.dpsf.bank import DpsfBank, uniform_planes
from rays_vfx.dpsf.thin_lens import plane_step_diopters, thin_lens_bank
from rays_vfx.io.exr import FlatFrame, depth_to_metres, read_flat, write_like
from rays_vfx.optics.lens import ThinLens, planar_depth_from_ray_distance
from rays_vfx.render.composite import RenderSettings, defocus
from rays_vfx.render.convolve import SpectrumCache
from rays_vfx.render.planes import inverse_depth, visible_range_diopters

DepthKind = Literal["planar", "distance"]


@dataclass(frozen=True)
class DepthOptions:
    """How to read the depth pass: planar Z or ray distance, and the file's unit in metres."""

    kind: DepthKind = "planar"
    unit_m: float = 1.0


@dataclass(frozen=True)
class ChannelOptions:
    """Explicit channel choices; None means auto-detect (see :mod:`rays_vfx.io.exr`)."""

    rgba_layer: str | None = None
    depth_channel: str | None = None
    rgba_part: str | None = None
    depth_part: str | None = None


@dataclass(frozen=True)
class PlaneOptions:
    """Depth-plane spacing: blur-diameter step between neighbouring planes, and a cap on their number."""

    coc_step_px: float = 1.0
    max_planes: int = 256


@dataclass
class FrameReport:
    """What a render did: planes used, the bank, and seconds spent per stage."""

    planes: int
    step_diopters: float
    max_coc_px: float
    seconds: dict[str, float] = field(default_factory=dict)


def frame_depth_m(frame: FlatFrame, lens: ThinLens, depth: DepthOptions) -> np.ndarray:
    """The frame's planar depth in metres (inf = far), validated."""
    metres = depth_to_metres(frame.depth_raw, frame.rgba[..., 3], unit_m=depth.unit_m, path=frame.path)
    if depth.kind == "distance":
        metres = planar_depth_from_ray_distance(metres, lens.focal_length_mm, lens.sensor_width_mm)
    return metres


def lens_bank(lens: ThinLens, depth_m: np.ndarray, alpha: np.ndarray, planes: PlaneOptions) -> DpsfBank:
    """Planes uniform in diopters over the frame's visible depths, anchored on the focus, and their kernels."""
    width = depth_m.shape[1]
    far, near = visible_range_diopters(inverse_depth(depth_m), alpha)
    step = plane_step_diopters(lens, width, planes.coc_step_px)
    diopters = uniform_planes(far, near, step, anchor_diopters=lens.focus_diopters, max_planes=planes.max_planes)
    return thin_lens_bank(lens, width, diopters)


def lens_attributes(lens: ThinLens, bank: DpsfBank) -> dict[str, str | float | int]:
    """EXR header attributes recording the optics of a render."""
    return {
        "rays:software": f"rays_vfx {__version__}",
        "rays:method": bank.method,
        "rays:focalLengthMm": float(lens.focal_length_mm),
        "rays:fNumber": float(lens.f_number),
        "rays:focusDistanceM": float(lens.focus_distance_m),
        "rays:sensorWidthMm": float(lens.sensor_width_mm),
        "rays:apertureBlades": int(lens.blades),
        "rays:planes": len(bank.diopters),
        "rays:planeStepDiopters": float(bank.step_diopters),
    }


def render_file(
    in_path: Path | str,
    out_path: Path | str,
    lens: ThinLens,
    *,
    depth: DepthOptions = DepthOptions(),  # noqa: B008 (frozen dataclasses)
    channels: ChannelOptions = ChannelOptions(),  # noqa: B008
    planes: PlaneOptions = PlaneOptions(),  # noqa: B008
    settings: RenderSettings = RenderSettings(),  # noqa: B008
    cache: SpectrumCache | None = None,
) -> FrameReport:
    """Defocus one EXR frame through a thin lens and write it in the input's channel layout."""
    clock = time.perf_counter()
    seconds: dict[str, float] = {}

    def lap(stage: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        seconds[stage] = now - clock
        clock = now

    frame = read_flat(
        in_path,
        rgba_layer=channels.rgba_layer,
        depth_channel=channels.depth_channel,
        rgba_part=channels.rgba_part,
        depth_part=channels.depth_part,
    )
    depth_m = frame_depth_m(frame, lens, depth)
    lap("read")
    bank = lens_bank(lens, depth_m, frame.rgba[..., 3], planes)
    lap("bank")
    result = defocus(frame.rgba, depth_m, bank, settings, cache)
    lap("defocus")
    write_like(frame, result, out_path, attributes=lens_attributes(lens, bank))
    lap("write")
    max_coc = float(lens.coc_diameter_px_at_diopters(bank.diopters, depth_m.shape[1]).max())
    return FrameReport(len(bank.diopters), bank.step_diopters, max_coc, seconds)
