"""Thin holes in a sharp layer (a fence bar's shadow across a subject): filled with the layer's own repeating
texture where it has one (:mod:`rays_vfx.renderer.texture`), within a frame's budget, else bridged by
interpolation across them along four axes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rays_vfx.compute.passes import _ONE, _ZERO, compiled_pass
from rays_vfx.compute.threads import by_rows
from rays_vfx.renderer.opencv import cv2
from rays_vfx.renderer.texture import (
    REPEAT_MARGIN_PX,
    TEXTURE_REACHES_PX,
    LayerRepeats,
    continue_texture,
    window_around,
)

#: Holes up to twice this wide are bridged across in layers blurred at full resolution (:func:`fill_thin_holes`):
#: on the truth suite +0.6 dB where a lattice hides a checkered subject, at most −0.1 dB elsewhere; 6 px costs
#: 0.5 dB where a sharp post hides a blurred background.
BRIDGE_REACH_PX = 5


#: The 4 axes (dy, dx) along which a thin hole is bridged.
_AXES = np.array([(0, 1), (1, 0), (1, 1), (1, -1)], np.int64)


#: Pixels known to at least this share (a hole's anti-aliased rim) are bridged, not filled with a repeat.
TEXTURE_MOST_KNOWN = 0.5


#: Thin holes of fewer pixels than this (a speck, a bead) are bridged: a repeat search costs more than they gain.
TEXTURE_MIN_PX = 256


#: Most pixels a frame's texture fills may work on (the windows around their holes, about 0.2 µs a pixel here:
#: at most 0.2-0.25 s a frame; a 1080p subject behind a fence needs 0.7 M); past it, holes are bridged. A rail
#: across a 1080p frame in front of many sharp layers (or a deep image's tilted floor, each interval's strip
#: continuing under the next) costs about 0.1 s a layer.
TEXTURE_BUDGET_PX = 1_000_000


@compiled_pass()
def _steps_to_known(layer, known, y, x, dy, dx, most):  # pragma: no cover - compiled
    """Steps from (y, x) along (dy, dx) to the first fully known pixel: positive if the layer is present there,
    negative if it is known absent, 0 if there is none within ``most`` steps or the frame's edge comes first."""
    height, width = known.shape
    for step in range(1, most + 1):
        yy, xx = y + step * dy, x + step * dx
        if yy < 0 or yy >= height or xx < 0 or xx >= width:
            return 0
        if known[yy, xx] >= _ONE:
            return step if layer[yy, xx, 3] > _ZERO else -step
    return 0


@compiled_pass()
def _steps_to_present(layer, known, y, x, dy, dx, most):  # pragma: no cover - compiled
    """Steps from (y, x) along (dy, dx) to the first fully known pixel, if the layer is present there (else 0)."""
    return max(_steps_to_known(layer, known, y, x, dy, dx, most), 0)


@compiled_pass(
    "(f4[:, :, ::1], f4[:, ::1], f4[:, ::1], u1[:, ::1], i8, i8[:, ::1], f4[:, :, ::1], f4[:, ::1], "
    "f4[:, ::1], i8, i8)",
)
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


@compiled_pass("(f4[:, :, ::1], f4[:, ::1], u1[:, ::1], i8, i8[:, ::1], f4[:, ::1], i8, i8)")
def _surround_rows(layer, known, thin, reach, axes, out, row0, row1):  # pragma: no cover - compiled
    """How much of each ``thin`` pixel the layer is expected to cover, from the first fully known pixels both ways
    along the one of ``axes`` that crosses the hole soonest (holes at most 2·reach wide): 1 where the layer is
    present at both ends (the pixels :func:`_bridge_rows` bridges), 0 where it is absent at both (its
    silhouette runs on across the hole), and where it is present at one end only (its silhouette lies along the
    hole) the absent end's share of the crossing: the expected coverage for an edge anywhere in it."""
    most = 2 * reach + 1
    for y in range(row0, row1):
        for x in range(known.shape[1]):
            out[y, x] = _ZERO
            if not thin[y, x]:
                continue
            gap = 2 * most + 1
            for a in range(axes.shape[0]):
                dy, dx = axes[a, 0], axes[a, 1]
                ahead = _steps_to_known(layer, known, y, x, dy, dx, most)
                behind = _steps_to_known(layer, known, y, x, -dy, -dx, most) if ahead else 0
                if behind == 0 or abs(ahead) + abs(behind) >= gap:
                    continue
                gap = abs(ahead) + abs(behind)
                if ahead > 0 and behind > 0:
                    out[y, x] = _ONE
                elif ahead < 0 and behind < 0:
                    out[y, x] = _ZERO
                else:
                    out[y, x] = np.float32(-min(ahead, behind)) / np.float32(gap)


@dataclass
class TextureBudget:
    """What is left of a frame's :data:`TEXTURE_BUDGET_PX`."""

    pixels: int = TEXTURE_BUDGET_PX

    def take(self, pixels: int) -> bool:
        """Spend ``pixels`` if that many are left."""
        if pixels > self.pixels:
            return False
        self.pixels -= pixels
        return True


@dataclass(frozen=True)
class TextureFill:
    """Where a layer's thin holes get its repeating texture: the ``holes`` (uint8, the layer's size) and the
    window (``rows``, ``cols``) holding every repeat's source and fit window."""

    holes: np.ndarray
    rows: slice
    cols: slice


