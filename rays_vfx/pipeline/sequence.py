"""Frame sequences: one optics per frame (a rack focus, an eye accommodating), frames rendered one by one, DPSF
banks reused while the optics and the planes stay the same.

Resume: every output frame records ``rays:jobHash``, a hash of its input file's bytes, its optics and every
setting that changes pixels, and the software version. A rerun skips frames whose output already carries the
same hash (frames are written atomically, so an existing output is complete) and renders the others; a crash
leaves at most a hidden temporary file, which is removed. ``overwrite`` renders everything again.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from rays_vfx import __version__
from rays_vfx.errors import InputError, MissingFileError
from rays_vfx.io.color import ColorOptions, ColorPipeline
from rays_vfx.io.deep import is_deep
from rays_vfx.io.exr import read_parts, recorded_attribute, write_like
from rays_vfx.io.sequence import frame_path, is_sequence
from rays_vfx.pipeline.job import (
    AovMode,
    BankCache,
    ChannelOptions,
    DepthOptions,
    FrameOptics,
    FrameReport,
    PlaneOptions,
    read_frame,
    render_file,
)
from rays_vfx.pipeline.writer import BackgroundWriter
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
    overwrite: bool = False
    aov_mode: AovMode = "defocus"
    banks: BankCache = field(default_factory=BankCache, compare=False)
    spectra: SpectrumCache = field(default_factory=SpectrumCache, compare=False)


def render_sequence(job: SequenceJob) -> Iterator[tuple[int, str, FrameReport | None]]:
    """Render frame by frame, yielding (frame, status, report): status is "rendered", "passed through" (no depth
    of field; report None) or "up to date" (resumed; report None)."""
    if len(job.frames) > 1 and not is_sequence(job.output_pattern):
        raise InputError(
            f"output {job.output_pattern!r} has no frame pattern (####, %04d or $F4) but {len(job.frames)} frames "
            "are rendered"
        )
    return _frames(job, color_for(job))  # every check and processor before frame 1, not when iteration starts


def _frames(job: SequenceJob, color: ColorPipeline) -> Iterator[tuple[int, str, FrameReport | None]]:
    with BackgroundWriter() as writer:  # frame N is written while frame N + 1 renders
        for frame in job.frames:
            source = frame_path(job.input_pattern, frame)
            target = frame_path(job.output_pattern, frame)
            remove_stale_temporaries(target)
            optics = job.optics_at(frame)
            if not source.is_file():
                raise MissingFileError(f"{source}: no such input frame")
            input_hash = file_hash(source)
            key = job_hash(job, input_hash, optics, color)
            if not job.overwrite and recorded_attribute(target, "rays:jobHash") == key:
                yield frame, "up to date", None
                continue
            attributes = {"rays:jobHash": key, "rays:inputHash": input_hash}
            if optics is None:
                flat = read_frame(source, job.channels)
                attributes["rays:method"] = "none (fStop = 0: no depth of field)"
                linear = color.linearise(flat.rgba)
                writer.submit(partial(color.write, target, linear, attributes, partial(write_like, flat, linear,
                                                                                         target)))  # fmt: skip
                yield frame, "passed through", None
                continue
            report = render_file(
                source, target, optics, depth=job.depth, channels=job.channels, planes=job.planes,
                settings=job.settings, cache=job.spectra, banks=job.banks, color=color, attributes=attributes,
                aov_mode=job.aov_mode, deliver=writer.submit,
            )  # fmt: skip
            yield frame, "rendered", report


def file_hash(path: Path) -> str:
    """SHA-1 of a file's bytes."""
    digest = hashlib.sha1()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def job_hash(job: SequenceJob, input_hash: str, optics: FrameOptics | None, color: ColorPipeline) -> str:
    """Hash of everything that decides a frame's pixels: the input's bytes (their hash), optics and settings."""
    settings = (repr(optics), job.depth, job.channels, job.planes, job.settings, job.aov_mode, color.describe(),
                __version__)  # fmt: skip
    return hashlib.sha1((input_hash + repr(settings)).encode()).hexdigest()


def remove_stale_temporaries(target: Path) -> None:
    """Delete temporary files a killed writer left beside ``target`` (their writer's process is gone)."""
    for stale in target.parent.glob(f".{target.stem}.tmp*{target.suffix}") if target.parent.is_dir() else []:
        pid = stale.name[len(target.stem) + 5 : -len(target.suffix)]
        if pid.isdigit() and not Path(f"/proc/{pid}").exists():
            stale.unlink(missing_ok=True)


def color_for(job: SequenceJob) -> ColorPipeline:
    """The job's colour processors, from its options and the first input frame's header."""
    first = frame_path(job.input_pattern, job.frames[0])
    if is_deep(first):
        return ColorPipeline(job.color, file_colorspace=None, output_path=frame_path(job.output_pattern, job.frames[0]))
    parts = read_parts(first, pixels=False)
    part = next((p for p in parts if job.channels.rgba_part in (None, p.name)), parts[0])
    value = part.spec.getattribute("oiio:ColorSpace")
    target = frame_path(job.output_pattern, job.frames[0])
    return ColorPipeline(job.color, file_colorspace=str(value) if value else None, output_path=target)
