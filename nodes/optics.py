"""Camera and Eye: the optics of a frame, from parameters or a USD stage."""

from __future__ import annotations

import math
from typing import Any

from rays_vfx import params
from rays_vfx.io.usd import camera_sample, eye_at, find_camera, open_stage
from rays_vfx.io.wavefront_files import load_wavefront
from rays_vfx.optics.eye import Eye as EyeModel
from rays_vfx.optics.eye import EyeView
from rays_vfx.optics.lens import ThinLens
from rays_vfx.pipeline.node import Node, Plug


class Camera(Node):
    """A thin lens: from a USD camera at the frame's time code when ``usd`` is set (None for fStop = 0), else from
    the lens parameters."""

    plugs = {
        "usd": Plug(str, "", "USD stage holding the camera; empty uses the parameters below"),
        "camera": Plug(str, "", "camera prim path (empty: the only camera)"),
    } | {p.name: Plug.declared(p.name) for p in params.LENS}

    def depends_on_frame(self) -> bool:  # only a USD camera is time-sampled
        return bool(self.params["usd"])

    def compute(self, inputs: dict[str, Any], frame: int) -> ThinLens | None:
        p = self.params
        if p["usd"]:
            stage = open_stage(p["usd"])
            return camera_sample(find_camera(stage, p["camera"] or None), frame).lens()
        return ThinLens(**{declared.name: p[declared.name] for declared in params.LENS})


class Eye(Node):
    """A viewer's eye: a preset or wavefront file (or a USD prim with RaysEyeAPI) seeing the frame's field of
    view."""

    plugs = {
        "eye": Plug(str, "aberration_free", "preset name or wavefront file"),
        "usd": Plug(str, "", "USD stage holding an eye prim (overrides 'eye')"),
        "eye_prim": Plug(str, "", "prim with RaysEyeAPI in 'usd'"),
        "pupil_mm": Plug.declared("pupil_mm", default=5.0),
        "focus_distance_m": Plug.declared("focus_distance_m", default=2.0, doc="accommodation distance (m)"),
        "fov_deg": Plug.declared("fov_deg", default=46.0),
        "method": Plug.declared("method"),
        "wavelengths_nm": Plug.declared("wavelengths_nm"),
        "plane_step_d": Plug.declared("plane_step_d"),
    }

    def depends_on_frame(self) -> bool:  # only a USD eye's accommodation is time-sampled
        return bool(self.params["usd"])

    def compute(self, inputs: dict[str, Any], frame: int) -> EyeView:
        p = self.params
        wavelengths = params.wavelengths(p["wavelengths_nm"], "Eye.wavelengths_nm")
        if p["usd"]:
            stage = open_stage(p["usd"])
            seen, wavelengths, method, description = eye_at(stage.GetPrimAtPath(p["eye_prim"]), frame)
            return EyeView(seen, p["fov_deg"], method, wavelengths, p["plane_step_d"], description)
        wavefront, description = load_wavefront(p["eye"])
        focus = math.inf if p["focus_distance_m"] <= 0 else p["focus_distance_m"]
        seen = EyeModel(wavefront, p["pupil_mm"], focus, wavefront.wavelength_nm or 555.0)
        return EyeView(seen, p["fov_deg"], p["method"], wavelengths, p["plane_step_d"], description)
