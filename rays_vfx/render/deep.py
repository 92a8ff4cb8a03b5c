"""Layered defocus of deep images: exact occlusion from the samples the flat image hides.

Samples are split into the depth intervals of the bank (a volumetric sample, Z < ZBack, is cut into slices of
equal thickness whose alphas 1 − (1 − a)^(1/K) multiply back to its own, colour scaled by alpha: the OpenEXR
deep-splitting rule, so the in-focus composite is unchanged). Each interval's layer is its own samples composited
front to back per pixel; layers are blurred with the interval's two kernels and composited front to back. Where
an interval has samples the layer is exact; where it has none behind a nearer surface (the deep image recorded
nothing there) the same pull-push fill as the flat renderer extends it, so a deep image with one sample per pixel
renders like the equivalent flat image.
"""

from __future__ import annotations

import numpy as np

from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.io.deep import DeepFrame
from rays_vfx.render.composite import (
    RenderSettings,
    blur_interval,
    frame_edges,
    interval_margins,
    interval_planes,
    window,
)
from rays_vfx.render.convolve import SpectrumCache
from rays_vfx.render.layers import normalise_coverage
from rays_vfx.render.planes import assign_intervals, interval_count

#: Most slices a volumetric sample is cut into.
MAX_SLICES = 64
_ALPHA_MAX = 1 - 1e-7


def slice_volumes(deep: DeepFrame, step_diopters: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pixel, premultiplied rgba, depth) of every sample, volumetric ones cut into slices no thicker than a
    plane step (in diopters); point samples pass through as they are."""
    volume = np.flatnonzero(deep.zback > deep.z)
    if step_diopters <= 0 or volume.size == 0:
        return deep.pixel, deep.rgba, deep.z
    z, zback = deep.z[volume], deep.zback[volume]
    slices = np.clip(np.ceil((1.0 / z - 1.0 / zback) / step_diopters).astype(np.int64) + 1, 1, MAX_SLICES)
    owner = np.repeat(np.arange(volume.size), slices)
    position = (np.arange(owner.size) - np.repeat(np.cumsum(slices) - slices, slices)).astype(np.float32)
    count = slices[owner].astype(np.float32)
    alpha = np.clip(deep.rgba[volume[owner], 3], 0, _ALPHA_MAX)
    slice_alpha = 1 - (1 - alpha) ** (1 / count)
    scale = np.where(alpha > 0, slice_alpha / np.maximum(alpha, 1e-12), 1 / count).astype(np.float32)
    rgba = deep.rgba[volume[owner]] * scale[:, None]
    rgba[:, 3] = np.where(alpha > 0, slice_alpha, 0)
    depth = z[owner] + (position + 0.5) / count * (zback[owner] - z[owner])
    points = np.ones(len(deep.z), dtype=bool)
    points[volume] = False
    return (
        np.concatenate([deep.pixel[points], deep.pixel[volume[owner]]]),
        np.concatenate([deep.rgba[points], rgba.astype(np.float32)]),
        np.concatenate([deep.z[points], depth.astype(np.float32)]),
    )


def _window(pixel: np.ndarray, height: int, width: int, margin: int) -> tuple[slice, slice]:
    """Window of the (row-major) ``pixel`` indices: their bounding box grown by ``margin`` (see
    :func:`rays_vfx.render.composite.window`)."""
    rows, cols = pixel // width, pixel % width
    box = (slice(int(rows.min()), int(rows.max()) + 1), slice(int(cols.min()), int(cols.max()) + 1))
    return window(box, margin, height, width)


def defocus_deep(
    deep: DeepFrame,
    bank: DpsfBank,
    settings: RenderSettings = RenderSettings(),  # noqa: B008 (frozen dataclass)
    cache: SpectrumCache | None = None,
) -> np.ndarray:
    """Defocus a deep frame through ``bank``: premultiplied RGBA (H, W, 4)."""
    cache = cache if cache is not None else SpectrumCache()
    height, width = deep.height, deep.width
    pixel, rgba, depth = slice_volumes(deep, bank.step_diopters)
    index, fraction = assign_intervals(1.0 / depth, bank.diopters)
    order = np.lexsort((depth, pixel, index))  # by interval, then pixel, then front to back
    pixel, rgba, index, fraction = pixel[order], rgba[order], index[order], fraction[order]
    # transmittance in front of each sample within its own (interval, pixel) group
    log_t = np.log1p(-np.clip(rgba[:, 3], 0, _ALPHA_MAX)).astype(np.float64)
    total = np.cumsum(log_t)
    group = np.flatnonzero(np.r_[True, (index[1:] != index[:-1]) | (pixel[1:] != pixel[:-1])])
    group_start = np.repeat(group, np.diff(np.r_[group, len(pixel)]))
    before = np.where(group_start > 0, total[np.maximum(group_start - 1, 0)], 0.0)
    contribution = rgba * np.exp(total - log_t - before).astype(np.float32)[:, None]
    count = interval_count(bank.diopters)
    bounds = np.searchsorted(index, np.arange(count + 1))
    planes, margins = interval_planes(bank), interval_margins(bank, settings.fill_occluded)
    whole = (slice(0, height), slice(0, width))
    nearer_transmittance = np.ones((height, width), dtype=np.float32)  # unblurred, of the intervals already done
    out = np.zeros((height, width, 4), dtype=np.float32)
    transmittance = np.ones((height, width, 1), dtype=np.float32)  # blurred, for front-to-back compositing
    for i in range(count - 1, -1, -1):  # near to far
        first, last = bounds[i], bounds[i + 1]
        if first == last:
            continue
        where, values, t = pixel[first:last], contribution[first:last], fraction[first:last]
        rows, cols = _window(where, height, width, margins[i]) if settings.crop else whole
        local = (where // width - rows.start) * (cols.stop - cols.start) + (where % width - cols.start)
        shape = (rows.stop - rows.start, cols.stop - cols.start)
        size = shape[0] * shape[1]
        layer = np.stack([np.bincount(local, values[:, c], size) for c in range(4)], axis=-1).astype(np.float32)
        near_share = np.bincount(local, values[:, 3] * t, size).astype(np.float32).reshape(shape)
        present = (np.bincount(local, minlength=size) > 0).reshape(shape)
        known = np.where(present, 1, nearer_transmittance[rows, cols]) if settings.fill_occluded else None
        layer = layer.reshape(*shape, 4)
        edges = frame_edges((rows, cols), height, width)
        blurred = blur_interval(layer, near_share, known, bank, *planes[i], settings, cache, edges, None)
        out[rows, cols] += transmittance[rows, cols] * blurred
        transmittance[rows, cols] *= 1 - blurred[..., 3:]
        nearer_transmittance[rows, cols] *= 1 - layer[..., 3]
    flat_alpha = 1 - np.exp(np.bincount(pixel, log_t, height * width))  # the in-focus composite's coverage
    if flat_alpha.min() >= 1 - 1e-5:
        normalise_coverage(out)
    return out
