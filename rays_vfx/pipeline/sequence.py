"""Frame sequences: one optics per frame (a rack focus, an eye accommodating), frames rendered one by one, DPSF
banks reused while the optics and the planes stay the same.

Resume: every output frame records ``rays:jobHash``, a hash of its input file's bytes, its optics and every
setting that changes pixels, the OCIO config's content and the code's identity. A rerun skips frames whose
output carries the same hash and whose pixels all decode (a frame truncated after it was written is rendered
again), and renders the others; a crash leaves at most a hidden temporary file, which is removed (found by its
exact name). ``overwrite`` renders everything again. An output that is one of the job's inputs is refused
before anything is read.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from rays_vfx import __version__
from rays_vfx.errors import InputError, MissingFileError
from rays_vfx.io.color import ColorOptions, ColorPipeline, pipeline_for
from rays_vfx.io.exr import header_of, is_complete, recorded_attribute, write_like
from rays_vfx.io.paths import refuse_overwriting_inputs, remove_stale_temporaries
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
    #: Files the job reads besides its frames (a USD stage, an eye file): never written either.
    other_inputs: tuple[Path, ...] = ()
    #: Header attributes of each frame beside the optics (a USD shot's stage, camera and time code).
    attributes_at: Callable[[int], dict[str, str | float | int]] | None = None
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
    refuse_overwriting_inputs(
        [frame_path(job.input_pattern, f) for f in job.frames] + list(job.other_inputs),
        [frame_path(job.output_pattern, f) for f in job.frames],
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
            if not job.overwrite and recorded_attribute(target, "rays:jobHash") == key and is_complete(target):
                yield frame, "up to date", None
                continue
            attributes = {"rays:jobHash": key, "rays:inputHash": input_hash}
            attributes |= job.attributes_at(frame) if job.attributes_at else {}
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
    """Hash of everything that decides a frame's pixels: the input's bytes (their hash), the optics, every
    setting, the OCIO config's content (its cache ID) and the code's identity (a hash of the package's source)."""
    settings = (repr(optics), job.depth, job.channels, job.planes, job.settings, job.aov_mode, color.describe(),
                color.config_id, code_identity())  # fmt: skip
    return hashlib.sha1((input_hash + repr(settings)).encode()).hexdigest()


@functools.cache
def code_identity() -> str:
    """SHA-1 over rays_vfx's own source and data files (names and bytes): any change to the code that computes
    pixels changes it, whatever the version number says."""
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha1(__version__.encode())
    for path in sorted(p for p in root.rglob("*") if p.suffix in (".py", ".json", ".usda") and p.is_file()):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def color_for(job: SequenceJob) -> ColorPipeline:
    """The job's colour processors, from its options and the first input frame's header."""
    first = frame_path(job.input_pattern, job.frames[0])
    target = frame_path(job.output_pattern, job.frames[0])
    header = header_of(first, job.channels.rgba_part) if first.is_file() else None
    return pipeline_for(job.color, header, target)