def plan_texture(known: np.ndarray, budget: TextureBudget | None) -> TextureFill | None:
    """The :class:`TextureFill` of a layer's thin, mostly hidden holes (up to 2 × each of
    :data:`TEXTURE_REACHES_PX` wide, parts of at least :data:`TEXTURE_MIN_PX`) where ``known`` (the share of
    each pixel known) has them, paid for from ``budget`` (None, or too little left: none)."""
    if budget is None or budget.pixels <= 0:
        return None
    hole = known < 1
    if not hole.any():
        return None
    hidden = (known < TEXTURE_MOST_KNOWN).view(np.uint8)  # mostly hidden (a hole's rim is bridged)
    widest = _large_parts(cv2.bitwise_and(_thin(hole.view(np.uint8), max(TEXTURE_REACHES_PX)), hidden))
    if widest is None:
        return None
    rows, cols = window_around(widest, REPEAT_MARGIN_PX)
    if not budget.take((rows.stop - rows.start) * (cols.stop - cols.start)):
        return None
    return TextureFill(widest, rows, cols)


def fill_thin_holes(
    layer: np.ndarray, near_share: np.ndarray, known: np.ndarray, reach_px: int, texture: TextureFill | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fill the unknown share (1 − ``known``) of pixels in thin holes (a fence bar, a wire) of a layer: first
    with the layer's own repeating texture (:func:`continue_texture`) in the holes ``texture`` plans
    (:func:`plan_texture`; None: none), narrowest first; then, in holes at most 2·``reach_px`` wide, by
    interpolating along the axis (horizontal, vertical or a diagonal) that crosses the hole soonest between the
    fully known pixels on its two sides, where the layer is present on both. Texture that crosses a thin
    occluder continues behind it instead of being averaged into a ghost of the occluder. What neither fills (a
    wider hole, a silhouette with no texture to continue) is left to :func:`pull_push_fill`. ``layer`` and
    ``near_share`` are filled in place (only unknown pixels are written, only known ones read); returns them and
    the new ``known``, filled pixels known."""
    hole = known < 1
    if not hole.any():
        return layer, near_share, known
    given = np.ascontiguousarray(known, dtype=np.float32)
    known = given
    if texture is not None:
        rows, cols = texture.rows, texture.cols
        known = given.copy()
        fill_with_repeats(layer[rows, cols], near_share[rows, cols], known[rows, cols], texture.holes[rows, cols])
    thin = _thin(hole.view(np.uint8), reach_px)
    if known is not given:  # the rest bridged across the holes as given (a texture-filled pixel is no end of one)
        thin = cv2.bitwise_and(thin, (known < 1).view(np.uint8))
    if not thin.any():
        return layer, near_share, known
    bridged = np.empty_like(known)
    by_rows(
        _bridge_rows,
        known.shape[0],
        known.size,
        layer,
        near_share,
        given,
        thin,
        reach_px,
        _AXES,
        layer,
        near_share,
        bridged,
    )
    return layer, near_share, bridged if known is given else np.maximum(bridged, known)


def fill_with_repeats(layer: np.ndarray, near_share: np.ndarray, known: np.ndarray, holes: np.ndarray) -> None:
    """:func:`continue_texture` in the ``holes`` (uint8: thin, mostly hidden pixels of large enough parts) up to
    each of :data:`TEXTURE_REACHES_PX`, narrowest first, at the coverage :func:`_surround_rows` expects there.
    ``layer``, ``near_share`` and ``known`` (views of a window holding every source a repeat may read) are
    written in place."""
    holes = np.ascontiguousarray(holes)
    layer_now, known_now = np.ascontiguousarray(layer), np.ascontiguousarray(known)
    repeats = LayerRepeats.of(layer_now, known_now)
    coverage = np.empty(known.shape, np.float32)
    widest = max(TEXTURE_REACHES_PX)
    by_rows(_surround_rows, known.shape[0], known.size, layer_now, known_now, holes, widest, _AXES, coverage)
    for reach in TEXTURE_REACHES_PX:
        thin = cv2.bitwise_and(_thin((known < 1).view(np.uint8), reach), holes)
        if thin.any():
            continue_texture(layer, near_share, known, np.where(thin > 0, coverage, 0), reach, repeats)


def _large_parts(mask: np.ndarray) -> np.ndarray | None:
    """The 8-connected parts of ``mask`` (uint8) of at least :data:`TEXTURE_MIN_PX` pixels (None if none)."""
    if cv2.countNonZero(mask) < TEXTURE_MIN_PX:
        return None
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    large = np.nonzero(stats[:, cv2.CC_STAT_AREA] >= TEXTURE_MIN_PX)[0]
    large = large[large > 0]  # label 0: the background
    if large.size == 0:
        return None
    keep = np.zeros(count, np.uint8)
    keep[large] = 1
    return keep[labels]


def _thin(hole: np.ndarray, reach_px: int) -> np.ndarray:
    """The pixels of ``hole`` (uint8) that no square 2·``reach_px`` + 1 wide inside it covers."""
    square = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * reach_px + 1, 2 * reach_px + 1))
    return cv2.subtract(hole, cv2.morphologyEx(hole, cv2.MORPH_OPEN, square))
