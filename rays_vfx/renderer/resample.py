"""Moving layers between resolutions: an area-average reduce and the bilinear enlarge aligned to its blocks (wide
kernels run at 1/2, 1/4 or 1/8 resolution, :mod:`rays_vfx.renderer.composite`)."""

from __future__ import annotations

import numpy as np

from rays_vfx.renderer.opencv import cv2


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
