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
from rays_vfx.render.planes import assign_intervals, interval_count, inverse_depth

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
    """Fill the unknown share of every pixel of ``values`` (H, W, C), C ≥ 2, from its nearest known pixels.

    ``values`` are already weighted by ``known`` ∈ [0, 1] (premultiplied by confidence). Pull (Gortler et al.
    1996, "The Lumigraph" §3.4.2): sum 2×2 blocks of values and confidence; a block with more than one
    pixel's worth of confidence is renormalised to confidence 1, so the fill at any spot comes from the finest
    scale that has data near it rather than from a wide average. Push: from the coarsest level down, each
    level's estimate is its own values plus (1 − confidence) × the bilinearly enlarged coarser estimate.
    Known pixels (confidence 1) are unchanged.
    """
    pyramid = [(values, known)]
    while max(pyramid[-1][1].shape) > 1:
        v, w = pyramid[-1]
        pad = ((0, w.shape[0] % 2), (0, w.shape[1] % 2))  # odd sizes: one more row/column of no data
        v, w = np.pad(v, (*pad, (0, 0))), np.pad(w, pad)
        h2, w2 = w.shape[0] // 2, w.shape[1] // 2
        v_sum = v.reshape(h2, 2, w2, 2, -1).sum(axis=(1, 3))
        w_sum = w.reshape(h2, 2, w2, 2).sum(axis=(1, 3))
        scale = np.maximum(w_sum, 1)
        pyramid.append((v_sum / scale[..., None], w_sum / scale))
    v_top, w_top = pyramid[-1]
    estimate = np.where(w_top[..., None] > _EPS, v_top / np.maximum(w_top, _EPS)[..., None], 0).astype(np.float32)
    for v, w in reversed(pyramid[:-1]):
        size = (2 * estimate.shape[1], 2 * estimate.shape[0])
        enlarged = cv2.resize(estimate, size, interpolation=cv2.INTER_LINEAR)[: w.shape[0], : w.shape[1]]
        estimate = v + (1 - w)[..., None] * enlarged.reshape(v.shape)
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
    index, fraction = assign_intervals(diopters, planes)
    count = interval_count(planes)
    bounds = [(i, min(i + 1, len(planes) - 1)) for i in range(count)]  # (far plane, near plane)
    radii = [max(bank.radius_px(lo), bank.radius_px(hi)) for lo, hi in bounds]
    nearer_max = [max(radii[i + 1 :], default=0) for i in range(count)]
    shared_shape = (next_smooth_size(height + 2 * max(radii)), next_smooth_size(width + 2 * max(radii)))
    out = np.zeros((height, width, 4), dtype=np.float32)
    for i, (lo, hi) in enumerate(bounds):
        member = index == i
        if not member.any():
            continue
        reach = nearer_max[i] if settings.fill_occluded else 0
        rows, cols = _window(member, 2 * radii[i] + reach, settings.crop)
        inside = rgba[rows, cols] * member[rows, cols, None]
        t = fraction[rows, cols, None]
        halves = np.concatenate([inside * (1 - t), inside * t], axis=-1)  # light for the far / near plane
        if settings.fill_occluded:
            occluded = alpha[rows, cols] * (index[rows, cols] > i)
            if occluded.any():
                halves = pull_push_fill(halves, 1 - occluded)
        planar = np.ascontiguousarray(halves.transpose(2, 0, 1))
        layers, kernels, keys = [planar[:4], planar[4:]], [bank.kernels[lo], bank.kernels[hi]], [lo, hi]
        if lo == hi:
            del layers[1], kernels[1], keys[1]
        edges = (rows.start == 0, rows.stop == height, cols.start == 0, cols.stop == width)
        if radii[i] <= settings.direct_max_radius_px:
            blurred = convolve_direct(layers, kernels, edges)
        else:
            pad_to = None if settings.crop else shared_shape
            blurred = convolve_fft(layers, kernels, [(bank.key, k) for k in keys], edges, cache, pad_to=pad_to)
        blurred = blurred.transpose(1, 2, 0)
        region = out[rows, cols]
        region *= 1 - blurred[..., 3:]
        region += blurred
    if alpha.min() >= 1 - _EPS:
        coverage = out[..., 3:]
        out[..., :3] = np.where(coverage > _EPS, out[..., :3] / np.maximum(coverage, _EPS), out[..., :3])
        out[..., 3] = 1
    return out
