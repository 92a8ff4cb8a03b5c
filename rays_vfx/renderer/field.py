"""Kernels that vary across the frame (a real lens's cat-eye vignetting): DPSF banks sampled on a grid of field
positions, and the frame rendered so that each pixel sees the banks of the grid nodes around it, interpolated
bilinearly.

The output is Σ_g w_g(x, y) · render_g(x, y), with w_g the bilinear ("tent") weights of the G×G grid nodes,
which sum to one everywhere. render_g is the ordinary layered render with node g's bank, computed only in the
window where w_g > 0 plus the blur's reach, so the cost is about four renders of the frame (each pixel lies in
four nodes' windows) whatever G is. Where the kernels change slowly across a cell this is the per-pixel render
to second order in the cell size; tests/renderer/test_field.py measures the error against exact per-pixel
kernels (a brute-force sum of individually rendered points).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rays_vfx.dpsf.bank import DpsfBank


@dataclass(frozen=True, eq=False)
class FieldBank:
    """``grid`` × ``grid`` banks on the same planes, ``banks[j][i]`` for the field position
    (−1 + 2i/(grid − 1), −1 + 2j/(grid − 1)) (x right, y up, −1 … 1 from the centre to the edges)."""

    grid: int
    banks: tuple[tuple[DpsfBank, ...], ...]

    @property
    def centre(self) -> DpsfBank:
        middle = self.grid // 2
        return self.banks[middle][middle]

    @property
    def diopters(self) -> np.ndarray:
        return self.centre.diopters

    @property
    def step_diopters(self) -> float:
        return self.centre.step_diopters

    @property
    def method(self) -> str:
        return f"{self.centre.method} ({self.grid}x{self.grid} field grid)"

    @property
    def kernels(self) -> tuple[np.ndarray, ...]:
        """The widest kernel of each plane over the grid (for reports)."""
        return tuple(
            max((b.kernels[p] for row in self.banks for b in row), key=lambda k: k.shape[-1])
            for p in range(len(self.diopters))
        )

    @property
    def max_radius_px(self) -> int:
        return max(b.max_radius_px for row in self.banks for b in row)


def field_positions(grid: int) -> np.ndarray:
    """The grid's field coordinates along one axis, −1 … 1."""
    return np.linspace(-1.0, 1.0, grid) if grid > 1 else np.zeros(1)


def _tent(coordinate: np.ndarray, centre: float, spacing: float) -> np.ndarray:
    return np.clip(1.0 - np.abs(coordinate - centre) / spacing, 0.0, 1.0)


def defocus_across_field(
    rgba: np.ndarray,
    depth_m: np.ndarray,
    bank: FieldBank,
    render: Callable[[np.ndarray, np.ndarray, DpsfBank, np.ndarray | None], np.ndarray],
    share: np.ndarray | None = None,
) -> np.ndarray:
    """Render premultiplied ``rgba`` (H, W, C) with field-dependent kernels; ``render(rgba, depth, bank, share)``
    is the field-constant renderer, called once per grid node on that node's window (with that window of the
    per-pixel highlight ``share``, see :mod:`rays_vfx.renderer.highlights`)."""
    height, width = depth_m.shape
    # pixel centres in field coordinates (x right, y up), −1 … 1 over the frame
    fx = (np.arange(width) + 0.5) / width * 2 - 1
    fy = 1 - (np.arange(height) + 0.5) / height * 2
    nodes = field_positions(bank.grid)
    spacing = nodes[1] - nodes[0] if bank.grid > 1 else np.inf
    out = np.zeros((height, width, rgba.shape[2]), dtype=np.float32)
    for j, node_y in enumerate(nodes):
        weight_y = _tent(fy, node_y, spacing) if bank.grid > 1 else np.ones(height)
        rows = np.flatnonzero(weight_y > 0)
        for i, node_x in enumerate(nodes):
            weight_x = _tent(fx, node_x, spacing) if bank.grid > 1 else np.ones(width)
            cols = np.flatnonzero(weight_x > 0)
            if rows.size == 0 or cols.size == 0:
                continue
            node_bank = bank.banks[j][i]
            reach = 3 * node_bank.max_radius_px
            top, bottom = max(rows[0] - reach, 0), min(rows[-1] + 1 + reach, height)
            left, right = max(cols[0] - reach, 0), min(cols[-1] + 1 + reach, width)
            region = (slice(top, bottom), slice(left, right))
            window = render(rgba[region], depth_m[region], node_bank, None if share is None else share[region])
            inner = window[rows[0] - top : rows[-1] + 1 - top, cols[0] - left : cols[-1] + 1 - left]
            weights = np.outer(weight_y[rows], weight_x[cols]).astype(np.float32)[..., None]
            out[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1] += weights * inner
    return out
