"""Camera and Eye: the optics of a frame, from parameters or a USD stage."""

from __future__ import annotations

import math
from typing import Any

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
        "focal_length_mm": Plug(float, 50.0, "focal length (mm)"),
        "f_number": Plug(float, 2.8, "f-number"),
        "focus_distance_m": Plug(float, 3.0, "planar distance in focus (m)"),
        "sensor_width_mm": Plug(float, 36.0, "film-back width (mm)"),
        "blades": Plug(int, 0, "aperture blades (0: circular)"),
    }

    def depends_on_frame(self) -> bool:  # only a USD camera is time-sampled
        return bool(self.params["usd"])

    def compute(self, inputs: dict[str, Any], frame: int) -> ThinLens | None:
        p = self.params
        if p["usd"]:
            stage = open_stage(p["usd"])
            return camera_sample(find_camera(stage, p["camera"] or None), frame).lens()
        return ThinLens(p["focal_length_mm"], p["f_number"], p["focus_distance_m"], p["sensor_width_mm"], p["blades"])


class Eye(Node):
    """A viewer's eye: a preset or wavefront file (or a USD prim with RaysEyeAPI) seeing the frame's field of
    view."""

    plugs = {
        "eye": Plug(str, "aberration_free", "preset name or wavefront file"),
        "usd": Plug(str, "", "USD stage holding an eye prim (overrides 'eye')"),
        "eye_prim": Plug(str, "", "prim with RaysEyeAPI in 'usd'"),
        "pupil_mm": Plug(float, 5.0, "simulation pupil (mm)"),
        "focus_distance_m": Plug(float, 2.0, "accommodation distance (m)"),
        "fov_deg": Plug(float, 46.0, "horizontal field of view of the frame (degrees)"),
        "method": Plug(str, "ray", "DPSF method: 'ray' or 'wave'"),
        "wavelengths_nm": Plug(str, "450,550,610", "wavelengths, comma-separated"),
        "plane_step_d": Plug(float, 0.25, "plane spacing (diopters)"),
    }

    def depends_on_frame(self) -> bool:  # only a USD eye's accommodation is time-sampled
        return bool(self.params["usd"])

    def compute(self, inputs: dict[str, Any], frame: int) -> EyeView:
        p = self.params
        wavelengths = tuple(float(w) for w in p["wavelengths_nm"].split(","))
        if p["usd"]:
            stage = open_stage(p["usd"])
            seen, wavelengths, method, description = eye_at(stage.GetPrimAtPath(p["eye_prim"]), frame)
            return EyeView(seen, p["fov_deg"], method, wavelengths, p["plane_step_d"], description)
        wavefront, description = load_wavefront(p["eye"])
        focus = math.inf if p["focus_distance_m"] <= 0 else p["focus_distance_m"]
        seen = EyeModel(wavefront, p["pupil_mm"], focus, wavefront.wavelength_nm or 555.0)
        return EyeView(seen, p["fov_deg"], p["method"], wavelengths, p["plane_step_d"], description)
