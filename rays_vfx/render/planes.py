"""Depth to plane weights: every pixel is split between its two nearest planes with linear (hat) weights.

Planes are uniform in diopters, so the weight of plane i at inverse depth D is max(0, 1 − |D − D_i|/ΔD) and
the weights of a pixel sum to one: a surface sweeping through depth moves smoothly from plane to plane and
never bands.
"""

from __future__ import annotations

import numpy as np

from rays_vfx.errors import InputError


def inverse_depth(depth_m: np.ndarray) -> np.ndarray:
    """1/z in diopters (0 for infinitely far), float32."""
    with np.errstate(divide="ignore"):
        return (1.0 / depth_m.astype(np.float32)).astype(np.float32)


def visible_range_diopters(diopters: np.ndarray, alpha: np.ndarray) -> tuple[float, float]:
    """(far, near) inverse depths over the pixels that show something (alpha > 0)."""
    visible = diopters[alpha > 0]
    if visible.size == 0:
        raise InputError("frame: every pixel is transparent (alpha = 0); nothing to defocus")
    return float(visible.min()), float(visible.max())


def plane_weight(diopters: np.ndarray, plane_diopters: np.ndarray, plane: int) -> np.ndarray:
    """Hat weight of ``plane`` at each pixel; pixels beyond the first/last plane go wholly to it."""
    planes = np.asarray(plane_diopters)
    if len(planes) == 1:
        return np.ones_like(diopters)
    step = np.float32(planes[1] - planes[0])
    distance = (diopters - np.float32(planes[plane])) / step
    if plane == 0:
        distance = np.maximum(distance, 0)
    if plane == len(planes) - 1:
        distance = np.minimum(distance, 0)
    return np.maximum(np.float32(0), 1 - np.abs(distance)).astype(np.float32)


def nearer_fraction(diopters: np.ndarray, plane_diopters: np.ndarray, plane: int) -> np.ndarray:
    """Share of each pixel given to planes nearer than ``plane`` (the sum of their hat weights)."""
    planes = np.asarray(plane_diopters)
    if len(planes) == 1 or plane == len(planes) - 1:
        return np.zeros_like(diopters)
    step = np.float32(planes[1] - planes[0])
    return np.clip((diopters - np.float32(planes[plane])) / step, 0, 1).astype(np.float32)
