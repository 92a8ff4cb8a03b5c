"""One frame, end to end: read an EXR, choose planes, build the lens's DPSF bank, defocus, write an EXR."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Literal

import numpy as np

from rays_vfx import __version__
from rays_vfx.dpsf import eye_bank
from rays_vfx.dpsf.bank import DpsfBank, uniform_planes
from rays_vfx.dpsf.thin_lens import plane_step_diopters, thin_lens_bank
from rays_vfx.errors import InputError, NumericalError
from rays_vfx.io.color import ColorOptions, ColorPipeline, pipeline_for
from rays_vfx.io.deep import DeepFrame, is_deep, read_deep
from rays_vfx.io.exr import (
    COLOR_LIMIT,
    ChannelRef,
    FlatFrame,
    aov_channels,
    depth_to_metres,
    header_of,
    read_flat,
    write_like,
    write_rgba_z,
)
from rays_vfx.optics.eye import EyeView, pixel_pitch_rad
from rays_vfx.optics.lens import ThinLens, planar_depth_from_ray_distance
from rays_vfx.pipeline.writer import Deliver, run_now
from rays_vfx.render.composite import RenderSettings, defocus
from rays_vfx.render.convolve import SpectrumCache
from rays_vfx.render.deep import defocus_deep
from rays_vfx.render.planes import inverse_depth, visible_range_diopters

DepthKind = Literal["planar", "distance"]
#: What happens to channels other than colour, alpha and depth: "defocus" (ID and cryptomatte channels are still
#: passed through) or "passthrough" (all untouched).
AovMode = Literal["defocus", "passthrough"]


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
    """Depth-plane spacing: blur-diameter step between neighbouring planes, and a cap on their number.

    The 1.5 px default: against the Cycles truth suite (tests/truth) it scores as 1 px does (occluder 42.9/40.0 dB
    against 43.1/39.9 overall/edges, near_focus 46.3/43.4 against 46.2/43.4) with a third fewer planes; 2 px
    loses 0.5-2 dB. Between planes a pixel's blur is interpolated linearly (see rays_vfx.render.planes)."""

    coc_step_px: float = 1.5
    max_planes: int = 256


@dataclass
class FrameReport:
    """What a render did: planes used, the bank, and seconds spent per stage."""

    planes: int
    step_diopters: float
    largest_kernel_px: float
    seconds: dict[str, float] = field(default_factory=dict)


FrameOptics = ThinLens | EyeView


class BankCache:
    """DPSF banks of recent frames, keyed by the optics and the planes (bounded): a sequence whose optics do not
    change between frames builds its bank once."""

    def __init__(self, max_entries: int = 8) -> None:
        self._entries: dict[tuple, DpsfBank] = {}
        self.max_entries = max_entries
        self.builds = 0

    def get(self, optics: FrameOptics, width: int, diopters: np.ndarray, build: Callable[[], DpsfBank]) -> DpsfBank:
        key = (optics, width, diopters.tobytes())
        if key not in self._entries:
            if len(self._entries) >= self.max_entries:
                self._entries.pop(next(iter(self._entries)))
            self._entries[key] = build()
            self.builds += 1
        return self._entries[key]


def read_frame(path: Path | str, channels: ChannelOptions) -> FlatFrame:
    """Read a flat EXR frame with the job's channel choices."""
    return read_flat(
        path,
        rgba_layer=channels.rgba_layer,
        depth_channel=channels.depth_channel,
        rgba_part=channels.rgba_part,
        depth_part=channels.depth_part,
    )


def frame_depth_m(frame: FlatFrame, optics: FrameOptics, depth: DepthOptions) -> np.ndarray:
    """The frame's planar depth in metres (inf = far), validated."""
    metres = depth_to_metres(frame.depth_raw, frame.rgba[..., 3], unit_m=depth.unit_m, path=frame.path)
    if depth.kind == "distance":
        focal_mm, film_mm = (
            (optics.focal_length_mm, optics.sensor_width_mm)
            if isinstance(optics, ThinLens)
            else optics.pinhole_camera_mm
        )
        film = frame.film
        metres = planar_depth_from_ray_distance(metres, focal_mm, film_mm, film_width_px=film.width_px,
                                                film_height_px=film.height_px,
                                                data_origin_px=(film.data_x_px, film.data_y_px))  # fmt: skip
    return metres


