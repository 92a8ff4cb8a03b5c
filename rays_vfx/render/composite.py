"""Layered defocus: split by depth plane, extend each plane under nearer ones, blur, composite far to near.

The occlusion problem. A pinhole frame shows each pixel's nearest surface only. Through a real aperture a
blurred foreground edge is partly transparent, and the lens sees the background *behind* it: content the
sharp frame never recorded. A plain back-to-front "over" of blurred layers then lets black (empty layer) show
through the foreground's soft edge, and a surface split between two planes occludes itself (dark bands).

What this renderer does (in the spirit of Kraus & Strengert 2007, "Depth-of-Field Rendering by Pyramidal Image
Processing"):

1. Plane i's layer is the premultiplied RGBA times its hat weight (see :mod:`rays_vfx.render.planes`).
2. The part of each pixel claimed by *nearer* planes is unknown for plane i. A pull-push pyramid (normalised
   convolution at every scale) fills it from the pixels where plane i is known to be present or absent, so the
   plane's colour *and coverage* continue under the occluder as far as its neighbourhood suggests.
3. The filled layer is convolved with the plane's DPSF and composited over the result so far, far to near.
4. Where the input is opaque everywhere the result is divided by its accumulated coverage: the fill's small
   coverage deficits (where it had little to go on) do not darken the frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.render.convolve import (
    DIRECT_MAX_RADIUS_PX,
    SpectrumCache,
    convolve_direct,
    convolve_fft,
    next_smooth_size,
)
from rays_vfx.render.planes import inverse_depth, nearer_fraction, plane_weight

_EPS = 1e-6


@dataclass(frozen=True)
class RenderSettings:
    """How to render. ``naive`` is the reference path: every plane full-frame through one FFT size."""

    fill_occluded: bool = True
    crop: bool = True
    direct_max_radius_px: int = DIRECT_MAX_RADIUS_PX

    @classmethod
    def naive(cls, *, fill_occluded: bool = True) -> RenderSettings:
        return cls(fill_occluded=fill_occluded, crop=False, direct_max_radius_px=-1)


def pull_push_fill(values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Fill the unknown share of every pixel of ``values`` (H, W, C), C ≥ 2, from its neighbourhood.

    ``values`` are already weighted by ``known`` ∈ [0, 1] (premultiplied by confidence). Pull: box-reduce values
    and confidence by 2 until one pixel is left. Push: from the top, each level's estimate is its own values
    plus (1 − confidence) × the bilinearly enlarged coarser estimate. Known pixels (confidence 1) are unchanged.
    """
    pyramid = [(values, known)]
    while min(pyramid[-1][1].shape) > 1:
        v, w = pyramid[-1]
        size = (math.ceil(w.shape[1] / 2), math.ceil(w.shape[0] / 2))
        pyramid.append(
            (cv2.resize(v, size, interpolation=cv2.INTER_AREA), cv2.resize(w, size, interpolation=cv2.INTER_AREA))
        )
    v_top, w_top = pyramid[-1]
    estimate = np.where(w_top[..., None] > _EPS, v_top / np.maximum(w_top, _EPS)[..., None], 0).astype(np.float32)
    for v, w in reversed(pyramid[:-1]):
        enlarged = cv2.resize(estimate, (w.shape[1], w.shape[0]), interpolation=cv2.INTER_LINEAR)
        estimate = v + (1 - w)[..., None] * enlarged
    return estimate.astype(np.float32)


def _window(weight: np.ndarray, margin: int, crop: bool) -> tuple[slice, slice]:
    height, width = weight.shape
    if not crop:
        return slice(0, height), slice(0, width)
    rows = np.flatnonzero(weight.any(axis=1))
    cols = np.flatnonzero(weight.any(axis=0))
    return (
        slice(max(rows[0] - margin, 0), min(rows[-1] + 1 + margin, height)),
        slice(max(cols[0] - margin, 0), min(cols[-1] + 1 + margin, width)),
    )


def defocus(
    rgba: np.ndarray,
    depth_m: np.ndarray,
    bank: DpsfBank,
    settings: RenderSettings = RenderSettings(),  # noqa: B008 (frozen dataclass)
    cache: SpectrumCache | None = None,
) -> np.ndarray:
    """Defocus premultiplied ``rgba`` (H, W, 4) with planar ``depth_m`` (H, W; inf = far) through ``bank``."""
    cache = cache if cache is not None else SpectrumCache()
    height, width = depth_m.shape
    diopters = inverse_depth(depth_m)
    alpha = rgba[..., 3]
    planes = bank.diopters
    radii = [bank.radius_px(i) for i in range(len(planes))]
    nearer_max = [max(radii[i + 1 :], default=0) for i in range(len(planes))]
    shared_shape = (
        next_smooth_size(height + 2 * max(radii)),
        next_smooth_size(width + 2 * max(radii)),
    )
    out = np.zeros((height, width, 4), dtype=np.float32)
    for i in range(len(planes)):
        weight = plane_weight(diopters, planes, i)
        if not weight.any():
            continue
        reach = nearer_max[i] if settings.fill_occluded else 0
        rows, cols = _window(weight, 2 * radii[i] + reach, settings.crop)
        layer = rgba[rows, cols] * weight[rows, cols, None]
        if settings.fill_occluded:
            occluded = alpha[rows, cols] * nearer_fraction(diopters[rows, cols], planes, i)
            if occluded.any():
                layer = pull_push_fill(layer, 1 - occluded)
        edges = (rows.start == 0, rows.stop == height, cols.start == 0, cols.stop == width)
        planar = np.ascontiguousarray(layer.transpose(2, 0, 1))
        if radii[i] <= settings.direct_max_radius_px:
            blurred = convolve_direct(planar, bank.kernels[i], edges)
        else:
            pad_to = None if settings.crop else shared_shape
            blurred = convolve_fft(planar, bank.kernels[i], edges, cache, (bank.key, i), pad_to=pad_to)
        blurred = blurred.transpose(1, 2, 0)
        region = out[rows, cols]
        region *= 1 - blurred[..., 3:]
        region += blurred
    if alpha.min() >= 1 - _EPS:
        coverage = out[..., 3:]
        out[..., :3] = np.where(coverage > _EPS, out[..., :3] / np.maximum(coverage, _EPS), out[..., :3])
        out[..., 3] = 1
    return out
