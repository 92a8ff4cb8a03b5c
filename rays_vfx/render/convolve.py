"""Convolution back ends: padded real FFTs with cached kernel spectra, and direct filtering for tiny kernels.

Layers are planar float32 arrays (C, H, W). Every back end computes the same linear convolution: the layer is
padded by the kernel radius (replicating the edge on the sides that touch the frame border, zeros elsewhere),
convolved, and cropped back to its own window.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from collections.abc import Hashable, Sequence

import cv2
import numpy as np
import scipy.fft

#: FFT worker threads (all cores available to this process).
FFT_WORKERS = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)

#: Kernels up to this radius are applied directly (cv2.filter2D), larger ones by FFT
#: (crossover measured in ../shared/design/research/perf_limits.md §2d).
DIRECT_MAX_RADIUS_PX = 4


def next_smooth_size(n: int) -> int:
    """Smallest m ≥ n whose prime factors are 2, 3, 5 and 7 (the fastest FFT sizes measured here)."""
    m = max(int(n), 1)
    while True:
        r = m
        for p in (2, 3, 5, 7):
            while r % p == 0:
                r //= p
        if r == 1:
            return m
        m += 1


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
    """rfft2 of ``kernel`` centred on the origin (wrapped) of an array of ``shape``."""
    half = kernel.shape[-1] // 2
    placed = np.zeros(shape, dtype=np.float32)
    placed[: kernel.shape[0], : kernel.shape[1]] = kernel
    placed = np.roll(placed, (-half, -half), axis=(0, 1))
    return scipy.fft.rfft2(placed, workers=FFT_WORKERS).astype(np.complex64)


def pad_layer(layer: np.ndarray, radius: int, edge_sides: tuple[bool, bool, bool, bool]) -> np.ndarray:
    """Pad (C, H, W) by ``radius``: edge-replicated on the (top, bottom, left, right) sides flagged, else 0."""
    padded = np.pad(layer, ((0, 0), (radius, radius), (radius, radius)), mode="edge")
    top, bottom, left, right = edge_sides
    if not top:
        padded[:, :radius] = 0
    if not bottom:
        padded[:, padded.shape[1] - radius :] = 0
    if not left:
        padded[:, :, :radius] = 0
    if not right:
        padded[:, :, padded.shape[2] - radius :] = 0
    return padded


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
    """Σ_k layers[k] ⊛ kernels[k] for planar layers (C, H, W) of one window, by real FFTs of 7-smooth size
    (or ``pad_to``): one forward transform per term, one inverse for the sum."""
    radius = max(k.shape[-1] // 2 for k in kernels)
    _, height, width = layers[0].shape
    total = None
    for layer, kernel, key in zip(layers, kernels, kernel_keys, strict=True):
        padded = pad_layer(layer, radius, edge_sides)
        shape = pad_to or (next_smooth_size(padded.shape[1]), next_smooth_size(padded.shape[2]))
        spectrum = scipy.fft.rfft2(padded, s=shape, axes=(-2, -1), workers=FFT_WORKERS)
        spectrum *= cache.spectrum(key, kernel, shape)
        total = spectrum if total is None else total + spectrum
    result = scipy.fft.irfft2(total, s=shape, axes=(-2, -1), workers=FFT_WORKERS)
    return np.ascontiguousarray(result[:, radius : radius + height, radius : radius + width], dtype=np.float32)


def convolve_direct(layers: Sequence[np.ndarray], kernels: Sequence[np.ndarray], edge_sides: Edges) -> np.ndarray:
    """Σ_k layers[k] ⊛ kernels[k] for small kernels, by direct filtering (cv2.filter2D)."""
    _, height, width = layers[0].shape
    out = np.zeros_like(layers[0])
    for layer, kernel in zip(layers, kernels, strict=True):
        radius = kernel.shape[-1] // 2
        if radius == 0:
            out += layer * kernel.reshape(())
            continue
        padded = pad_layer(layer, radius, edge_sides)
        flipped = np.ascontiguousarray(kernel[::-1, ::-1])  # filter2D correlates
        for c in range(layer.shape[0]):
            filtered = cv2.filter2D(padded[c], -1, flipped, borderType=cv2.BORDER_CONSTANT)
            out[c] += filtered[radius : radius + height, radius : radius + width]
    return out
