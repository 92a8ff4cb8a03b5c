"""Depth to planes: each pixel lies in one interval between two neighbouring planes, split linearly.

Planes are uniform in diopters. A pixel at inverse depth D with D_i ≤ D < D_{i+1} belongs to interval i with
fraction t = (D − D_i)/ΔD; its light is blurred by (1 − t)·K_i + t·K_{i+1}, so the blur changes linearly with
depth and a surface sweeping through depth never bands. Because each pixel sits in exactly one interval,
occlusion between intervals is unambiguous: a surface never occludes itself.
"""

from __future__ import annotations

import numpy as np

from rays_vfx.compute.passes import _ZERO, compiled_pass
from rays_vfx.compute.threads import by_rows
from rays_vfx.errors import InputError

#: Snapping distance to a plane, in plane steps (1e-3 of a 1.5 px blur step is 0.0015 px of blur).
SNAP_STEPS = 1e-3


def inverse_depth(depth_m: np.ndarray) -> np.ndarray:
    """1/z in diopters (0 for infinitely far), float32."""
    with np.errstate(divide="ignore"):
        return np.float32(1) / np.asarray(depth_m, dtype=np.float32)


def visible_range_diopters(diopters: np.ndarray, alpha: np.ndarray, where: str = "frame") -> tuple[float, float]:
    """(far, near) inverse depths over the pixels that show something (alpha > 0); ``where`` names the frame in
    errors."""
    visible = diopters[alpha > 0]
    if visible.size == 0:
        raise InputError(f"{where}: every pixel is transparent (alpha = 0); nothing to defocus")
    return float(visible.min()), float(visible.max())


def interval_count(plane_diopters: np.ndarray) -> int:
    """Number of intervals: one fewer than the planes, and one for a single plane."""
    return max(len(plane_diopters) - 1, 1)


def assign_intervals(diopters: np.ndarray, plane_diopters: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interval index (int32) and the fraction t ∈ [0, 1] toward its nearer plane, per pixel.

    Depths beyond the first or last plane are clamped onto it. A depth within :data:`SNAP_STEPS` of a plane step
    of a plane is put exactly on it, so a surface lying on a plane (the focus plane, say) stays in one interval
    whatever rounding its depth went through (planar Z against a converted ray distance, half against float).
    """
    planes = np.asarray(plane_diopters, dtype=np.float64)
    if len(planes) == 1:
        return np.zeros(diopters.shape, np.int32), np.zeros(diopters.shape, np.float32)
    return assign_positions(diopters, planes[0], planes[1] - planes[0], len(planes), SNAP_STEPS)


@compiled_pass("(f4[::1], f4, f4, i8, f4, i4[::1], f4[::1], i8, i8)")
def _assign(diopters, first, step, planes, snap, index, fraction, row0, row1):  # pragma: no cover - compiled
    last = planes - 1
    for j in range(row0, row1):
        position = (diopters[j] - first) / step
        nearest = np.float32(np.floor(position + np.float32(0.5)))
        if abs(position - nearest) < snap:
            position = nearest
        position = min(max(position, _ZERO), np.float32(last))
        k = min(np.int32(position), np.int32(last - 1))
        index[j] = k
        fraction[j] = position - np.float32(k)


def assign_positions(
    diopters: np.ndarray, first: float, step: float, planes: int, snap: float
) -> tuple[np.ndarray, np.ndarray]:
    """Interval index (int32) and fraction (float32) of each inverse depth among ``planes`` ≥ 2 planes at
    ``first + k·step`` diopters: position p = (D − first)/step, snapped to the nearest integer when within
    ``snap``, clamped to [0, planes − 1]; index ⌊p⌋ (at most planes − 2), fraction p − index."""
    flat = np.ascontiguousarray(diopters, dtype=np.float32).reshape(-1)
    index = np.empty(flat.size, np.int32)
    fraction = np.empty(flat.size, np.float32)
    by_rows(
        _assign,
        flat.size,
        flat.size,
        flat,
        np.float32(first),
        np.float32(step),
        planes,
        np.float32(snap),
        index,
        fraction,
    )
    return index.reshape(np.shape(diopters)), fraction.reshape(np.shape(diopters))
