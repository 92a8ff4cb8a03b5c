"""Hidden-surface fill: a pull-push pyramid (normalised convolution at every scale) that extends a layer under
the nearer layers that hide it, from the finest scale that has data near each pixel. The pyramid's steps are
single passes compiled with numba, small levels on one thread. (Thin holes are filled first:
:mod:`rays_vfx.renderer.holes`.)"""

from __future__ import annotations

import numpy as np

from rays_vfx.compute.passes import _ONE, _QUARTER, _ZERO, EPS, compiled_pass
from rays_vfx.compute.threads import by_rows


def pull_push_fill(values: list[np.ndarray], known: np.ndarray) -> list[np.ndarray]:
    """Fill the unknown share of every pixel of ``values`` from its nearest known pixels.

    ``values`` are (H, W, ≤4) or (H, W) arrays already weighted by ``known`` ∈ [0, 1] (premultiplied by
    confidence). Pull (Gortler et al. 1996, "The Lumigraph" §3.4.2): sum 2×2 blocks of values and confidence; a
    block with more than one pixel's worth of confidence is renormalised to confidence 1, so the fill at any spot
    comes from the finest scale that has data near it rather than from a wide average. Push: from the coarsest
    level down, each level's estimate is its own values plus (1 − confidence) × the bilinearly enlarged coarser
    estimate. Known pixels (confidence 1) are unchanged. ``values`` (contiguous) are filled in place and returned.
    """
    shapes = [x.shape for x in values]
    level = ([x.reshape(*x.shape[:2], -1) for x in values], np.ascontiguousarray(known, dtype=np.float32))
    pyramid = [level]
    while max(pyramid[-1][1].shape) > 1:
        pyramid.append(pull_level(*pyramid[-1]))
    v_top, w_top = pyramid[-1]
    inverse = np.where(w_top > EPS, 1 / np.maximum(w_top, EPS), 0).astype(np.float32)
    estimate = [x * inverse[..., None] for x in v_top]
    for v, w in reversed(pyramid[:-1]):
        estimate = push_level(estimate, v, w)
    return [e.reshape(shape) for e, shape in zip(estimate, shapes, strict=True)]


@compiled_pass("(f4[:, ::1], f4[:, ::1], f4[:, ::1], i8, i8)")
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


@compiled_pass("(f4[:, :, ::1], f4[:, ::1], f4[:, :, ::1], i8, i8)")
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


@compiled_pass("(f4[:, :, ::1], f4[:, :, ::1], f4[:, ::1], i8, i8)")
def _push_rows(coarse, values, known, first, stop):  # pragma: no cover - compiled
    width, channels = values.shape[1:]
    last_y, coarse_width = coarse.shape[0] - 1, coarse.shape[1]
    near, far = np.float32(0.75), np.float32(0.25)
    row = np.empty((coarse_width + 2, channels), np.float32)  # a coarse row blended, its edge repeated either side
    for y in range(first, stop):
        unknown_here = False  # a known pixel keeps its value: rows without an unknown one are left as they are
        for x in range(width):
            if known[y, x] != _ONE:
                unknown_here = True
                break
        if not unknown_here:
            continue
        # the coarse rows either side of y's centre, (y + ½)/2 − ½ (edges clamped), weighted 3:1; then columns
        y0 = y // 2
        y1 = min(y0 + 1, last_y) if y % 2 else max(y0 - 1, 0)
        for j in range(coarse_width):
            for c in range(channels):
                row[j + 1, c] = coarse[y0, j, c] * near + coarse[y1, j, c] * far
        for c in range(channels):
            row[0, c] = row[1, c]
            row[coarse_width + 1, c] = row[coarse_width, c]
        for x in range(width):
            if known[y, x] == _ONE:
                continue
            unknown = _ONE - known[y, x]
            j = x // 2
            side = j if x % 2 == 0 else j + 2  # the column across x's centre, (x + ½)/2 − ½, weighted 1:3
            for c in range(channels):
                values[y, x, c] = (row[j + 1, c] * near + row[side, c] * far) * unknown + values[y, x, c]


def pull_level(values: list[np.ndarray], known: np.ndarray) -> tuple[list[np.ndarray], np.ndarray]:
    """One pull step of the pull-push fill: 2×2 block means of ``values`` ((h, w, C) arrays) and ``known``
    (h, w) (an odd last row or column averaged with zeros), every block renormalised by
    gain = 4 / max(4·mean(known), 1) so its confidence is at most 1. Returns the (⌈h/2⌉, ⌈w/2⌉) level."""
    shape = (-(-known.shape[0] // 2), -(-known.shape[1] // 2))
    coarse_known = np.empty(shape, np.float32)
    gain = np.empty(shape, np.float32)
    by_rows(_pull_known_rows, shape[0], known.size, known, coarse_known, gain)
    coarse = [np.empty((*shape, v.shape[2]), np.float32) for v in values]
    for v, c in zip(values, coarse, strict=True):
        by_rows(_pull_values_rows, shape[0], known.size, v, gain, c)
    return coarse, coarse_known


def push_level(coarse: list[np.ndarray], values: list[np.ndarray], known: np.ndarray) -> list[np.ndarray]:
    """One push step of the pull-push fill, in place: ``values`` += enlarge(coarse)·(1 − known), for the coarser
    level's (⌈h/2⌉, ⌈w/2⌉, C) estimates and this level's (h, w, C) ``values`` (contiguous), the bilinear
    enlargement of :func:`enlarge` computed in the same pass where a pixel is not known (a known one is left as
    it is: 0·estimate adds nothing). Returns ``values``."""
    for c, v in zip(coarse, values, strict=True):
        by_rows(_push_rows, known.shape[0], known.size, np.ascontiguousarray(c), v, known)
    return values
