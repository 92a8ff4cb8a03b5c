"""Fused per-pixel passes of the layered renderer, compiled with numba.

Each function replaces a chain of whole-array numpy/OpenCV operations (one trip through memory each) by a single
pass over the window, its rows shared among the cores. Arithmetic is float32 and in the same order as the array
expressions documented with each function, so results agree with them to the last bit or to rounding.

Compiled code is cached in the user's cache folder (:func:`cache_folder`), so only the first run on a machine
pays the compilation (about 10 s).

The command line and the executors tell numba's OpenMP threads to sleep as soon as a pass ends
(:func:`rays_vfx.io.limits.apply_process_limits`); importing this module sets nothing.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numba
import numpy as np
from numba.core import caching

#: Smallest coverage divided by (premultiplied colour over a vanishing alpha is left at zero weight).
EPS = np.float32(1e-6)
_ONE = np.float32(1)
_ZERO = np.float32(0)
_QUARTER = np.float32(0.25)


def cache_folder() -> Path:
    """Where compiled passes are kept: ``$RAYS_CACHE_DIR``, else the user's cache folder
    (``$XDG_CACHE_HOME/rays_vfx`` or ``~/.cache/rays_vfx``), never inside the installed package (which
    ``pip uninstall`` would leave cluttered)."""
    explicit = os.environ.get("RAYS_CACHE_DIR")
    if explicit:
        return Path(explicit) / "numba"
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "rays_vfx" / "numba"


class _UserCacheLocator(caching._SourceFileBackedLocatorMixin, caching._CacheLocator):
    """numba's cache locator for rays_vfx's own passes only: the folder of :func:`cache_folder`."""

    def __init__(self, py_func: Callable, py_file: str) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = str(cache_folder() / self.get_suitable_cache_subpath(py_file))

    def get_cache_path(self) -> str:
        return self._cache_path

    @classmethod
    def from_function(cls, py_func: Callable, py_file: str):
        locator = cls(py_func, py_file)
        try:
            locator.ensure_cache_path()
        except OSError:  # nowhere writable: numba then compiles in each process
            return None
        return locator


class _UserCacheImpl(caching.CompileResultCacheImpl):
    _locator_classes = [_UserCacheLocator]


class _UserCache(caching.FunctionCache):
    _impl_class = _UserCacheImpl


def _compiler(parallel: bool) -> Callable[[Callable], Callable]:
    """numba.njit with the compiled code cached on disk in :func:`cache_folder`, or, where that is not writable,
    compiled afresh in each process."""

    def compile_function(function: Callable) -> Callable:
        dispatcher = numba.njit(parallel=parallel, nogil=True)(function)
        try:
            dispatcher._cache = _UserCache(function)  # what cache=True does, with our locator
        except RuntimeError:  # numba: "cannot cache function ...: no locator available"
            pass
        return dispatcher

    return compile_function


_jit = _compiler(parallel=True)
_jit_serial = _compiler(parallel=False)


@_jit
def _assign(diopters, first, step, planes, snap, index, fraction):  # pragma: no cover - compiled
    last = planes - 1
    for j in numba.prange(diopters.size):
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
    _assign(flat, np.float32(first), np.float32(step), planes, np.float32(snap), index, fraction)
    return index.reshape(np.shape(diopters)), fraction.reshape(np.shape(diopters))


@_jit
def _row_extents(index, count, first, last):  # pragma: no cover - compiled
    height, width = index.shape
    for y in numba.prange(height):
        for x in range(width):
            k = index[y, x]
            if 0 <= k < count:
                if first[k, y] < 0:
                    first[k, y] = x
                last[k, y] = x


def interval_boxes(index: np.ndarray, count: int) -> list[tuple[slice, slice] | None]:
    """Bounding box (rows, cols) of each interval 0 … count − 1 in the (H, W) ``index`` map, None where empty
    (like ``scipy.ndimage.find_objects(index + 1)``)."""
    height = index.shape[0]
    first = np.full((count, height), -1, np.int64)
    last = np.full((count, height), -1, np.int64)
    _row_extents(np.ascontiguousarray(index), count, first, last)
    boxes: list[tuple[slice, slice] | None] = []
    for k in range(count):
        rows = np.flatnonzero(first[k] >= 0)
        if rows.size == 0:
            boxes.append(None)
            continue
        cols = slice(int(first[k, rows].min()), int(last[k, rows].max()) + 1)
        boxes.append((slice(int(rows[0]), int(rows[-1]) + 1), cols))
    return boxes


@_jit
def _extract(rgba, index, fraction, interval, top, left, fill, layer, near_share, known):  # pragma: no cover
    height, width = near_share.shape
    unknown = 0
    for y in numba.prange(height):
        for x in range(width):
            k = index[top + y, left + x]
            alpha = rgba[top + y, left + x, 3]
            if k == interval:
                for c in range(4):
                    layer[y, x, c] = rgba[top + y, left + x, c]
                near_share[y, x] = fraction[top + y, left + x] * alpha
            else:
                for c in range(4):
                    layer[y, x, c] = _ZERO
                near_share[y, x] = _ZERO
            if fill:
                value = _ONE - alpha if k > interval else _ONE
                known[y, x] = value
                if value < _ONE:
                    unknown += 1
    return unknown


def extract_interval(
    rgba: np.ndarray,
    index: np.ndarray,
    fraction: np.ndarray,
    interval: int,
    region: tuple[slice, slice],
    fill: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """One depth interval's layer within ``region`` of a frame: (layer, near_share, known).

    ``layer`` (h, w, 4) is ``rgba`` where ``index == interval`` and 0 elsewhere; ``near_share`` (h, w) is
    ``fraction · layer.a``, the coverage going to the interval's near plane; ``known`` (h, w) is
    ``1 − a·(index > interval)``, the share of each pixel not hidden by nearer intervals, or None when ``fill``
    is off or nothing is hidden."""
    rows, cols = region
    shape = (rows.stop - rows.start, cols.stop - cols.start)
    layer = np.empty((*shape, 4), np.float32)
    near_share = np.empty(shape, np.float32)
    known = np.empty(shape if fill else (0, 0), np.float32)
    unknown = _extract(rgba, index, fraction, interval, rows.start, cols.start, fill, layer, near_share, known)
    return layer, near_share, known if fill and unknown else None


@_jit
def _split(layer, near_share, top, left, far, near):  # pragma: no cover - compiled
    height, width = near_share.shape
    for out_y in numba.prange(far.shape[0]):
        y = min(max(out_y - top, 0), height - 1)  # margins repeat the edge
        for out_x in range(far.shape[1]):
            x = min(max(out_x - left, 0), width - 1)
            keep = _ONE - near_share[y, x] / max(layer[y, x, 3], EPS)
            for c in range(4):
                value = layer[y, x, c]
                part = value * keep
                far[out_y, out_x, c] = part
                near[out_y, out_x, c] = value - part


def split_layer(
    layer: np.ndarray, near_share: np.ndarray, margins: tuple[int, int, int, int] = (0, 0, 0, 0)
) -> tuple[np.ndarray, np.ndarray]:
    """(far, near) parts of a layer (h, w, 4): t = near_share / max(a, EPS), far = layer·(1 − t),
    near = layer − far (so far + near is the layer exactly), grown by (top, bottom, left, right) ``margins``
    that repeat the edge pixels (the padding direct filtering needs across the frame border)."""
    top, bottom, left, right = margins
    shape = (layer.shape[0] + top + bottom, layer.shape[1] + left + right, 4)
    far = np.empty(shape, np.float32)
    near = np.empty(shape, np.float32)
    _split(layer, near_share, top, left, far, near)
    return far, near


@_jit
def _over(front, back):  # pragma: no cover - compiled
    height, width = front.shape[:2]
    for y in numba.prange(height):
        for x in range(width):
            transmit = _ONE - front[y, x, 3]
            for c in range(4):
                back[y, x, c] = back[y, x, c] * transmit + front[y, x, c]


def over_in_place(front: np.ndarray, back: np.ndarray) -> None:
    """back ← back·(1 − front.a) + front for premultiplied (h, w, 4) layers; ``back`` may be a strided view."""
    _over(front, back)


@_jit
def _normalise(image):  # pragma: no cover - compiled
    height, width = image.shape[:2]
    for y in numba.prange(height):
        for x in range(width):
            inverse = _ONE / max(image[y, x, 3], EPS)
            for c in range(3):
                image[y, x, c] = image[y, x, c] * inverse
            image[y, x, 3] = _ONE


def normalise_coverage(image: np.ndarray) -> None:
    """In place, for a frame composited from an opaque input: colour ÷ max(a, EPS), and a = 1 exactly."""
    _normalise(image)


#: Pyramid levels smaller than this (pixels) run on one thread: starting the threads costs more there.
PARALLEL_MIN_PIXELS = 1 << 16


@_jit_serial
def _chunk(k, chunks, rows):  # pragma: no cover - compiled
    return k * rows // chunks, (k + 1) * rows // chunks


@_jit_serial
def _pull_known_rows(known, coarse, gain, first, stop):  # pragma: no cover - compiled
    height, width = known.shape
    for y in range(first, stop):
        y0, y1 = 2 * y, min(2 * y + 1, height - 1)
        row_weight = _ONE if 2 * y + 1 < height else _ZERO  # an odd last row is averaged with zeros
        for x in range(coarse.shape[1]):
            x0, x1 = 2 * x, min(2 * x + 1, width - 1)
            col_weight = _ONE if 2 * x + 1 < width else _ZERO
            top = known[y0, x0] + known[y0, x1] * col_weight
            bottom = known[y1, x0] + known[y1, x1] * col_weight
            mean = (top + bottom * row_weight) * _QUARTER
            g = np.float32(4) / max(np.float32(4) * mean, _ONE)
            gain[y, x] = g
            coarse[y, x] = mean * g


@_jit
def _pull_known_parallel(known, coarse, gain, chunks):  # pragma: no cover - compiled
    for k in numba.prange(chunks):
        _pull_known_rows(known, coarse, gain, *_chunk(k, chunks, coarse.shape[0]))


@_jit_serial
def _pull_values_rows(values, gain, coarse, first, stop):  # pragma: no cover - compiled
    height, width, channels = values.shape
    for y in range(first, stop):
        y0, y1 = 2 * y, min(2 * y + 1, height - 1)
        row_weight = _ONE if 2 * y + 1 < height else _ZERO
        for x in range(coarse.shape[1]):
            x0, x1 = 2 * x, min(2 * x + 1, width - 1)
            col_weight = _ONE if 2 * x + 1 < width else _ZERO
            scale = gain[y, x] * _QUARTER
            for c in range(channels):
                top = values[y0, x0, c] + values[y0, x1, c] * col_weight
                bottom = values[y1, x0, c] + values[y1, x1, c] * col_weight
                coarse[y, x, c] = (top + bottom * row_weight) * scale


@_jit
def _pull_values_parallel(values, gain, coarse, chunks):  # pragma: no cover - compiled
    for k in numba.prange(chunks):
        _pull_values_rows(values, gain, coarse, *_chunk(k, chunks, coarse.shape[0]))


@_jit_serial
def _push_rows(enlarged, values, known, first, stop):  # pragma: no cover - compiled
    width, channels = values.shape[1:]
    for y in range(first, stop):
        for x in range(width):
            unknown = _ONE - known[y, x]
            for c in range(channels):
                enlarged[y, x, c] = enlarged[y, x, c] * unknown + values[y, x, c]


@_jit
def _push_parallel(enlarged, values, known, chunks):  # pragma: no cover - compiled
    for k in numba.prange(chunks):
        _push_rows(enlarged, values, known, *_chunk(k, chunks, values.shape[0]))


def _by_rows(serial: Callable, parallel: Callable, rows: int, pixels: int, *arrays: np.ndarray) -> None:
    """Run a row-range kernel over ``rows``: on one thread for small images, else in chunks on every core."""
    if pixels < PARALLEL_MIN_PIXELS:
        serial(*arrays, 0, rows)
    else:
        parallel(*arrays, min(rows, 4 * numba.get_num_threads()))


def pull_level(values: list[np.ndarray], known: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """One pull step of the pull-push fill: 2×2 block means of ``values`` ((h, w, C) arrays) and ``known``
    (h, w) (an odd last row or column averaged with zeros), every block renormalised by
    gain = 4 / max(4·mean(known), 1) so its confidence is at most 1. Returns the (⌈h/2⌉, ⌈w/2⌉) level."""
    shape = (-(-known.shape[0] // 2), -(-known.shape[1] // 2))
    coarse_known = np.empty(shape, np.float32)
    gain = np.empty(shape, np.float32)
    _by_rows(_pull_known_rows, _pull_known_parallel, shape[0], known.size, known, coarse_known, gain)
    coarse = [np.empty((*shape, v.shape[2]), np.float32) for v in values]
    for v, c in zip(values, coarse, strict=True):
        _by_rows(_pull_values_rows, _pull_values_parallel, shape[0], known.size, v, gain, c)
    return coarse, coarse_known


def push_level(enlarged: list[np.ndarray], values: list[np.ndarray], known: np.ndarray) -> list[np.ndarray]:
    """One push step of the pull-push fill, in place: enlarged ← enlarged·(1 − known) + values, for the
    coarser estimates already enlarged to the (h, w, C) shape of ``values``."""
    for e, v in zip(enlarged, values, strict=True):
        _by_rows(_push_rows, _push_parallel, known.shape[0], known.size, e, v, known)
    return enlarged


@_jit
def _pad_planar(layer, radius, top, bottom, left, right, out):  # pragma: no cover - compiled
    height, width, channels = layer.shape
    padded_width = out.shape[2]
    for y in numba.prange(out.shape[1]):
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
    _pad_planar(np.ascontiguousarray(layer, dtype=np.float32), radius, *edge_sides, out)
    return out


@_jit
def _multiply_add(total, spectrum, kernel):  # pragma: no cover - compiled
    channels, rows, cols = spectrum.shape
    kernel_channels = kernel.shape[0]
    for y in numba.prange(rows):
        for c in range(channels):
            k = kernel[min(c, kernel_channels - 1), y]
            for x in range(cols):
                total[c, y, x] += spectrum[c, y, x] * k[x]


def multiply_add(total: np.ndarray, spectrum: np.ndarray, kernel: np.ndarray) -> None:
    """total += spectrum · kernel, in place, for (C, h, w) complex64 spectra and a (h, w) kernel spectrum shared by
    every channel or a (C, h, w) one per channel."""
    _multiply_add(total, spectrum, kernel.reshape(-1, *kernel.shape[-2:]))
