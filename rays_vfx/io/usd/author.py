"""Authoring USD cameras in a stage's own units: the inverse of :func:`rays_vfx.io.usd.read.camera_sample`."""

from __future__ import annotations

from pxr import Usd, UsdGeom

from rays_vfx.io.usd.folders import meters_per_unit


def author_camera(
    stage: Usd.Stage,
    prim_path: str,
    *,
    focal_length_mm: float,
    horizontal_aperture_mm: float,
    vertical_aperture_mm: float,
    f_number: float,
    focus_distance_m: dict[float, float] | float,
) -> Usd.Prim:
    """Define a UsdGeom.Camera in the stage's own units (the inverse of :func:`camera_sample`); a dict of
    ``focus_distance_m`` is authored as time samples (time code → metres)."""
    mpu = meters_per_unit(stage)
    tenths_per_mm = 1.0 / (mpu * 100.0)
    camera = UsdGeom.Camera.Define(stage, prim_path)
    camera.CreateFocalLengthAttr(focal_length_mm * tenths_per_mm)
    camera.CreateHorizontalApertureAttr(horizontal_aperture_mm * tenths_per_mm)
    camera.CreateVerticalApertureAttr(vertical_aperture_mm * tenths_per_mm)
    camera.CreateFStopAttr(f_number)
    focus = camera.CreateFocusDistanceAttr()
    samples = focus_distance_m if isinstance(focus_distance_m, dict) else {Usd.TimeCode.Default(): focus_distance_m}
    for time, metres in samples.items():
        focus.Set(metres / mpu, time)
    return camera.GetPrim()
