"""A shot from USD: the camera's time-sampled lens (and an eye's accommodation) drive a frame sequence.

Settings come from the stage's RaysShotAPI prim where it has one; every one can be overridden by the caller
(the command line). USD time code = frame + the shot's ``timeCodeOffset`` (0: frames and time codes match).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from rays_vfx.errors import InputError
from rays_vfx.io.sequence import parse_frames
from rays_vfx.io.usd import camera_sample, eye_at, find_camera, find_shot, open_stage, shot_settings
from rays_vfx.pipeline.job import EyeView, FrameOptics
from rays_vfx.pipeline.sequence import SequenceJob


def usd_sequence_job(
    usd_path: Path | str,
    base: SequenceJob,
    *,
    camera: str | None = None,
    eye: str | None = None,
    frames: str | None = None,
    plane_step_diopters: float = 0.25,
) -> SequenceJob:
    """``base`` with the shot's patterns and frames (where ``base`` leaves them empty) and per-frame optics."""
    stage = open_stage(usd_path)
    shot = find_shot(stage)
    settings = shot_settings(shot) if shot else None
    camera_prim = find_camera(stage, camera or (settings.camera if settings else None))
    eye_path = eye or (settings.eye if settings else None)
    if eye_path is None and camera_prim.HasAPI("RaysEyeAPI"):
        eye_path = str(camera_prim.GetPath())
    eye_prim = stage.GetPrimAtPath(eye_path) if eye_path else None
    if eye_path and not eye_prim:
        raise InputError(f"{usd_path}: no eye prim at {eye_path}")
    offset = settings.time_code_offset if settings else 0.0
    frame_text = frames or (settings.frames if settings else "")
    if not frame_text:
        start, end = stage.GetStartTimeCode(), stage.GetEndTimeCode()
        frame_text = f"{int(start - offset)}-{int(end - offset)}"

    camera_path = camera_prim.GetPath()

    def optics_at(frame: int) -> FrameOptics | None:  # holds the stage: prims expire with it
        sample = camera_sample(stage.GetPrimAtPath(camera_path), frame + offset)
        if eye_path is not None:
            seen_by, wavelengths, method, description = eye_at(stage.GetPrimAtPath(eye_path), frame + offset)
            return EyeView(seen_by, sample.fov_deg, method, wavelengths, plane_step_diopters, description)
        return sample.lens()

    input_pattern = base.input_pattern or (settings.input if settings else "")
    output_pattern = base.output_pattern or (settings.output if settings else "")
    if not input_pattern or not output_pattern:
        raise InputError(f"{usd_path}: no input or output pattern (give them, or author a RaysShotAPI prim)")
    return replace(
        base, input_pattern=input_pattern, output_pattern=output_pattern, frames=parse_frames(frame_text),
        optics_at=optics_at,
    )  # fmt: skip
