"""Hidden-surface fill: thin holes bridged by interpolation across them, a pull-push pyramid (normalised
convolution at every scale) that extends a layer under the nearer layers that hide it, and the area-reduce /
bilinear-enlarge pair that moves layers between resolutions. The pyramid's steps are single passes compiled with
numba, small levels on one thread."""

from __future__ import annotations

import numpy as np

from rays_vfx.compiled import _ONE, _QUARTER, _ZERO, EPS, _jit_serial, by_rows
from rays_vfx.render.opencv import cv2


def pull_push_fill(values: list[np.ndarray], known: np.ndarray) -> list[np.ndarray]:
    """Fill the unknown share of every pixel of ``values`` from its nearest known pixels.

    ``values`` are (H, W, ≤4) or (H, W) arrays already weighted by ``known`` ∈ [0, 1] (premultiplied by
    confidence). Pull (Gortler et al. 1996, "The Lumigraph" §3.4.2): sum 2×2 blocks of values and confidence; a
    block with more than one pixel's worth of confidence is renormalised to confidence 1, so the fill at any spot
    comes from the finest scale that has data near it rather than from a wide average. Push: from the coarsest
    level down, each level's estimate is its own values plus (1 − confidence) × the bilinearly enlarged coarser
    estimate. Known pixels (confidence 1) are unchanged.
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
        estimate = push_level([enlarge(e, 2, x.shape) for e, x in zip(estimate, v, strict=True)], v, w)
    return [e.reshape(shape) for e, shape in zip(estimate, shapes, strict=True)]


def reduce_area(image: np.ndarray, factor: int, edge_sides: tuple[bool, bool, bool, bool]) -> np.ndarray:
    """Area-average (H, W[, C ≤ 4]) by ``factor``, after padding the bottom/right to a multiple of it (edge
    replication on frame borders, zeros inside the frame)."""
    bottom = -image.shape[0] % factor
    right = -image.shape[1] % factor
    if bottom or right:
        mode = cv2.BORDER_REPLICATE if edge_sides[1] or edge_sides[3] else cv2.BORDER_CONSTANT
        image = cv2.copyMakeBorder(np.ascontiguousarray(image), 0, bottom, 0, right, mode, value=0)
    size = (image.shape[1] // factor, image.shape[0] // factor)
    return cv2.resize(np.ascontiguousarray(image), size, interpolation=cv2.INTER_AREA)


def enlarge(image: np.ndarray, factor: int, shape: tuple[int, ...]) -> np.ndarray:
    """Bilinear enlargement of (h, w[, C ≤ 4]) by ``factor`` onto the first (H, W) of ``shape``, pixel centres
    aligned to :func:`reduce_area`'s blocks (source x = (X + ½)/factor − ½, edges clamped). An affine warp writes just
    the pixels kept, with no enlarged intermediate to crop."""
    offset = 0.5 / factor - 0.5
    matrix = np.array([[1 / factor, 0, offset], [0, 1 / factor, offset]], dtype=np.float64)
    size = (shape[1], shape[0])
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    enlarged = cv2.warpAffine(np.ascontiguousarray(image), matrix, size, flags=flags, borderMode=cv2.BORDER_REPLICATE)
    return enlarged.reshape(shape[0], shape[1], *image.shape[2:])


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


@_jit_serial
def _push_rows(enlarged, values, known, first, stop):  # pragma: no cover - compiled
    width, channels = values.shape[1:]
    for y in range(first, stop):
        for x in range(width):
            unknown = _ONE - known[y, x]
            for c in range(channels):
                enlarged[y, x, c] = enlarged[y, x, c] * unknown + values[y, x, c]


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


def push_level(enlarged: list[np.ndarray], values: list[np.ndarray], known: np.ndarray) -> list[np.ndarray]:
    """One push step of the pull-push fill, in place: enlarged ← enlarged·(1 − known) + values, for the
    coarser estimates already enlarged to the (h, w, C) shape of ``values``."""
    for e, v in zip(enlarged, values, strict=True):
        by_rows(_push_rows, known.shape[0], known.size, e, v, known)
    return enlarged


#: Holes up to twice this wide are bridged across in layers blurred at full resolution (:func:`bridge_thin_holes`):
#: on the truth suite +0.6 dB where a lattice hides a checkered subject, at most −0.1 dB elsewhere; 6 px costs
#: 0.5 dB where a sharp post hides a blurred background.
BRIDGE_REACH_PX = 5
#: The 4 axes (dy, dx) along which a thin hole is bridged.
_AXES = np.array([(0, 1), (1, 0), (1, 1), (1, -1)], np.int64)


@_jit_serial
def _steps_to_present(layer, known, y, x, dy, dx, most):  # pragma: no cover - compiled
    """Steps from (y, x) along (dy, dx) to the first fully known pixel, if the layer is present there (else 0)."""
    height, width = known.shape
    for step in range(1, most + 1):
        yy, xx = y + step * dy, x + step * dx
        if yy < 0 or yy >= height or xx < 0 or xx >= width:
            return 0
        if known[yy, xx] >= _ONE:
            return step if layer[yy, xx, 3] > _ZERO else 0
    return 0


@_jit_serial
def _bridge_rows(layer, near, known, thin, reach, axes, out_layer, out_near, out_known, row0, row1):  # noqa: E501  # pragma: no cover
    width = known.shape[1]
    most = 2 * reach + 1  # steps to a known pixel on either side, the hole at most 2·reach wide
    for y in range(row0, row1):
        for x in range(width):
            out_known[y, x] = known[y, x]
            if not thin[y, x]:
                continue
            best, best_gap, best_a, best_b = -1, most + 1, 0, 0
            for a in range(axes.shape[0]):
                dy, dx = axes[a, 0], axes[a, 1]
                forward = _steps_to_present(layer, known, y, x, dy, dx, most)
                backward = _steps_to_present(layer, known, y, x, -dy, -dx, most) if forward else 0
                if backward and forward + backward < best_gap:
                    best, best_gap, best_a, best_b = a, forward + backward, forward, backward
            if best < 0:
                continue
            dy, dx = axes[best, 0], axes[best, 1]
            ya, xa, yb, xb = y + best_a * dy, x + best_a * dx, y - best_b * dy, x - best_b * dx
            wa = np.float32(best_b) / np.float32(best_gap)  # the nearer end weighs more
            wb = _ONE - wa
            unknown = _ONE - known[y, x]
            for c in range(layer.shape[2]):
                out_layer[y, x, c] = layer[y, x, c] + unknown * (wa * layer[ya, xa, c] + wb * layer[yb, xb, c])
            out_near[y, x] = near[y, x] + unknown * (wa * near[ya, xa] + wb * near[yb, xb])
            out_known[y, x] = _ONE


def bridge_thin_holes(
    layer: np.ndarray, near_share: np.ndarray, known: np.ndarray, reach_px: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fill the unknown share (1 − ``known``) of pixels in holes at most 2·``reach_px`` wide by interpolating,
    along the axis (horizontal, vertical or a diagonal) that crosses the hole soonest, between the fully known
    pixels on its two sides, where the layer is present on both: texture that crosses a thin occluder (a fence
    bar, a wire) continues behind it instead of being averaged into a ghost of the occluder. A hole at the
    layer's own silhouette (absent on one side) is left to :func:`pull_push_fill`. ``layer`` and ``near_share``
    are filled in place (only unknown pixels are written, only known ones read); returns them and the new
    ``known``, bridged pixels known."""
    hole = (known < 1).view(np.uint8)
    square = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * reach_px + 1, 2 * reach_px + 1))
    thin = cv2.subtract(hole, cv2.morphologyEx(hole, cv2.MORPH_OPEN, square))  # what no such square fits in
    if not thin.any():
        return layer, near_share, known
    out_known = np.empty_like(known)
    by_rows(_bridge_rows, known.shape[0], known.size, layer, near_share, np.ascontiguousarray(known, np.float32),
            thin, reach_px, _AXES, layer, near_share, out_known)  # fmt: skip
    return layer, near_share, out_known
