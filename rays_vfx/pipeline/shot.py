"""A shot from USD: the camera's time-sampled lens (and an eye's accommodation) drive a frame sequence.

Settings come from the stage's RaysShotAPI prim where it has one; every one can be overridden by the caller
(the command line). A lens or eye parameter given by the caller overrides the stage's value on every frame, and
the output header lists the overrides (``rays:overrides``) beside the stage, camera and time code
(``rays:usdStage``, ``rays:usdCamera``, ``rays:usdTimeCode``). USD time code = frame + the shot's
``timeCodeOffset`` (0: frames and time codes match).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rays_vfx import params
from rays_vfx.errors import InputError
from rays_vfx.io.sequence import parse_frames
from rays_vfx.io.usd import camera_sample, eye_at, find_camera, find_shot, has_api, open_stage, shot_settings
from rays_vfx.io.wavefront_files import load_wavefront
from rays_vfx.optics.eye import EyeView
from rays_vfx.optics.lens import ThinLens
from rays_vfx.pipeline.job import FrameOptics
from rays_vfx.pipeline.sequence import SequenceJob

_LENS_FIELDS = {p.name for p in params.LENS}


def apply_overrides(optics: FrameOptics | None, overrides: Mapping[str, Any]) -> FrameOptics | None:
    """``optics`` with the caller's parameter values in place of the stage's (names as in
    :mod:`rays_vfx.params`; ``eye`` a preset or file, ``plane_step_d`` the eye's plane spacing)."""
    if optics is None or not overrides:
        return optics
    if isinstance(optics, ThinLens):
        return dataclasses.replace(optics, **{k: v for k, v in overrides.items() if k in _LENS_FIELDS})
    eye = optics.eye
    if "eye" in overrides:
        eye = dataclasses.replace(eye, wavefront=load_wavefront(overrides["eye"])[0])
    eye_changes = {"pupil_mm": "pupil_diameter_mm", "focus_distance_m": "focus_distance_m"}
    eye = dataclasses.replace(eye, **{field: overrides[k] for k, field in eye_changes.items() if k in overrides})
    if overrides.get("no_lca"):
        eye = dataclasses.replace(eye, chromatic_aberration=False)
    if overrides.get("no_sce"):
        eye = dataclasses.replace(eye, stiles_crawford=False)
    view = {"fov_deg": "fov_deg", "method": "method", "plane_step_d": "plane_step_diopters"}
    changes: dict[str, Any] = {field: overrides[k] for k, field in view.items() if k in overrides}
    if "wavelengths_nm" in overrides:
        changes["wavelengths_nm"] = params.wavelengths(overrides["wavelengths_nm"])
    return dataclasses.replace(optics, eye=eye, **changes)


def usd_sequence_job(
    usd_path: Path | str,
    base: SequenceJob,
    *,
    camera: str | None = None,
    eye: str | None = None,
    frames: str | None = None,
    overrides: Mapping[str, Any] | None = None,
    allowed_roots: str | None = None,
) -> SequenceJob:
    """``base`` with the shot's patterns and frames (where ``base`` leaves them empty) and per-frame optics."""
    overrides = dict(overrides or {})
    stage = open_stage(usd_path, allowed_roots)
    shot = find_shot(stage)
    settings = shot_settings(shot) if shot else None
    camera_prim = find_camera(stage, camera or (settings.camera if settings else None))
    eye_path = eye or (settings.eye if settings else None)
    if eye_path is None and has_api(camera_prim, "RaysEyeAPI"):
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
            step = params.param("plane_step_d").default
            optics: FrameOptics | None = EyeView(seen_by, sample.fov_deg, method, wavelengths, step, description)
        else:
            optics = sample.lens()
        return apply_overrides(optics, overrides)

    given = ", ".join(f"{params.param(k).flag if k in params.BY_NAME else '--' + k}={v}"
                      for k, v in sorted(overrides.items()))  # fmt: skip
    header = {"rays:usdStage": str(Path(usd_path).resolve()), "rays:usdCamera": str(camera_path)}
    header |= {"rays:usdEye": eye_path} if eye_path else {}
    header |= {"rays:overrides": given} if given else {}

    def attributes_at(frame: int) -> dict[str, str | float | int]:
        return header | {"rays:usdTimeCode": float(frame + offset)}

    input_pattern = base.input_pattern or (settings.input if settings else "")
    output_pattern = base.output_pattern or (settings.output if settings else "")
    if not input_pattern or not output_pattern:
        raise InputError(f"{usd_path}: no input or output pattern (give them, or author a RaysShotAPI prim)")
    return dataclasses.replace(
        base, input_pattern=input_pattern, output_pattern=output_pattern, frames=parse_frames(frame_text),
        optics_at=optics_at, attributes_at=attributes_at, other_inputs=(*base.other_inputs, Path(usd_path)),
    )  # fmt: skip
