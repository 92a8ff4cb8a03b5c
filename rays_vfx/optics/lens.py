"""Thin-lens camera: aperture, circle of confusion, and the camera geometry a depth pass needs.

Circle of confusion (Potmesil & Chakravarty 1981, eq. 8):
a point at distance z seen through a lens of focal length f and aperture diameter A = f/N, focused at z_f,
spreads on the sensor into a disc of diameter

    c_sensor = A · v · |1/z − 1/z_f|,   v = f·z_f / (z_f − f)   (the lens-to-sensor distance).

A pinhole frame rendered with focal length f images the scene at the magnification f, not v (a physical lens
"breathes" as it focuses). Expressed in the pixels of that pinhole frame the blur is therefore

    c_px = A · f · |1/z − 1/z_f| · W_px / s,

with W_px the frame width and s the sensor (film back) width. This is the CG thin-lens camera that Cycles,
Arnold and RenderMan use (rays from a disc of radius f/(2N) aimed at the focus plane), so it is what a
ray-traced reference shows; the v/f = z_f/(z_f − f) factor (1.7 % at 50 mm focused at 3 m) cancels between
the blur and the magnification. The blur is linear in inverse depth, so the renderer works in diopters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rays_vfx.errors import InputError
from rays_vfx.params import LENS, default


@dataclass(frozen=True)
class ThinLens:
    """A camera lens focused at ``focus_distance_m``; ``blades`` = 0 means a circular aperture. An anamorphic lens
    (``anamorphic_squeeze`` > 1) images its aperture that many times taller than wide in the desqueezed frame.

    Distances are measured from the lens along the optical axis (planar depth, as an EXR Z pass).
    """

    focal_length_mm: float
    f_number: float
    focus_distance_m: float
    sensor_width_mm: float
    blades: int = default("blades")
    blade_rotation_deg: float = default("blade_rotation_deg")
    anamorphic_squeeze: float = default("anamorphic_squeeze")

    def __post_init__(self) -> None:
        for declared in LENS:  # rays_vfx.params: each field's range, declared once
            declared.check(getattr(self, declared.name), f"lens: {declared.name}")
        if self.focus_distance_m * 1000.0 <= self.focal_length_mm:
            raise InputError(
                f"lens: focus_distance_m={self.focus_distance_m} is inside the focal length "
                f"({self.focal_length_mm} mm): such a lens cannot focus there"
            )

    @property
    def aperture_diameter_mm(self) -> float:
        """Entrance pupil diameter A = f / N, in millimetres."""
        return self.focal_length_mm / self.f_number

    @property
    def focus_diopters(self) -> float:
        """Inverse focus distance 1/z_f, in diopters (1/m); 0 focused at infinity."""
        return 1.0 / self.focus_distance_m

    def coc_px_per_diopter(self, image_width_px: int) -> float:
        """Blur-disc diameter in pixels per diopter of defocus: K = A·f·W_px/s (see the module docstring)."""
        aperture_m = self.aperture_diameter_mm * 1e-3
        return aperture_m * self.focal_length_mm * image_width_px / self.sensor_width_mm

    def coc_diameter_px(self, depth_m: np.ndarray | float, image_width_px: int) -> np.ndarray:
        """Blur-disc diameter in pixels of points at planar ``depth_m`` (inf allowed) in a W-pixel frame."""
        return self.coc_diameter_px_at_diopters(1.0 / np.asarray(depth_m, dtype=np.float64), image_width_px)

    def coc_diameter_px_at_diopters(self, diopters: np.ndarray | float, image_width_px: int) -> np.ndarray:
        """Blur-disc diameter in pixels at inverse depth ``diopters`` (1/m): K·|D − D_f|."""
        defocus = np.asarray(diopters, dtype=np.float64) - self.focus_diopters
        return self.coc_px_per_diopter(image_width_px) * np.abs(defocus)


def planar_depth_from_ray_distance(
    distance_m: np.ndarray,
    focal_length_mm: float,
    sensor_width_mm: float,
    *,
    film_width_px: int | None = None,
    film_height_px: int | None = None,
    data_origin_px: tuple[int, int] = (0, 0),
) -> np.ndarray:
    """Convert a ray-distance depth pass (distance from the camera centre) to planar Z, both in metres.

    Pixel (i, j) of the film's W×H display window looks along (x, y, f) with x = (j + ½ − W/2)·s/W on the sensor
    (square pixels, y likewise), so z = d · f / √(x² + y² + f²). A data window larger than the display window
    (overscan) starts at ``data_origin_px`` (x, y) relative to it; W and H default to the array's own size.
    """
    height, width = distance_m.shape
    film_width = film_width_px or width
    film_height = film_height_px or height
    pitch_mm = sensor_width_mm / film_width
    x = (np.arange(width) + data_origin_px[0] + 0.5 - film_width / 2.0) * pitch_mm
    y = (np.arange(height) + data_origin_px[1] + 0.5 - film_height / 2.0) * pitch_mm
    cos_theta = focal_length_mm / np.sqrt(x[None, :] ** 2 + y[:, None] ** 2 + focal_length_mm**2)
    return (distance_m * cos_theta).astype(np.float32)


def blade_normals_rad(blades: int, rotation_deg: float) -> np.ndarray:
    """Outward normals (radians, x right, y up) of an N-blade aperture's edges, in Blender/Cycles'
    ``aperture_rotation`` convention: at rotation 0 a blade's edge faces −x (its normal at 180°), and a positive
    rotation turns the polygon counter-clockwise (tests/truth/test_blades.py, against Cycles renders)."""
    return math.radians(180.0 + rotation_deg) + np.arange(blades) * 2.0 * math.pi / blades
