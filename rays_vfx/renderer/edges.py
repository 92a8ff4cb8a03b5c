"""Anti-aliased edge pixels split by coverage.

A renderer filters colour over more than a pixel but writes one depth per pixel (a point sample, or the nearest
surface), so a pixel on a silhouette holds a mix of the nearer and the farther surface at one of their depths:
blurred with that depth's kernel, the other surface's share is blurred wrongly (a sharp figure drags a line of
blurred background along its edge, a blurred post drags a sharp line of what is behind it).

Where a pixel's 3 × 3 neighbourhood spans a depth discontinuity of at least a plane step, its colour is matted
against its neighbours: F, the mean of the neighbours on the near side, B of those on the far side (off the edge
where there are such), and the
coverage a = argmin |C − (a·F + (1 − a)·B)| of the nearer surface. The pixel becomes two fragments: a·(F's
colour) at the near depth and B at the far depth, behind it. The sharper of the two takes what the fit leaves
(C − (1 − a)·B when the near surface is the sharper, so an in-focus figure's edge pixel keeps its colour
exactly); a far fragment always takes its neighbours' colour, as it is seen only through the near one's blurred
edge, where a residual divided by (1 − a) would show as a line. Fragments are linear in the image, so AOVs split
by the beauty's geometry stay its linear companions.

On the truth suite's four Cycles scenes (flat input): +0.4 to +2.4 dB overall, +0.6 to +2.7 dB within 12 px of
depth edges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rays_vfx.compute.passes import compiled_pass
from rays_vfx.renderer.opencv import cv2
from rays_vfx.renderer.planes import inverse_depth

#: Coverages outside this range are left whole (the pixel is one surface, up to noise).
MIN_COVERAGE, MAX_COVERAGE = 0.05, 0.95
#: A pixel is split only if its colour lies this close to the line between its two sides' colours (squared
#: distance over squared contrast): a texture's own variation is not coverage.
MAX_MISFIT = 0.05
_OFFSETS = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx]


@dataclass(frozen=True)
class EdgeSplit:
    """Edge pixels (row-major indices of an (H, W) frame) and how each is split: which of its 8 neighbours are
    on the near and far side, the near surface's ``coverage``, both sides' depth (m) and whether the near one
    is the sharper."""

    pixels: np.ndarray
    near: np.ndarray
    far: np.ndarray
    coverage: np.ndarray
    near_m: np.ndarray
    far_m: np.ndarray
    near_sharper: np.ndarray
    shape: tuple[int, int]

    def with_far_highlights(self, share: np.ndarray) -> np.ndarray:
        """The highlight ``share`` (H, W) with the edge pixels whose far side holds a highlight taken too: their
        far fragment has that side's colour (a light beside a silhouette), which must not be filled or blurred
        softer (:mod:`rays_vfx.renderer.highlights`)."""
        far_side = (_neighbours(share[..., None], self.pixels)[..., 0] * self.far).max(axis=1)
        out = share.copy()
        out.reshape(-1)[self.pixels] = np.maximum(share.reshape(-1)[self.pixels], far_side)
        return out

    def fragments(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(near, far) fragments (N, C) of ``image`` (H, W, C) at the edge pixels, by this split's geometry."""
        centre = image.reshape(-1, image.shape[-1])[self.pixels]
        around = _neighbours(image, self.pixels)  # (N, 8, C)
        near = _mean(around, self.near)
        far = _mean(around, self.far)
        a = self.coverage[:, None]
        kept = np.where(self.near_sharper[:, None], centre - (1 - a) * far, a * near)
        return kept.astype(np.float32), far.astype(np.float32)


