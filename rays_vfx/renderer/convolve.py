"""Convolution back ends: padded real FFTs with cached kernel spectra, and direct filtering for tiny kernels.

Layers are interleaved float32 arrays (H, W, C), as images are read. Every back end computes the same linear
convolution: the layer is padded by the kernel radius (replicating the edge on the sides that touch the frame
border, zeros elsewhere), convolved, and cropped back to its own window.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence

import numpy as np

from rays_vfx.compute.cache import ByteCache
from rays_vfx.compute.fft import next_smooth_size
from rays_vfx.compute.passes import _ZERO, compiled_pass
from rays_vfx.compute.threads import by_rows, threads
from rays_vfx.renderer.opencv import cv2

#: Kernels up to this radius are applied directly (cv2.filter2D), larger ones by FFT. Two-term windows measured
#: here (2026-12-14), direct against FFT at r = 5: 259 against 667 ms at 1856×4096, 26 against 33 ms at 464×960,
#: 16 against 22 ms at 152×1920; from r = 6 OpenCV switches to a DFT itself and the two are even.
DIRECT_MAX_RADIUS_PX = 5


class SpectrumCache(ByteCache):
    """Kernel spectra keyed by (kernel identity, FFT shape), bounded by bytes (see :mod:`rays_vfx.compute.cache`)."""

    def __init__(self, budget_bytes: int = 512 * 2**20) -> None:
        super().__init__(budget_bytes)

    def spectrum(self, key: Hashable, kernel: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        return self.get((key, shape), lambda: kernel_spectrum(kernel, shape))


def kernel_spectrum(kernel: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """rfft2 of ``kernel`` ((k, k), or (C, k, k) per channel) centred on the origin (wrapped) of ``shape``."""
    import scipy.fft  # (imported when a frame first needs an FFT: 0.17 s)

    size = kernel.shape[-1]
    half = size // 2
    placed = np.zeros((*kernel.shape[:-2], *shape), dtype=np.float32)
    # kernel row/column j lands at (j − half) mod shape: the upper-left quadrant of the kernel wraps to the end
    rows = np.r_[shape[0] - half : shape[0], 0 : size - half]
    cols = np.r_[shape[1] - half : shape[1], 0 : size - half]
    placed[..., rows[:, None], cols] = kernel
    return scipy.fft.rfft2(placed, workers=threads(), overwrite_x=True)


def reduced_kernel(kernel: np.ndarray, factor: int) -> np.ndarray:
    """``kernel`` ((k, k) or (C, k, k)) integrated over pixels ``factor`` times larger, centred on the same point:
    the kernel to convolve an image area-reduced by ``factor`` with. Exact area integration of the piecewise-
    constant kernel (bilinear interpolation of its integral image at the new pixel edges); energy is kept."""
    if factor == 1:
        return kernel
    size = kernel.shape[-1]
    half = size // 2
    half_low = math.ceil((half + 0.5) / factor - 0.5)
    edges = half + 0.5 + (np.arange(2 * half_low + 2) - half_low - 0.5) * factor  # in fine pixel-edge units
    edges = np.clip(edges, 0, size)
    integral = np.zeros((*kernel.shape[:-2], size + 1, size + 1), dtype=np.float64)
    integral[..., 1:, 1:] = kernel.cumsum(axis=-2).cumsum(axis=-1)
    lower = np.floor(edges).astype(int).clip(0, size - 1)
    frac = edges - lower
    # integral image along rows then columns at the edges (bilinear in each axis)
    rows = integral[..., lower, :] * (1 - frac)[:, None] + integral[..., lower + 1, :] * frac[:, None]
    at_edges = rows[..., :, lower] * (1 - frac) + rows[..., :, lower + 1] * frac
    reduced = np.diff(np.diff(at_edges, axis=-2), axis=-1)
    return np.clip(reduced, 0, None).astype(np.float32)


def rgba_kernel(kernel: np.ndarray) -> np.ndarray:
    """A kernel for premultiplied RGBA: (k, k) serves every channel; an RGB (3, k, k) kernel gets an alpha
    kernel, the mean of the three, so coverage spreads like the average colour."""
    if kernel.ndim == 2:
        return kernel
    return np.concatenate([kernel, kernel.mean(axis=0, keepdims=True)]).astype(np.float32)


Edges = tuple[bool, bool, bool, bool]


def convolve_fft(
    layers: Sequence[np.ndarray],
    kernels: Sequence[np.ndarray],
    kernel_keys: Sequence[Hashable],
    edge_sides: Edges,
    cache: SpectrumCache,
    *,
    pad_to: tuple[int, int] | None = None,
) -> np.ndarray:
    """Σ_k layers[k] ⊛ kernels[k] for layers (H, W, C) of one window, by real FFTs of 7-smooth size (or
    ``pad_to``): one forward transform per term, one inverse for the sum. Returns a new (H, W, C) array."""
    return convolve_fft_sets(layers, [kernels], [kernel_keys], edge_sides, cache, pad_to=pad_to)[0]


def convolve_fft_sets(
    layers: Sequence[np.ndarray],
    kernel_sets: Sequence[Sequence[np.ndarray]],
    key_sets: Sequence[Sequence[Hashable]],
    edge_sides: Edges,
    cache: SpectrumCache,
    *,
    pad_to: tuple[int, int] | None = None,
) -> list[np.ndarray]:
    """:func:`convolve_fft` of the same ``layers`` with each set of kernels (one per layer): the layers'
    forward transforms are shared, each set has its inverse."""
    import scipy.fft  # (imported when a frame first needs an FFT: 0.17 s)

    radius = max(k.shape[-1] // 2 for kernels in kernel_sets for k in kernels)
    height, width, channels = layers[0].shape
    shape = pad_to or (next_smooth_size(height + 2 * radius), next_smooth_size(width + 2 * radius))
    spectra = [
        scipy.fft.rfft2(pad_planar(layer, radius, edge_sides, shape), workers=threads(), overwrite_x=True)
        for layer in layers
    ]
    results = []
    for n, (kernels, keys) in enumerate(zip(kernel_sets, key_sets, strict=True)):
        last = n == len(kernel_sets) - 1
        total = None
        for spectrum, kernel, key in zip(spectra, kernels, keys, strict=True):
            kernel_spectrum = cache.spectrum(key, kernel, shape)
            if total is None:
                total = np.multiply(spectrum, kernel_spectrum, out=spectrum if last else None)
            else:
                multiply_add(total, spectrum, kernel_spectrum)
        # the inverse in two passes, columns then only the rows kept: 15-30 % quicker than irfft2 (round-robin
        # medians here: 50 → 37 ms at 4×1120×1960, 232 → 154 ms at 4×2187×4116)
        columns = scipy.fft.ifft(total, axis=-2, workers=threads(), overwrite_x=True)
        rows = scipy.fft.irfft(columns[:, radius : radius + height], n=shape[1], axis=-1, workers=threads())
        results.append(cv2.merge(list(rows[:, :, radius : radius + width])).reshape(height, width, channels))
    return results


def pad_edges(layer: np.ndarray, radius: int, edge_sides: Edges) -> np.ndarray:
    """``layer`` (H, W, C) grown by ``radius`` on the (top, bottom, left, right) sides flagged, replicating its
    edge there (the frame border continues); unflagged sides are not grown."""
    top, bottom, left, right = (radius if side else 0 for side in edge_sides)
    if not (top or bottom or left or right):
        return np.ascontiguousarray(layer)
    padded = cv2.copyMakeBorder(np.ascontiguousarray(layer), top, bottom, left, right, cv2.BORDER_REPLICATE)
    return padded.reshape(padded.shape[0], padded.shape[1], layer.shape[2])


def _filter(padded: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """cv2.filter2D of (H, W, C) ``padded`` (zero beyond it) with a (k, k) kernel for every channel or a
    (C, k, k) one per channel."""
    flipped = np.ascontiguousarray(kernel[..., ::-1, ::-1])  # filter2D correlates
    zero = cv2.BORDER_CONSTANT
    if flipped.ndim == 2:
        return cv2.filter2D(padded, -1, flipped, borderType=zero).reshape(padded.shape)
    planes = cv2.split(padded)
    return cv2.merge([cv2.filter2D(p, -1, k, borderType=zero) for p, k in zip(planes, flipped, strict=True)])


def convolve_direct(
    layers: Sequence[np.ndarray], kernels: Sequence[np.ndarray], edge_sides: Edges, *, margin: int = 0
) -> np.ndarray:
    """Σ_k layers[k] ⊛ kernels[k] for small kernels, by direct filtering (cv2.filter2D) of (H, W, C ≤ 4) layers
    in their interleaved layout; a kernel is (k, k) for every channel or (C, k, k) per channel. Outside the layer
    is zero, except across the frame border, where the edge is replicated. Layers may arrive already grown by
    ``margin`` px on the frame-border sides (as :func:`pad_edges` grows them); a kernel wider than that grows
    them the rest of the way here. The result is the ungrown (H, W, C) window."""
    top, bottom, left, right = (margin if side else 0 for side in edge_sides)
    height, width, channels = layers[0].shape[0] - top - bottom, layers[0].shape[1] - left - right, layers[0].shape[2]
    terms = []
    for layer, kernel in zip(layers, kernels, strict=True):
        radius = kernel.shape[-1] // 2
        grow = max(radius - margin, 0)
        grown = pad_edges(layer, grow, edge_sides) if grow else layer
        y0, x0 = (margin + grow if edge_sides[0] else 0), (margin + grow if edge_sides[2] else 0)
        if radius == 0:
            weight = kernel.reshape(-1)[-channels:] if kernel.ndim == 3 else kernel.reshape(())
            filtered = (grown * weight).astype(np.float32)
        else:
            filtered = _filter(np.ascontiguousarray(grown), kernel)
        terms.append(filtered[y0 : y0 + height, x0 : x0 + width])
    total = terms[0] if len(terms) == 1 else cv2.add(terms[0], terms[1])
    for term in terms[2:]:
        total = cv2.add(total, term)
    return np.ascontiguousarray(total).reshape(height, width, channels)


@compiled_pass("(f4[:, :, ::1], i8, b1, b1, b1, b1, f4[:, :, ::1], i8, i8)")
def _pad_planar(layer, radius, top, bottom, left, right, out, row0, row1):  # pragma: no cover - compiled
    height, width, channels = layer.shape
    padded_width = out.shape[2]
    for y in range(row0, row1):
        source_y = min(max(y - radius, 0), height - 1)
        inside = (
            radius <= y < radius + height
            or (top and y < radius)
            or (bottom and radius + height <= y < 2 * radius + height)
        )
        for c in range(channels):
            row = out[c, y]
            if not inside:
                row[:] = _ZERO
                continue
            for x in range(radius):
                row[x] = layer[source_y, 0, c] if left else _ZERO
            for x in range(width):
                row[radius + x] = layer[source_y, x, c]
            for x in range(radius + width, padded_width):
                row[x] = layer[source_y, width - 1, c] if right and x < 2 * radius + width else _ZERO


def pad_planar(
    layer: np.ndarray, radius: int, edge_sides: tuple[bool, bool, bool, bool], shape: tuple[int, int]
) -> np.ndarray:
    """``layer`` (h, w, C) as a planar (C, *shape) array, placed at offset ``radius`` with zeros around it, its
    edge replicated ``radius`` pixels out on the (top, bottom, left, right) sides flagged (the frame border
    continues); shape ≥ (h + 2·radius, w + 2·radius). Every element is written once."""
    out = np.empty((layer.shape[2], *shape), np.float32)
    source = np.ascontiguousarray(layer, dtype=np.float32)
    by_rows(_pad_planar, shape[0], out[0].size, source, radius, *edge_sides, out)
    return out


@compiled_pass("(c8[:, :, ::1], c8[:, :, ::1], c8[:, :, ::1], i8, i8)")
def _multiply_add(total, spectrum, kernel, row0, row1):  # pragma: no cover - compiled
    channels, rows, cols = spectrum.shape
    kernel_channels = kernel.shape[0]
    for y in range(row0, row1):
        for c in range(channels):
            k = kernel[min(c, kernel_channels - 1), y]
            for x in range(cols):
                total[c, y, x] += spectrum[c, y, x] * k[x]


def multiply_add(total: np.ndarray, spectrum: np.ndarray, kernel: np.ndarray) -> None:
    """total += spectrum · kernel, in place, for (C, h, w) complex64 spectra and a (h, w) kernel spectrum shared by
    every channel or a (C, h, w) one per channel."""
    by_rows(_multiply_add, spectrum.shape[1], spectrum[0].size, total, spectrum, kernel.reshape(-1, *kernel.shape[-2:]))
