"""Frame sequences: one optics per frame (a rack focus, an eye accommodating), frames rendered one by one, DPSF
banks reused while the optics and the planes stay the same."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from rays_vfx.errors import InputError
from rays_vfx.io.color import ColorOptions, ColorPipeline, write_display
from rays_vfx.io.exr import read_flat, read_parts, write_like
from rays_vfx.io.sequence import frame_path, is_sequence
from rays_vfx.pipeline.job import (
    BankCache,
    ChannelOptions,
    DepthOptions,
    FrameOptics,
    FrameReport,
    PlaneOptions,
    render_file,
)
from rays_vfx.render.composite import RenderSettings
from rays_vfx.render.convolve import SpectrumCache


@dataclass(frozen=True)
class SequenceJob:
    """Render ``frames`` from ``input_pattern`` to ``output_pattern``; ``optics_at(frame)`` gives each frame's
    optics, or None for no depth of field (the frame is passed through)."""

    input_pattern: str
    output_pattern: str
    frames: list[int]
    optics_at: Callable[[int], FrameOptics | None]
    depth: DepthOptions = DepthOptions()
    channels: ChannelOptions = ChannelOptions()
    planes: PlaneOptions = PlaneOptions()
    settings: RenderSettings = RenderSettings()
    color: ColorOptions = ColorOptions()
    banks: BankCache = field(default_factory=BankCache, compare=False)
    spectra: SpectrumCache = field(default_factory=SpectrumCache, compare=False)


def render_sequence(job: SequenceJob) -> Iterator[tuple[int, FrameReport | None]]:
    """Render frame by frame, yielding (frame, report); the report is None for a passed-through frame."""
    if len(job.frames) > 1 and not is_sequence(job.output_pattern):
        raise InputError(
            f"output {job.output_pattern!r} has no frame pattern (####, %04d or $F4) but {len(job.frames)} frames "
            "are rendered"
        )
    color = color_for(job)  # every processor the job needs, before frame 1
    for frame in job.frames:
        source = frame_path(job.input_pattern, frame)
        target = frame_path(job.output_pattern, frame)
        optics = job.optics_at(frame)
        if optics is None:
            flat = read_flat(
                source,
                rgba_layer=job.channels.rgba_layer,
                depth_channel=job.channels.depth_channel,
                rgba_part=job.channels.rgba_part,
                depth_part=job.channels.depth_part,
            )
            attributes = {"rays:method": "none (fStop = 0: no depth of field)"}
            if color.display_referred:
                write_display(target, color.for_display(color.linearise(flat.rgba)), attributes)
            else:
                write_like(flat, color.linearise(flat.rgba), target, attributes=attributes)
            yield frame, None
            continue
        report = render_file(
            source, target, optics, depth=job.depth, channels=job.channels, planes=job.planes,
            settings=job.settings, cache=job.spectra, banks=job.banks, color=color,
        )  # fmt: skip
        yield frame, report


def color_for(job: SequenceJob) -> ColorPipeline:
    """The job's colour processors, from its options and the first input frame's header."""
    first = frame_path(job.input_pattern, job.frames[0])
    parts = read_parts(first, pixels=False)
    part = next((p for p in parts if job.channels.rgba_part in (None, p.name)), parts[0])
    value = part.spec.getattribute("oiio:ColorSpace")
    target = frame_path(job.output_pattern, job.frames[0])
    return ColorPipeline(job.color, file_colorspace=str(value) if value else None, output_path=target)
