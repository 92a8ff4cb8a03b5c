"""Hidden-surface fill: thin holes filled with the layer's own repeating texture where it has one, else bridged
by interpolation across them, a pull-push pyramid (normalised
convolution at every scale) that extends a layer under the nearer layers that hide it, and the area-reduce /
bilinear-enlarge pair that moves layers between resolutions. The pyramid's steps are single passes compiled with
numba, small levels on one thread."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rays_vfx.compute.passes import _ONE, _QUARTER, _ZERO, EPS, _jit_serial
from rays_vfx.compute.threads import by_rows, threads
from rays_vfx.renderer.opencv import cv2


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


@_jit_serial("(f4[:, ::1], f4[:, ::1], f4[:, ::1], i8, i8)")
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


@_jit_serial("(f4[:, :, ::1], f4[:, ::1], f4[:, :, ::1], i8, i8)")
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


@_jit_serial("(f4[:, :, ::1], f4[:, :, ::1], f4[:, ::1], i8, i8)")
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


#: Holes up to twice this wide are bridged across in layers blurred at full resolution (:func:`fill_thin_holes`):
#: on the truth suite +0.6 dB where a lattice hides a checkered subject, at most −0.1 dB elsewhere; 6 px costs
#: 0.5 dB where a sharp post hides a blurred background.
BRIDGE_REACH_PX = 5
#: The 4 axes (dy, dx) along which a thin hole is bridged.
_AXES = np.array([(0, 1), (1, 0), (1, 1), (1, -1)], np.int64)
#: Hole half-widths (px) filled with a repeating texture, in turn: holes up to 10, 24 and 48 px wide (a fence bar
#: at 480 px across to one at 1920).
TEXTURE_REACHES_PX = (5, 12, 24)
#: Pixels known to at least this share (a hole's anti-aliased rim) are bridged, not filled with a repeat.
TEXTURE_MOST_KNOWN = 0.5
#: Thin holes of fewer pixels than this (a speck, a bead) are bridged: a repeat search costs more than they gain.
TEXTURE_MIN_PX = 256
#: Most pixels a frame's texture fills may work on (the windows around their holes, about 0.2 µs a pixel here:
#: at most 0.2-0.25 s a frame; a 1080p subject behind a fence needs 0.7 M); past it, holes are bridged. A rail
#: across a 1080p frame in front of many sharp layers (or a deep image's tilted floor, each interval's strip
#: continuing under the next) costs about 0.1 s a layer.
TEXTURE_BUDGET_PX = 1_000_000
#: Repeats of a texture searched for, in px each way (at least 4 × the hole's half-width): a checker of squares up
#: to 32 px, a weave, a brick course.
REPEAT_REACH_PX = 64
#: How far repeats are searched for (px): at least 4 × the widest hole's half-width.
_REPEAT_SEARCH_PX = max(REPEAT_REACH_PX, 4 * max(TEXTURE_REACHES_PX))
#: How far past its holes a layer's repeats are read (px): the search's reach and a fit window's.
_REPEAT_MARGIN_PX = _REPEAT_SEARCH_PX + 2 * max(TEXTURE_REACHES_PX)
#: Candidate repeats tried per hole pixel (the deepest minima of the layer's masked self-difference).
REPEAT_CANDIDATES = 8
#: A repeat is used where its mean squared prediction error in the window is at most this share of what two
#: unrelated pixels of the window differ by (2 × the window's variance).
REPEAT_FIT = 0.05


@_jit_serial()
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


@_jit_serial()
def _steps_to_present(layer, known, y, x, dy, dx, most):  # pragma: no cover - compiled
    """Steps from (y, x) along (dy, dx) to the first fully known pixel, if the layer is present there (else 0)."""
    return max(_steps_to_known(layer, known, y, x, dy, dx, most), 0)


@_jit_serial(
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


@_jit_serial("(f4[:, :, ::1], f4[:, ::1], u1[:, ::1], i8, i8[:, ::1], f4[:, ::1], i8, i8)")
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
    rows, cols = _around(widest, _REPEAT_MARGIN_PX)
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
    by_rows(_bridge_rows, known.shape[0], known.size, layer, near_share, given, thin, reach_px, _AXES, layer,
            near_share, bridged)  # fmt: skip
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


def continue_texture(
    layer: np.ndarray, near_share: np.ndarray, known: np.ndarray, coverage: np.ndarray, reach_px: int,
    repeats: LayerRepeats,
) -> None:  # fmt: skip
    """Fill the unknown share of pixels of thin holes (at most 2·``reach_px`` wide) with the layer's own
    texture one repeat away, at the ``coverage`` expected of the layer there (1 inside it, a ramp where its
    silhouette lies under the hole, 0: not filled), where the layer repeats (statistics of patch offsets: He &
    Sun 2012, "Statistics of Patch Offsets for Image Completion"): the candidates are the layer's
    :data:`REPEAT_CANDIDATES` deepest repeats at least 2·``reach_px`` + 2 long (``repeats``); each hole pixel
    takes the candidate that best predicts the known pixels within 2·``reach_px`` of it, if it predicts them
    within :data:`REPEAT_FIT` over at least half of them and its source is fully known and present. A check
    edge hidden under a fence bar comes back where the checker puts it, not as a ramp. ``layer``,
    ``near_share`` and ``known`` are written in place (filled pixels become known)."""
    offsets = repeats.difference.repeats(2 * reach_px + 2, REPEAT_CANDIDATES)  # it must carry a pixel out
    targets = coverage > 0
    if not offsets or not targets.any():
        return
    window = 2 * reach_px  # half-width: past the widest thin hole (2·reach_px) on both sides
    rows, cols = _around(targets, window)
    value, source = repeats.view(rows, cols)
    size = (2 * window + 1,) * 2
    box = lambda a: cv2.boxFilter(a, -1, size, normalize=False, borderType=cv2.BORDER_CONSTANT)  # noqa: E731
    count = np.maximum(box(source), 1)
    mean = box(source * value) / count
    spread = 2 * np.maximum(box(source * value * value) / count - mean * mean, 0)
    best = np.full(value.shape, np.inf, np.float32)
    choice = np.full(value.shape, -1, np.int64)
    targets = targets[rows, cols]
    for k, (dy, dx) in enumerate(offsets):
        other, other_source = repeats.view(rows, cols, dy, dx)
        both = source * other_source
        overlap = box(both)
        error = box(both * (value - other) ** 2) / np.maximum(overlap, 1)
        fits = (error <= REPEAT_FIT * spread) & (overlap >= 0.5 * count)
        usable = targets & (other_source > 0) & (error < best) & fits
        best[usable], choice[usable] = error[usable], k
    ys, xs = np.nonzero(choice >= 0)
    if ys.size == 0:
        return
    dy, dx = np.asarray(offsets)[choice[ys, xs]].T
    ys, xs = ys + rows.start, xs + cols.start
    unknown = ((1 - known[ys, xs]) * coverage[ys, xs])[:, None]
    layer[ys, xs] += unknown * layer[ys + dy, xs + dx]
    near_share[ys, xs] += unknown[:, 0] * near_share[ys + dy, xs + dx]
    known[ys, xs] = 1


@dataclass(frozen=True)
class SelfDifference:
    """A masked image's mean squared difference from itself shifted by every (dy, dx) up to ``reach`` each way
    (``error``, indexed [dy % (2·reach + 1), dx % (2·reach + 1)]; inf where the overlap holds under a quarter of
    the masked pixels), and what two unrelated pixels differ by (``unrelated``: 2 × the variance)."""

    error: np.ndarray
    unrelated: float
    reach: int

    def repeats(self, shortest: int, count: int) -> list[tuple[int, int]]:
        """The ``count`` shifts, ``shortest`` ≤ max(|dy|, |dx|), at which the image best matches itself: local
        minima (5×5) of ``error`` below half of ``unrelated``, the shorter first among exact ties."""
        taps = np.r_[0 : self.reach + 1, -self.reach : 0]
        dy, dx = np.meshgrid(taps, taps, indexing="ij")
        valid = (np.maximum(np.abs(dy), np.abs(dx)) >= shortest) & (self.error < 0.5 * self.unrelated)
        scored = np.where(valid, self.error, np.inf).astype(np.float32)
        minima = valid & (scored <= cv2.erode(scored, np.ones((5, 5), np.uint8)))
        tie = 1e-4 * self.unrelated * np.hypot(dy, dx)[minima] / self.reach
        order = np.argsort(scored[minima] + tie)[:count]
        return [(int(a), int(b)) for a, b in zip(dy[minima][order], dx[minima][order], strict=True)]


def self_difference(value: np.ndarray, mask: np.ndarray, reach: int) -> SelfDifference:
    """:class:`SelfDifference` of ``value`` weighted by ``mask``, for every shift at once from FFT correlations:
    Σ m·m′(v − v′)² = C(mv², m) + C(m, mv²) − 2 C(mv, mv), where C(f, g)(s) = Σ f(x) g(x + s)."""
    import scipy.fft  # (imported when a frame first needs an FFT: 0.17 s)

    height, width = value.shape
    shape = (scipy.fft.next_fast_len(height + reach), scipy.fft.next_fast_len(width + reach, real=True))
    spectra = [scipy.fft.rfft2(a, s=shape, workers=threads()) for a in (mask, mask * value, mask * value * value)]
    correlate = lambda f, g: scipy.fft.irfft2(np.conj(f) * g, s=shape, workers=threads())  # noqa: E731
    taps = np.r_[0 : reach + 1, -reach:0]  # shifts 0…reach then −reach…−1, as the correlation lays them out
    pick = np.ix_(taps % shape[0], taps % shape[1])
    overlap = correlate(spectra[0], spectra[0])[pick]
    squares = correlate(spectra[2], spectra[0])[pick]  # Σ m v² m′
    cross = correlate(spectra[1], spectra[1])[pick]
    squares_shifted = np.roll(squares[::-1, ::-1], 1, axis=(0, 1))  # the same sum at −s: Σ m m′ v′²
    total = max(float(overlap[0, 0]), 1.0)
    error = (squares + squares_shifted - 2 * cross) / np.maximum(overlap, 1)
    mean = float(spectra[1][0, 0].real) / total
    unrelated = 2 * max(float(squares[0, 0]) / total - mean * mean, 0.0)
    return SelfDifference(np.where(overlap >= 0.25 * total, error, np.inf), unrelated, reach)


@dataclass(frozen=True)
class LayerRepeats:
    """A layer's compressed luminance L/(1 + L) (so an HDR highlight neither dominates the search nor is copied
    by it unless it repeats) and its fully known, present pixels, zero-padded so that any shift up to the
    search's reach reads a view, and their :class:`SelfDifference`."""

    value: np.ndarray
    source: np.ndarray
    difference: SelfDifference

    @classmethod
    def of(cls, layer: np.ndarray, known: np.ndarray) -> LayerRepeats:
        """Of ``layer`` (a window reaching :data:`_REPEAT_MARGIN_PX` past its holes, or to the frame's edge)."""
        luminance = layer[..., :3].mean(axis=-1)
        value = luminance / (1 + np.maximum(luminance, 0))
        source = ((known >= 1) & (layer[..., 3] > 0)).astype(np.float32)
        difference = self_difference(value, source, _REPEAT_SEARCH_PX)
        margin = _REPEAT_MARGIN_PX
        pad = ((margin, margin), (margin, margin))
        return cls(np.pad(value, pad), np.pad(source, pad), difference)

    def view(self, rows: slice, cols: slice, dy: int = 0, dx: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(value, source) at layer ``rows``, ``cols`` shifted by (dy, dx) (within the margin)."""
        y, x = rows.start + dy + _REPEAT_MARGIN_PX, cols.start + dx + _REPEAT_MARGIN_PX
        height, width = rows.stop - rows.start, cols.stop - cols.start
        return self.value[y : y + height, x : x + width], self.source[y : y + height, x : x + width]


def _around(mask: np.ndarray, margin: int) -> tuple[slice, slice]:
    """The rows and columns of ``mask``'s nonzero pixels, widened by ``margin`` within the array."""
    ys, xs = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
    height, width = mask.shape
    return (slice(max(ys[0] - margin, 0), min(ys[-1] + margin + 1, height)),
            slice(max(xs[0] - margin, 0), min(xs[-1] + margin + 1, width)))  # fmt: skip