def frame_bank(
    optics: FrameOptics,
    depth_m: np.ndarray,
    alpha: np.ndarray,
    planes: PlaneOptions,
    banks: BankCache | None = None,
    *,
    width: int | None = None,
    where: str = "frame",
) -> DpsfBank:
    """Planes uniform in diopters over the frame's visible depths, anchored on the focus (a lens's focus, an
    eye's accommodation), and their kernels. A lens spaces them by blur steps, an eye by ``plane_step_diopters``.
    ``width`` is the frame's (default: ``depth_m``'s, which for deep samples is just a list of depths)."""
    width = width or depth_m.shape[1]
    far, near = visible_range_diopters(inverse_depth(depth_m), alpha, where)
    if isinstance(optics, ThinLens):
        step = plane_step_diopters(optics, width, planes.coc_step_px)
        anchor = optics.focus_diopters
    else:
        step, anchor = optics.plane_step_diopters, optics.eye.accommodation_diopters
    diopters = uniform_planes(far, near, step, anchor_diopters=anchor, max_planes=planes.max_planes)

    def build() -> DpsfBank:
        if isinstance(optics, ThinLens):
            return thin_lens_bank(optics, width, diopters)
        pitch = pixel_pitch_rad(optics.fov_deg, width)
        return eye_bank(optics.eye, diopters, pitch, optics.wavelengths_nm, method=optics.method)

    return (banks or BankCache()).get(optics, width, diopters, build)


def optics_attributes(optics: FrameOptics, bank: DpsfBank) -> dict[str, str | float | int]:
    """EXR header attributes recording the optics of a render."""
    common: dict[str, str | float | int] = {
        "rays:software": f"rays_vfx {__version__}",
        "rays:method": bank.method,
        "rays:planes": len(bank.diopters),
        "rays:planeStepDiopters": float(bank.step_diopters),
    }
    if isinstance(optics, ThinLens):
        return common | {
            "rays:focalLengthMm": float(optics.focal_length_mm),
            "rays:fNumber": float(optics.f_number),
            "rays:focusDistanceM": float(optics.focus_distance_m),
            "rays:sensorWidthMm": float(optics.sensor_width_mm),
            "rays:apertureBlades": int(optics.blades),
        }
    eye = optics.eye
    return common | {
        "rays:eye": optics.description or eye.wavefront.source,
        "rays:pupilDiameterMm": float(eye.pupil_diameter_mm),
        "rays:focusDistanceM": float(eye.focus_distance_m),
        "rays:fovDeg": float(optics.fov_deg),
        "rays:wavelengthsNm": ",".join(f"{w:g}" for w in optics.wavelengths_nm),
    }


def defocus_aovs(
    frame: FlatFrame, depth_m: np.ndarray, bank: DpsfBank, settings: RenderSettings, cache: SpectrumCache | None
) -> dict[ChannelRef, np.ndarray]:
    """Defocus the frame's AOVs with exactly the beauty's planes, weights, fill and coverage: three channels at a
    time ride in the colour slots beside the beauty's own alpha and depth."""
    refs = aov_channels(frame)
    alpha = frame.rgba[..., 3]
    out: dict[ChannelRef, np.ndarray] = {}
    for start in range(0, len(refs), 3):
        group = refs[start : start + 3]
        stack = np.zeros_like(frame.rgba)
        sources = [frame.parts[ref.part].pixels[..., ref.channel] for ref in group]  # type: ignore[index]
        for k, (ref, values) in enumerate(zip(group, sources, strict=True)):
            finite = np.isfinite(values)
            huge = np.count_nonzero(np.abs(values[finite]) > COLOR_LIMIT)
            if huge:
                raise InputError(f"{frame.path}: AOV {ref.name} has {huge} value(s) beyond ±{COLOR_LIMIT:g}")
            stack[..., k] = np.where(finite, values, 0.0)
        stack[..., 3] = alpha
        blurred = defocus(stack, depth_m, bank, settings, cache)
        for k, (ref, values) in enumerate(zip(group, sources, strict=True)):
            out[ref] = np.where(np.isfinite(values), blurred[..., k], values)  # a NaN stays where it was
    return out


def refuse_non_finite(target: Path | str, images: dict[str, np.ndarray]) -> None:
    """The last check before a rendered frame is written: every value finite (inputs were checked, so a
    non-finite value here is a bug, reported instead of written)."""
    for name, values in images.items():
        bad = int(np.count_nonzero(~np.isfinite(values)))
        if bad:
            raise NumericalError(
                f"{target}: the render produced {bad} non-finite value(s) in {name} from finite input; nothing "
                "was written (a bug: please report it with the input)"
            )