def split_edges(rgba: np.ndarray, depth_m: np.ndarray, gap_diopters: float, focus_diopters: float) -> EdgeSplit | None:
    """The opaque edge pixels of premultiplied ``rgba`` (H, W, 4) whose neighbourhood spans at least
    ``gap_diopters`` of inverse depth, matted against their neighbours (None: no such pixel)."""
    height, width = depth_m.shape
    diopters = inverse_depth(depth_m)
    square = np.ones((3, 3), np.uint8)
    nearest = cv2.dilate(diopters, square, borderType=cv2.BORDER_REPLICATE)
    farthest = cv2.erode(diopters, square, borderType=cv2.BORDER_REPLICATE)
    candidate = (nearest - farthest >= gap_diopters) & (rgba[..., 3] >= 1 - 1e-3)
    pixels = np.flatnonzero(candidate)
    if pixels.size == 0:
        return None
    around_d = _neighbours(diopters[..., None], pixels)[..., 0]  # (N, 8)
    near_side, far_side = nearest.reshape(-1)[pixels], farthest.reshape(-1)[pixels]
    near = np.abs(around_d - near_side[:, None]) < 0.5 * gap_diopters
    far = np.abs(around_d - far_side[:, None]) < 0.5 * gap_diopters
    near, far = near & ~far, far & ~near
    # neighbours along the edge are mixed themselves: each side's colour comes from its neighbours off the edge,
    # where it has any
    on_edge = _neighbours(candidate[..., None], pixels)[..., 0]
    near = np.where((near & ~on_edge).any(axis=1, keepdims=True), near & ~on_edge, near)
    far = np.where((far & ~on_edge).any(axis=1, keepdims=True), far & ~on_edge, far)
    around = _neighbours(rgba, pixels)
    f, b = _mean(around, near)[:, :3], _mean(around, far)[:, :3]
    colour = rgba.reshape(-1, 4)[pixels, :3]
    step = f - b
    contrast = (step * step).sum(axis=1)
    coverage = ((colour - b) * step).sum(axis=1) / np.maximum(contrast, 1e-12)
    keep = near.any(axis=1) & far.any(axis=1) & (coverage > MIN_COVERAGE) & (coverage < MAX_COVERAGE)
    keep &= contrast > 1e-4  # the two sides must differ to tell them apart
    off_line = colour - (b + coverage[:, None] * step)
    keep &= (off_line * off_line).sum(axis=1) <= MAX_MISFIT * contrast  # and the pixel must be a mix of them
    if not keep.any():
        return None
    near_d, far_d = near_side[keep], far_side[keep]
    with np.errstate(divide="ignore"):
        near_m = (1.0 / near_d).astype(np.float32)
        far_m = np.where(far_d > 0, 1.0 / np.maximum(far_d, 1e-12), np.inf).astype(np.float32)
    sharper = np.abs(near_d - focus_diopters) <= np.abs(far_d - focus_diopters)
    return EdgeSplit(
        pixels[keep], near[keep], far[keep], coverage[keep].astype(np.float32), near_m, far_m, sharper, (height, width)
    )


def _neighbours(image: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """The 8 neighbours (edges repeated) of each of ``pixels`` in ``image`` (H, W, C): (N, 8, C)."""
    height, width = image.shape[:2]
    rows, cols = pixels // width, pixels % width
    return np.stack(
        [image[np.clip(rows + dy, 0, height - 1), np.clip(cols + dx, 0, width - 1)] for dy, dx in _OFFSETS], axis=1
    )


def _mean(around: np.ndarray, mask: np.ndarray) -> np.ndarray:
    weight = mask[..., None].astype(np.float32)
    return (around * weight).sum(axis=1) / np.maximum(weight.sum(axis=1), 1.0)


@compiled_pass(
    "(f4[:, :, ::1], f4[:, ::1], f4[:, ::1], i8[::1], f4[:, ::1], i4[::1], f4[::1], i8, i8, i8, i8, i8, i8)",
)
def _add(layer, near_share, known, pixels, values, index, fraction, interval, top, left, width, first, stop):  # noqa: E501  # pragma: no cover
    height, span = layer.shape[:2]
    for k in range(first, stop):
        if index[k] != interval:
            continue
        y, x = pixels[k] // width - top, pixels[k] % width - left
        if not (0 <= y < height and 0 <= x < span):
            continue
        for c in range(4):
            layer[y, x, c] += values[k, c]
        near_share[y, x] += fraction[k] * values[k, 3]
        if known.shape[0] > 0:
            known[y, x] = np.float32(1.0)


def add_far_fragments(
    layer: np.ndarray,
    near_share: np.ndarray,
    known: np.ndarray | None,
    split: EdgeSplit,
    far: np.ndarray,
    index: np.ndarray,
    fraction: np.ndarray,
    interval: int,
    region: tuple[slice, slice],
) -> None:
    """Add the far fragments of ``interval`` (their planes' ``index``, ``fraction``) to its layer over
    ``region`` of the frame, in place: colour and coverage, the near plane's share, and ``known`` 1 there (the
    fragment is seen, not guessed)."""
    rows, cols = region
    mask = known if known is not None else np.empty((0, 0), np.float32)
    _add(
        layer,
        near_share,
        mask,
        split.pixels,
        far,
        index,
        fraction,
        interval,
        rows.start,
        cols.start,
        split.shape[1],
        0,
        split.pixels.size,
    )
