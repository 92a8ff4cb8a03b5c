"""Kernels that vary across the frame: the grid-interpolated render against exact per-point kernels, and the cost
against the field-constant render."""

from __future__ import annotations

import math
import time

import numpy as np

from rays_vfx.dpsf.real_lens import real_lens_bank
from rays_vfx.optics.lens import ThinLens
from rays_vfx.optics.real_lens import RealLens
from rays_vfx.pipeline.frame import PlaneOptions, frame_bank
from rays_vfx.renderer.composite import RenderSettings, defocus
from rays_vfx.renderer.field import FieldBank, defocus_across_field

HEIGHT, WIDTH = 120, 180
#: Stated bound: each point's blur within this L1 distance (half the summed absolute difference, 0 … 1) of the
#: exact render with its own kernel, for the 5×5 grid and cat-eye 0.5 at a blur about 16 px across (measured: 0.029).
FIELD_L1_BOUND = 0.06


def _scene(points: list[tuple[int, int]], depth_m: float) -> tuple[np.ndarray, np.ndarray]:
    rgba = np.zeros((HEIGHT, WIDTH, 4), np.float32)
    rgba[..., 3] = 1  # opaque black background, far
    depth = np.full((HEIGHT, WIDTH), 1e3, np.float32)
    for row, col in points:
        rgba[row, col] = (1, 1, 1, 1)
        depth[row, col] = depth_m
    return rgba, depth


def _at(row: int, col: int) -> tuple[float, float]:
    half_diagonal = math.hypot(WIDTH, HEIGHT)
    return ((col + 0.5 - WIDTH / 2) * 2 / half_diagonal, (HEIGHT / 2 - row - 0.5) * 2 / half_diagonal)


def test_grid_interpolated_kernels_match_exact_per_point_kernels():
    lens = RealLens(ThinLens(50.0, 1.4, 3.0, 36.0 * 3), cat_eye=0.5)
    points = [(60, 90), (20, 30), (100, 160), (15, 170), (95, 20), (40, 120), (80, 60)]
    rgba, depth = _scene(points, 1.0)
    bank = frame_bank(lens, depth, rgba[..., 3], PlaneOptions())
    assert isinstance(bank, FieldBank) and bank.grid == 5
    settings = RenderSettings()
    render = lambda image, d, b, share: defocus(image, d, b, settings, share=share)  # noqa: E731
    approx = defocus_across_field(rgba, depth, bank, render)
    worst = 0.0
    for row, col in points:
        exact_bank = real_lens_bank(lens, bank.diopters, WIDTH, _at(row, col))
        single, single_depth = _scene([(row, col)], 1.0)
        exact = defocus(single, single_depth, exact_bank, settings)[..., 0]
        box = (slice(max(row - 14, 0), row + 15), slice(max(col - 14, 0), col + 15))
        near = np.zeros_like(exact)
        near[box] = 1
        ours = approx[..., 0] * near
        error = 0.5 * np.abs(ours - exact * near).sum() / (exact * near).sum()
        worst = max(worst, error)
    print(f"field interpolation: worst per-point L1 {worst:.3f}")
    assert worst < FIELD_L1_BOUND, worst


def test_field_render_costs_about_four_constant_renders():
    rgba, depth = _scene([(60, 90)], 1.0)
    rng = np.random.default_rng(1)
    rgba[..., :3] = rng.uniform(0, 1, (HEIGHT, WIDTH, 3))
    depth = rng.uniform(0.8, 6, (HEIGHT, WIDTH)).astype(np.float32)
    constant = frame_bank(ThinLens(50.0, 1.4, 3.0, 108.0), depth, rgba[..., 3], PlaneOptions())
    field = frame_bank(RealLens(ThinLens(50.0, 1.4, 3.0, 108.0), cat_eye=0.3), depth, rgba[..., 3], PlaneOptions())
    settings = RenderSettings()
    start = time.perf_counter()
    for _ in range(3):
        defocus(rgba, depth, constant, settings)
    one = (time.perf_counter() - start) / 3
    start = time.perf_counter()
    defocus_across_field(rgba, depth, field, lambda image, d, b, share: defocus(image, d, b, settings, share=share))
    assert time.perf_counter() - start < 12 * one + 0.5  # about 4 renders' worth of windows, with margins