def render_file(
    in_path: Path | str,
    out_path: Path | str,
    optics: FrameOptics,
    *,
    depth: DepthOptions = DepthOptions(),  # noqa: B008 (frozen dataclasses)
    channels: ChannelOptions = ChannelOptions(),  # noqa: B008
    planes: PlaneOptions = PlaneOptions(),  # noqa: B008
    settings: RenderSettings = RenderSettings(),  # noqa: B008
    cache: SpectrumCache | None = None,
    banks: BankCache | None = None,
    color: ColorPipeline | None = None,
    attributes: dict[str, str | float | int] | None = None,
    aov_mode: AovMode = "defocus",
    deliver: Deliver = run_now,
) -> FrameReport:
    """Defocus one EXR frame through a thin lens or an eye and write it in the input's channel layout.
    ``deliver`` runs the write (now, or on a :class:`rays_vfx.pipeline.writer.BackgroundWriter`)."""
    clock = time.perf_counter()
    seconds: dict[str, float] = {}

    def lap(stage: str) -> None:
        nonlocal clock
        now = time.perf_counter()
        seconds[stage] = now - clock
        clock = now

    if is_deep(in_path):
        return render_deep_file(
            in_path, out_path, optics, depth, channels, planes, settings, cache, banks, color, attributes, deliver
        )
    frame = read_frame(in_path, channels)
    depth_m = frame_depth_m(frame, optics, depth)
    color = color or pipeline_for(ColorOptions(), frame.parts[frame.layout.color[0].part].spec, out_path)
    lap("read")
    bank = frame_bank(optics, depth_m, frame.rgba[..., 3], planes, banks, width=frame.film.width_px, where=str(in_path))
    lap("bank")
    result = defocus(color.linearise(frame.rgba), depth_m, bank, settings, cache)
    aovs = defocus_aovs(frame, depth_m, bank, settings, cache) if aov_mode == "defocus" else {}
    refuse_non_finite(out_path, {"colour": result})
    refuse_non_finite(out_path, {ref.name: values[np.isfinite(frame.parts[ref.part].pixels[..., ref.channel])]
                                 for ref, values in aovs.items()})  # fmt: skip
    lap("defocus")
    attributes = optics_attributes(optics, bank) | {"rays:color": color.describe()} | (attributes or {})
    deliver(partial(color.write, out_path, result, attributes, partial(write_like, frame, result, out_path,
                                                                       channels=aovs)))  # fmt: skip
    lap("write")
    max_blur = max(k.shape[-1] for k in bank.kernels)
    return FrameReport(len(bank.diopters), bank.step_diopters, float(max_blur), seconds)


def deep_bank(optics: FrameOptics, deep: DeepFrame, planes: PlaneOptions, banks: BankCache | None = None) -> DpsfBank:
    """The DPSF bank over a deep frame's sample depths."""
    sample_depths = deep.z[None, :]
    return frame_bank(
        optics, sample_depths, np.ones_like(sample_depths), planes, banks, width=deep.width, where=str(deep.path)
    )


def nearest_depth(deep: DeepFrame) -> np.ndarray:
    """Per pixel, the depth of the nearest sample (H, W; inf where there is none): the flat output's Z."""
    nearest = np.full(deep.height * deep.width, np.inf, dtype=np.float32)
    np.minimum.at(nearest, deep.pixel, deep.z)
    return nearest.reshape(deep.height, deep.width)


def render_deep_file(
    in_path: Path | str,
    out_path: Path | str,
    optics: FrameOptics,
    depth: DepthOptions,
    channels: ChannelOptions,
    planes: PlaneOptions,
    settings: RenderSettings,
    cache: SpectrumCache | None,
    banks: BankCache | None,
    color: ColorPipeline | None,
    attributes: dict[str, str | float | int] | None,
    deliver: Deliver = run_now,
) -> FrameReport:
    """Defocus a deep EXR (exact occlusion from its samples) into a flat RGBA + Z EXR (Z: the nearest sample)."""
    start = time.perf_counter()
    if depth.kind != "planar":
        raise InputError(f"{in_path}: deep input needs planar depth (Z/ZBack), not --depth-kind {depth.kind}")
    if channels.rgba_part or channels.depth_part:
        raise InputError(f"{in_path}: deep input is read from its first part; --rgba-part/--depth-part do not apply")
    deep = read_deep(in_path, depth_unit_m=depth.unit_m, rgba_layer=channels.rgba_layer,
                     depth_channel=channels.depth_channel)  # fmt: skip
    color = color or pipeline_for(ColorOptions(), header_of(in_path), out_path)
    deep.rgba = color.linearise(deep.rgba[None])[0]
    read_s = time.perf_counter() - start
    bank = deep_bank(optics, deep, planes, banks)
    result = defocus_deep(deep, bank, settings, cache)
    refuse_non_finite(out_path, {"colour": result})
    render_s = time.perf_counter() - start - read_s
    header = optics_attributes(optics, bank) | {"rays:color": color.describe(), "rays:deepSamples": len(deep.z)}
    header |= attributes or {}
    z = nearest_depth(deep)
    deliver(partial(color.write, out_path, result, header, partial(write_rgba_z, out_path, result, z)))
    seconds = {"read": read_s, "defocus": render_s, "write": time.perf_counter() - start - read_s - render_s}
    return FrameReport(len(bank.diopters), bank.step_diopters, float(max(k.shape[-1] for k in bank.kernels)), seconds)
