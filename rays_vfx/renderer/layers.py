"""A depth interval's layer, in one pass each (numba): its bounding box in the interval map, taking it out of the
frame, splitting it between its two planes, compositing it "over" the result, and normalising the coverage of
an opaque frame. Float32 arithmetic in the order of the array expressions each docstring gives."""

from __future__ import annotations

import numpy as np

from rays_vfx.compute.passes import _ONE, _ZERO, EPS, compiled_pass
from rays_vfx.compute.threads import by_rows


@compiled_pass("(i4[:, ::1], i8, i8[:, ::1], i8[:, ::1], i8, i8)")
def _row_extents(index, count, first, last, row0, row1):  # pragma: no cover - compiled
    height, width = index.shape
    for y in range(row0, row1):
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
    by_rows(_row_extents, height, index.size, np.ascontiguousarray(index), count, first, last)
    boxes: list[tuple[slice, slice] | None] = []
    for k in range(count):
        rows = np.flatnonzero(first[k] >= 0)
        if rows.size == 0:
            boxes.append(None)
            continue
        cols = slice(int(first[k, rows].min()), int(last[k, rows].max()) + 1)
        boxes.append((slice(int(rows[0]), int(rows[-1]) + 1), cols))
    return boxes


@compiled_pass(
    "(f4[:, :, ::1], i4[:, ::1], f4[:, ::1], i8, i8, i8, b1, f4[:, :, ::1], f4[:, ::1], f4[:, ::1], i8, i8)",
    "(f4[:, :, :], i4[:, ::1], f4[:, ::1], i8, i8, i8, b1, f4[:, :, ::1], f4[:, ::1], f4[:, ::1], i8, i8)",
)
def _extract(
    rgba, index, fraction, interval, top, left, fill, layer, near_share, known, row0, row1
):  # pragma: no cover
    height, width = near_share.shape
    unknown = 0
    for y in range(row0, row1):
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
    unknown = sum(
        by_rows(
            _extract,
            shape[0],
            near_share.size,
            rgba,
            index,
            fraction,
            interval,
            rows.start,
            cols.start,
            fill,
            layer,
            near_share,
            known,
        )
    )
    return layer, near_share, known if fill and unknown else None


@compiled_pass("(f4[:, :, ::1], f4[:, ::1], i8, i8, f4[:, :, ::1], f4[:, :, ::1], i8, i8)")
def _split(layer, near_share, top, left, far, near, row0, row1):  # pragma: no cover - compiled
    height, width = near_share.shape
    for out_y in range(row0, row1):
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
    by_rows(_split, shape[0], shape[0] * shape[1], layer, near_share, top, left, far, near)
    return far, near


@compiled_pass("(f4[:, :, ::1], f4[:, :, ::1], i8, i8, i8, i8)")
def _over(front, back, top, left, row0, row1):  # pragma: no cover - compiled
    height, width = front.shape[:2]
    for y in range(row0, row1):
        for x in range(width):
            transmit = _ONE - front[y, x, 3]
            for c in range(4):
                back[top + y, left + x, c] = back[top + y, left + x, c] * transmit + front[y, x, c]


def over_in_place(front: np.ndarray, back: np.ndarray, region: tuple[slice, slice]) -> None:
    """back[region] ← back[region]·(1 − front.a) + front for premultiplied (h, w, 4) layers (``back`` is the
    whole frame, so one compiled version serves every window)."""
    rows, cols = region
    by_rows(_over, front.shape[0], front.shape[0] * front.shape[1], front, back, rows.start, cols.start)


@compiled_pass("(f4[:, :, ::1], i8, i8)")
def _normalise(image, row0, row1):  # pragma: no cover - compiled
    height, width = image.shape[:2]
    for y in range(row0, row1):
        for x in range(width):
            inverse = _ONE / max(image[y, x, 3], EPS)
            for c in range(3):
                image[y, x, c] = image[y, x, c] * inverse
            image[y, x, 3] = _ONE


def normalise_coverage(image: np.ndarray) -> None:
    """In place, for a frame composited from an opaque input: colour ÷ max(a, EPS), and a = 1 exactly."""
    by_rows(_normalise, image.shape[0], image.shape[0] * image.shape[1], image)
