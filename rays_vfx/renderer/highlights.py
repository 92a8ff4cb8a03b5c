"""HDR highlights, blurred apart: the colour of each bright pixel is kept out of the hidden-surface fill (which
would spread it under nearer layers: a glow the truth does not have) and out of the reduced-resolution path
(which softens a bokeh's edge), and blurred on its own at full resolution with the same kernels. Its coverage
stays in its layer, so it still hides what lies behind it. All of its colour is taken, not only what exceeds
the threshold: the rest, blurred softer, showed as a faint ring around each bokeh (0.3 % of a light's energy
beyond its disc).

The share taken is one number per pixel (1 for a highlight, else 0), decided by the beauty: the same fraction of
every channel is taken, so AOVs blurred with the beauty's share stay the beauty's linear companions (a diffuse
pass half the beauty stays half).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rays_vfx.compute.passes import EPS, _jit_serial
from rays_vfx.renderer.convolve import Edges, SpectrumCache, convolve_fft

#: A pixel is a highlight where its brightest premultiplied channel exceeds this (scene-linear) × (its coverage
#: + 1).
HIGHLIGHT_LEVEL = 1.0
#: Highlights are scattered kernel by kernel while (pixels × kernel area) is below this many times the window's
#: pixels (a few lights); past it, one full-resolution FFT is cheaper.
SCATTER_MAX_WORK = 64


def highlight_share(rgba: np.ndarray) -> np.ndarray | None:
    """Per pixel of premultiplied ``rgba`` (H, W, 4), the fraction of its colour blurred apart as highlight: 1
    where its brightest channel exceeds :data:`HIGHLIGHT_LEVEL` × (alpha + 1), else 0; None where nothing is that
    bright."""
    share = np.empty(rgba.shape[:2], np.float32)
    count = _share(np.ascontiguousarray(rgba, dtype=np.float32), np.float32(HIGHLIGHT_LEVEL), share)
    return share if count else None


@dataclass(frozen=True)
class Highlights:
    """A layer's highlights (colour only, no coverage of their own), split between the interval's far and near
    planes like their pixels: row-major ``pixels`` of a ``shape`` window and their ``far`` and ``near`` parts
    (N, 4)."""

    pixels: np.ndarray
    far: np.ndarray
    near: np.ndarray
    shape: tuple[int, int]


def take_highlights(layer: np.ndarray, near_share: np.ndarray, share: np.ndarray) -> Highlights | None:
    """Take ``share`` (h, w) of each pixel's colour out of ``layer`` (h, w, 4), in place; None if that is
    nothing."""
    count = _count(layer, share)
    if count == 0:
        return None
    pixels = np.empty(count, np.int64)
    far = np.empty((count, 4), np.float32)
    near = np.empty((count, 4), np.float32)
    _take(layer, near_share, share, pixels, far, near)
    return Highlights(pixels, far, near, layer.shape[:2])


def restore_highlights(layer: np.ndarray, highlights: Highlights) -> None:
    """Put the highlights back into ``layer`` (h, w, 4), in place."""
    layer.reshape(-1, 4)[highlights.pixels] += highlights.far + highlights.near


def add_highlights(out: np.ndarray, highlights: Highlights, kernels: list[np.ndarray], keys: list, edges: Edges,
                   cache: SpectrumCache) -> None:  # fmt: skip
    """Add the highlights blurred at full resolution by the (far, near) ``kernels`` into ``out`` (h, w, 4): the
    same linear convolution as :func:`convolve_fft`, scattered kernel by kernel for a few lights, else by FFT."""
    height, width = highlights.shape
    work = highlights.pixels.size * sum(k.shape[-1] ** 2 for k in kernels)
    if work <= SCATTER_MAX_WORK * height * width:
        rows, cols = highlights.pixels // width, highlights.pixels % width
        for values, kernel in zip((highlights.far, highlights.near), kernels, strict=True):
            planar = np.ascontiguousarray(np.broadcast_to(kernel, (4, *kernel.shape[-2:])), dtype=np.float32)
            _scatter(out, rows, cols, values, planar)
        return
    dense = [np.zeros((height, width, 4), np.float32) for _ in range(2)]
    for image, values in zip(dense, (highlights.far, highlights.near), strict=True):
        np.add.at(image.reshape(-1, 4), highlights.pixels, values)  # (pixels may repeat)
    out += convolve_fft(dense, kernels, keys, edges, cache)


@_jit_serial("(f4[:, :, ::1], f4, f4[:, ::1])")
def _share(rgba, level, share):  # pragma: no cover - compiled
    count = 0
    for y in range(rgba.shape[0]):
        for x in range(rgba.shape[1]):
            brightest = max(rgba[y, x, 0], rgba[y, x, 1], rgba[y, x, 2])
            keep = level * rgba[y, x, 3]
            if brightest > keep + level:
                share[y, x] = np.float32(1)
                count += 1
            else:
                share[y, x] = 0
    return count


@_jit_serial("(f4[:, :, ::1], f4[:, ::1])")
def _count(layer, share):  # pragma: no cover - compiled
    count = 0
    for y in range(layer.shape[0]):
        for x in range(layer.shape[1]):
            if share[y, x] > 0 and (layer[y, x, 0] != 0 or layer[y, x, 1] != 0 or layer[y, x, 2] != 0):
                count += 1
    return count


@_jit_serial("(f4[:, :, ::1], f4[:, ::1], f4[:, ::1], i8[::1], f4[:, ::1], f4[:, ::1])")
def _take(layer, near_share, share, pixels, far, near):  # pragma: no cover - compiled
    n = 0
    width = layer.shape[1]
    for y in range(layer.shape[0]):
        for x in range(width):
            if not (share[y, x] > 0 and (layer[y, x, 0] != 0 or layer[y, x, 1] != 0 or layer[y, x, 2] != 0)):
                continue
            t = near_share[y, x] / max(layer[y, x, 3], EPS)
            pixels[n] = y * width + x
            for c in range(3):
                excess = layer[y, x, c] * share[y, x]
                layer[y, x, c] -= excess
                near[n, c] = excess * t
                far[n, c] = excess - near[n, c]
            far[n, 3] = 0
            near[n, 3] = 0
            n += 1


@_jit_serial("(f4[:, :, ::1], i8[::1], i8[::1], f4[:, ::1], f4[:, :, ::1])")
def _scatter(out, rows, cols, values, kernel):  # pragma: no cover - compiled
    every_tap = np.ones(kernel.shape[-2:], np.float32)
    for n in range(rows.size):
        scatter_weighted(out, rows[n], cols[n], values[n], kernel, every_tap)


@_jit_serial()
def scatter_weighted(out, row, col, value, kernel, weight):  # pragma: no cover - compiled
    """out += kernel · weight · value around (row, col), for a planar (4, k, k) kernel and (k, k) tap weights."""
    height, width = out.shape[:2]
    size = kernel.shape[-1]
    half = size // 2
    for ky in range(size):
        y = row + ky - half
        if y < 0 or y >= height:
            continue
        for kx in range(size):
            x = col + kx - half
            if 0 <= x < width and weight[ky, kx] > 0:
                for c in range(4):
                    out[y, x, c] += kernel[c, ky, kx] * weight[ky, kx] * value[c]
