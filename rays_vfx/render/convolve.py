"""Convolution back ends: padded real FFTs with cached kernel spectra, and direct filtering for tiny kernels.

Layers are interleaved float32 arrays (H, W, C), as images are read. Every back end computes the same linear
convolution: the layer is padded by the kernel radius (replicating the edge on the sides that touch the frame
border, zeros elsewhere), convolved, and cropped back to its own window.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Hashable, Sequence

import cv2
import numpy as np
import scipy.fft

from rays_vfx.fft import FFT_WORKERS, next_smooth_size

#: Kernels up to this radius are applied directly (cv2.filter2D), larger ones by FFT
#: (crossover measured in ../shared/design/research/perf_limits.md §2d).
DIRECT_MAX_RADIUS_PX = 4


class SpectrumCache:
    """Bounded LRU cache of kernel spectra keyed by (kernel identity, FFT shape)."""

    def __init__(self, max_entries: int = 256) -> None:
        self._entries: OrderedDict[Hashable, np.ndarray] = OrderedDict()
        self.max_entries = max_entries
        self.misses = 0

    def spectrum(self, key: Hashable, kernel: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        full_key = (key, shape)
        cached = self._entries.get(full_key)
        if cached is not None:
            self._entries.move_to_end(full_key)
            return cached
        self.misses += 1
        spectrum = kernel_spectrum(kernel, shape)
        self._entries[full_key] = spectrum
        if len(self._entries) > self.max_entries:
            self._entries.popitem(last=False)
        return spectrum


def kernel_spectrum(kernel: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """rfft2 of ``kernel`` ((k, k), or (C, k, k) per channel) centred on the origin (wrapped) of ``shape``."""
    half = kernel.shape[-1] // 2
    placed = np.zeros((*kernel.shape[:-2], *shape), dtype=np.float32)
    placed[..., : kernel.shape[-2], : kernel.shape[-1]] = kernel
    placed = np.roll(placed, (-half, -half), axis=(-2, -1))
    return scipy.fft.rfft2(placed, workers=FFT_WORKERS).astype(np.complex64)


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


def pad_into(buffer: np.ndarray, layer: np.ndarray, radius: int, edge_sides: Edges) -> np.ndarray:
    """Write ``layer`` (H, W, C) into the zeroed planar ``buffer`` (C, ≥H+2r, ≥W+2r) at offset ``radius``, and
    replicate its edge into the margin on the (top, bottom, left, right) sides flagged. Returns ``buffer``."""
    height, width = layer.shape[:2]
    r = radius
    core = buffer[:, r : r + height, r : r + width]
    core[...] = layer.transpose(2, 0, 1)
    top, bottom, left, right = edge_sides
    x0, x1 = (0 if left else r), (r + width + r if right else r + width)
    if left:
        buffer[:, r : r + height, :r] = core[:, :, :1]
    if right:
        buffer[:, r : r + height, r + width : r + width + r] = core[:, :, -1:]
    if top:
        buffer[:, :r, x0:x1] = buffer[:, r : r + 1, x0:x1]
    if bottom:
        buffer[:, r + height : r + height + r, x0:x1] = buffer[:, r + height - 1 : r + height, x0:x1]
    return buffer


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
    radius = max(k.shape[-1] // 2 for k in kernels)
    height, width, channels = layers[0].shape
    shape = pad_to or (next_smooth_size(height + 2 * radius), next_smooth_size(width + 2 * radius))
    buffer = np.empty((channels, *shape), dtype=np.float32)
    total = None
    for layer, kernel, key in zip(layers, kernels, kernel_keys, strict=True):
        buffer.fill(0)
        spectrum = scipy.fft.rfft2(pad_into(buffer, layer, radius, edge_sides), workers=FFT_WORKERS)
        spectrum *= cache.spectrum(key, kernel, shape)
        total = spectrum if total is None else np.add(total, spectrum, out=total)
    result = scipy.fft.irfft2(total, s=shape, workers=FFT_WORKERS)
    window = result[:, radius : radius + height, radius : radius + width]
    return cv2.merge(list(window)).reshape(height, width, channels)


def scale_pixels(image: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """``image`` (H, W[, C ≤ 4]) times a per-pixel ``factor`` (H, W), as float32. OpenCV's per-element multiply
    of the factor merged to C channels is 2-4× quicker than numpy's broadcast over a short last axis."""
    factor = np.ascontiguousarray(factor, dtype=np.float32)
    image = np.ascontiguousarray(image, dtype=np.float32)
    if image.ndim == 2:
        return cv2.multiply(image, factor)
    return cv2.multiply(image, cv2.merge([factor] * image.shape[2])).reshape(image.shape)


def pad_edges(layer: np.ndarray, radius: int, edge_sides: Edges) -> np.ndarray:
    """``layer`` (H, W, C) grown by ``radius`` on the (top, bottom, left, right) sides flagged, replicating its
    edge there (the frame border continues); unflagged sides are not grown."""
    top, bottom, left, right = (radius if side else 0 for side in edge_sides)
    if not (top or bottom or left or right):
        return np.ascontiguousarray(layer)
    padded = cv2.copyMakeBorder(np.ascontiguousarray(layer), top, bottom, left, right, cv2.BORDER_REPLICATE)
    return padded.reshape(padded.shape[0], padded.shape[1], layer.shape[2])


def convolve_direct(layers: Sequence[np.ndarray], kernels: Sequence[np.ndarray], edge_sides: Edges) -> np.ndarray:
    """Σ_k layers[k] ⊛ kernels[k] for small kernels, by direct filtering (cv2.filter2D) of (H, W, C ≤ 4) layers
    in their interleaved layout; a kernel is (k, k) for every channel or (C, k, k) per channel. Outside the layer
    is zero, except across the frame border, where the edge is replicated."""
    height, width, channels = layers[0].shape
    out = np.zeros_like(layers[0])
    for layer, kernel in zip(layers, kernels, strict=True):
        radius = kernel.shape[-1] // 2
        if radius == 0:
            out += layer * kernel.reshape(-1)[-channels:] if kernel.ndim == 3 else layer * kernel.reshape(())
            continue
        top, left = (radius if edge_sides[0] else 0), (radius if edge_sides[2] else 0)
        padded = pad_edges(layer, radius, edge_sides)
        flipped = np.ascontiguousarray(kernel[..., ::-1, ::-1])  # filter2D correlates
        if flipped.ndim == 2:
            filtered = cv2.filter2D(padded, -1, flipped, borderType=cv2.BORDER_CONSTANT)
        else:
            planes = cv2.split(padded)
            filtered = cv2.merge(
                [cv2.filter2D(planes[c], -1, flipped[c], borderType=cv2.BORDER_CONSTANT) for c in range(channels)]
            )
        out += filtered.reshape(padded.shape)[top : top + height, left : left + width]
    return out
