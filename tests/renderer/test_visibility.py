"""First-order visibility across the aperture (rays_vfx.renderer.visibility) against a brute-force ray tracer: every
ray from a pixel through a point of the thin lens's aperture meets the (fully recorded) layers front to back."""

from pathlib import Path

import numpy as np
import pytest

import rays_vfx.renderer.visibility as visibility
from rays_vfx.dpsf.thin_lens import aperture_kernel
from rays_vfx.io.deep import DeepFrame
from rays_vfx.optics.lens import ThinLens
from rays_vfx.renderer.composite import RenderSettings
from rays_vfx.renderer.deep import defocus_deep
from tests.renderer.test_composite import bank_for

HEIGHT, WIDTH = 64, 96
LENS = ThinLens(85.0, 1.4, 2.5, 36.0 * WIDTH / 480)


def ray_traced(layers: list[tuple[np.ndarray, float]], lens: ThinLens, width: int, samples: int = 512) -> np.ndarray:
    """Premultiplied RGBA of fronto-parallel ``layers`` ((rgba (H, W, 4), depth m), near to far) through ``lens``:
    the ray through pixel p and aperture point a (unit disc, a Fibonacci spiral of ``samples``) meets the layer
    at inverse depth D at p + a·(D − D_f)·K/2 (K the blur diameter per diopter, px), looked up bilinearly (edges
    clamped, as the frame border continues), composited front to back; the mean over the aperture."""
    height = layers[0][0].shape[0]
    k = lens.coc_px_per_diopter(width) / 2
    n = np.arange(samples) + 0.5
    radius, angle = np.sqrt(n / samples), n * np.pi * (3 - np.sqrt(5))
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float64)
    out = np.zeros((height, width, 4))
    for ax, ay in zip(radius * np.cos(angle), radius * np.sin(angle), strict=True):
        transmit = np.ones((height, width, 1))
        for rgba, depth_m in layers:
            scale = k * (1 / depth_m - lens.focus_diopters)
            x, y = cols + ax * scale, rows + ay * scale
            x0, y0 = np.floor(x), np.floor(y)
            fx, fy = (x - x0)[..., None], (y - y0)[..., None]
            xs = [np.clip(x0 + d, 0, width - 1).astype(int) for d in (0, 1)]
            ys = [np.clip(y0 + d, 0, height - 1).astype(int) for d in (0, 1)]
            top = rgba[ys[0], xs[0]] * (1 - fx) + rgba[ys[0], xs[1]] * fx
            bottom = rgba[ys[1], xs[0]] * (1 - fx) + rgba[ys[1], xs[1]] * fx
            value = top * (1 - fy) + bottom * fy
            out += transmit * value
            transmit = transmit * (1 - value[..., 3:])
    return out / samples


def deep_layers(layers: list[tuple[np.ndarray, float]]) -> DeepFrame:
    """A deep frame recording every layer's covered pixels (all surfaces, hidden ones too)."""
    pixel, rgba, z = [], [], []
    for layer, depth_m in layers:
        where = np.flatnonzero(layer[..., 3].ravel() > 0)
        pixel.append(where)
        rgba.append(layer.reshape(-1, 4)[where])
        z.append(np.full(where.size, depth_m, np.float32))
    pixel, rgba, z = map(np.concatenate, (pixel, rgba, z))
    order = np.argsort(pixel, kind="stable")
    height, width = layers[0][0].shape[:2]
    return DeepFrame(Path("layers.exr"), height, width, pixel[order], rgba[order], z[order], z[order])


def rms_against_ray_tracing(layers, moments: bool, margin: int = 20) -> float:
    depths = np.array([[d for _, d in layers]], np.float32)
    bank = bank_for(depths, LENS, width=WIDTH)
    out = defocus_deep(deep_layers(layers), bank, RenderSettings(aperture_moments=moments))
    error = (out - ray_traced(layers, LENS, WIDTH))[margin:-margin, margin:-margin, :3]
    return float(np.sqrt((error**2).mean()))


def test_moment_kernels_whiten_the_aperture_and_turn_with_the_side_of_focus():
    disc = aperture_kernel(23.0)
    off_centre = np.roll(np.pad(disc, 3), 3, axis=1)  # an aperture image's centroid need not be the centre
    for kernel in (disc, aperture_kernel(23.0, blades=6), off_centre):
        half = kernel.shape[0] // 2
        y, x = np.mgrid[-half : half + 1, -half : half + 1]
        x, y = x - (kernel * x).sum(), y - (kernel * y).sum()
        mx, my = visibility.moment_kernels(kernel, +1.0)
        # the whitened aperture coordinate: E[u'] = 0, E[u' u'^T] = I
        cxx, cyy = (kernel * x * x).sum(), (kernel * y * y).sum()
        assert abs(mx.sum()) < 1e-6 and abs(my.sum()) < 1e-6
        assert (mx * x).sum() == pytest.approx(np.sqrt(cxx), rel=1e-4)
        assert (my * y).sum() == pytest.approx(np.sqrt(cyy), rel=1e-4)
        assert abs((mx * y).sum()) < 1e-4 * half
        assert np.array_equal(visibility.moment_kernels(kernel, -1.0)[0], -mx)
    assert not visibility.moment_kernels(np.ones((1, 1), np.float32), 1.0)[0].any()  # in focus: no moments


@pytest.mark.parametrize(("edge_m", "background_m"), [(1.2, 8.0), (1.2, 1.8), (4.0, 8.0)])
def test_a_blurred_edge_over_a_linear_background_matches_ray_tracing(edge_m, background_m):
    """First order is exact where the background varies linearly across the aperture: a blurred edge over a
    colour ramp, on opposite sides of focus and on the same side (near, far). Plain "over" treats the edge's
    transparency as the same for every ray and is off by the ramp's change across the hidden half."""
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
    wall = np.stack([0.1 + 0.008 * x, 0.8 - 0.006 * x, 0.3 + 0.004 * y, np.ones_like(x)], axis=-1)
    edge = np.zeros((HEIGHT, WIDTH, 4), np.float32)
    edge[:, 48:] = [0.05, 0.1, 0.05, 1.0]
    layers = [(edge, edge_m), (wall, background_m)]
    first_order, plain = rms_against_ray_tracing(layers, True), rms_against_ray_tracing(layers, False)
    assert first_order < 1.2e-3 and plain > 3e-3, (first_order, plain)  # measured 5.4-6.3e-4 against 3.3-5.7e-3


def test_a_blurred_bar_over_an_in_focus_subject_and_a_textured_wall(monkeypatch):
    """A dark bar at 1.2 m, a checkered subject in focus at 2.5 m, a textured wall at 8 m (all recorded):
    first-order visibility removes more than a third of plain "over"'s error against ray tracing; with the
    aperture's side of focus ignored (the ray through one side of the lens meets near and far layers on
    opposite sides) it is worse than plain "over"."""
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
    wall = np.ones((HEIGHT, WIDTH, 4), np.float32)
    wall[..., 0] = 0.5 + 0.45 * np.sin(x / 3.0) * np.cos(y / 5.0)
    wall[..., 1] = 0.3 + 0.25 * np.sign(np.sin(x / 4.0 + y / 7.0))
    wall[..., 2] = 0.2 + 0.004 * x
    subject = np.zeros((HEIGHT, WIDTH, 4), np.float32)
    inside = (np.abs(x - 52) < 14) & (np.abs(y - 32) < 18)
    subject[inside] = [0.9, 0.8, 0.2, 1.0]
    subject[inside & ((x // 4 + y // 4) % 2 == 0)] = [0.1, 0.2, 0.9, 1.0]
    bar = np.zeros((HEIGHT, WIDTH, 4), np.float32)
    bar[np.abs(x - 42) < 4] = [0.05, 0.05, 0.05, 1.0]
    layers = [(bar, 1.2), (subject, 2.5), (wall, 8.0)]
    first_order, plain = rms_against_ray_tracing(layers, True), rms_against_ray_tracing(layers, False)
    signed = visibility.moment_kernels
    monkeypatch.setattr(visibility, "moment_kernels", lambda kernel, sign: signed(kernel, 1.0))
    unsigned = rms_against_ray_tracing(layers, True)
    assert first_order < 0.65 * plain < 0.65 * unsigned, (
        first_order,
        plain,
        unsigned,
    )  # measured 0.0066, 0.0119, 0.0196


def test_a_thin_bar_cuts_a_crisp_shadow_into_a_lights_bokeh():
    """An HDR light (2×2 px at 60) in a dim wall at 8 m behind a thin dark bar at 1.2 m (3 px, blurred to 20 px):
    every ray from the light through the part of the lens the bar covers is blocked, so its bokeh shows a dark
    stripe, with the aperture's edge kept sharp around it. Traced highlights reproduce the stripe (the ray tracer
    has it at 0.36 of the bokeh's level, blurring and compositing dim the whole bokeh by 10 % instead) and keep
    the bokeh's edge ramp (10-90 %) within 2 px."""
    wall = np.zeros((HEIGHT, WIDTH, 4), np.float32)
    wall[..., :3], wall[..., 3] = 0.05, 1.0
    wall[30:32, 46:48, :3] = 60.0
    bar = np.zeros((HEIGHT, WIDTH, 4), np.float32)
    bar[:, 40:43] = [0.02, 0.02, 0.02, 1.0]
    layers = [(bar, 1.2), (wall, 8.0)]
    truth = ray_traced(layers, LENS, WIDTH, 4096)
    bank = bank_for(np.array([[1.2, 8.0]], np.float32), LENS, width=WIDTH)
    box = (slice(16, 48), slice(28, 66))
    errors, stripes = {}, {}
    for traced in (True, False):
        out = defocus_deep(deep_layers(layers), bank, RenderSettings(highlight_rays=traced))
        errors[traced] = float(np.sqrt(((out - truth)[box][..., :3] ** 2).mean()))
        row = out[31, 30:64, 0]
        level = np.median(row[row > 0.5])
        stripes[traced] = row[12:17].min() / level
        if traced:  # the bokeh's left edge: from 10 % to 90 % of the way up within 2 px
            rise = (row[:12] - row[0]) / (level - row[0])
            assert np.argmax(rise > 0.9) - np.argmax(rise > 0.1) <= 2, np.round(rise, 2)
    assert stripes[True] < 0.6 and stripes[False] > 0.8, stripes  # measured 0.53 against 0.85
    assert errors[True] < 0.4 * errors[False], errors  # measured 0.020 against 0.072


def _cell_means(image: np.ndarray, grid: int) -> np.ndarray:
    """Mean of (h, w[, C]) ``image`` over each grid cell (partial cells at the bottom and right: their pixels)."""
    h, w = image.shape[:2]
    cells = (-(-h // grid), -(-w // grid))
    out = np.zeros((*cells, *image.shape[2:]))
    for cy in range(cells[0]):
        for cx in range(cells[1]):
            out[cy, cx] = image[cy * grid : (cy + 1) * grid, cx * grid : (cx + 1) * grid].mean(axis=(0, 1))
    return out


@pytest.mark.parametrize("held", [False, True])
def test_first_order_over_and_under_follow_their_formulas_per_pixel_and_per_cell(held):
    """over_moments and under_moments against the formulas in their docstrings, in float64 (a window at the
    frame's bottom-right corner, odd-sized, so that its last cells are partial)."""
    grid = visibility.MOMENT_GRID_PX
    rng = np.random.default_rng(7)
    height, width, top, left = 23, 31, 12, 16  # a window on the grid, ending at the frame's edges
    h, w = height - top, width - left
    region = (slice(top, height), slice(left, width))
    cell_region = (slice(top // grid, None), slice(left // grid, None))
    front = rng.random((h, w, 4), dtype=np.float32)
    fx, fy = (0.05 * rng.standard_normal((*visibility.grid_shape(h, w), 4)).astype(np.float32) for _ in range(2))
    keep = rng.random((h, w), dtype=np.float32) if held else None
    k = keep if held else np.ones((h, w), np.float32)

    back = rng.random((height, width, 4), dtype=np.float32)
    frame_cells = visibility.grid_shape(height, width)
    gx, gy = (0.05 * rng.standard_normal((*frame_cells, 4)).astype(np.float32) for _ in range(2))
    uncovered = rng.random((height, width), dtype=np.float32)
    want_back, want_uncovered = back.astype(np.float64), uncovered.astype(np.float64)
    up = lambda cells: np.repeat(np.repeat(cells, grid, 0), grid, 1)[:h, :w]  # noqa: E731 (each pixel's cell)
    a, m = front[..., 3:].astype(np.float64), want_back[region].copy()
    g = [moment[cell_region].astype(np.float64) for moment in (gx, gy)]
    correction = up(fx[..., 3:]) * up(g[0]) + up(fy[..., 3:]) * up(g[1])
    want_back[region] = k[..., None] * front + (1 - a) * m - correction
    mean_m, mean_a, mean_k = _cell_means(m, grid), _cell_means(a, grid), _cell_means(k[..., None], grid)
    want_g = [mean_k * f + (1 - mean_a) * gm - mean_m * f[..., 3:] for f, gm in zip((fx, fy), g, strict=True)]
    if held:
        want_uncovered[region] *= 1 - a[..., 0]
    visibility.over_moments(front, (fx, fy), back, (gx, gy), region, keep, uncovered if held else None)
    assert np.abs(back - want_back).max() < 1e-5
    for moment, want in zip((gx, gy), want_g, strict=True):
        assert np.abs(moment[cell_region] - want).max() < 1e-5
    assert np.abs(uncovered - want_uncovered).max() < 1e-6

    out = rng.random((height, width, 4), dtype=np.float32)
    transmit = rng.random((height, width), dtype=np.float32)
    tx, ty = (0.05 * rng.standard_normal(frame_cells).astype(np.float32) for _ in range(2))
    want_out, t = out.astype(np.float64), transmit[region].astype(np.float64)
    tm = [moment[cell_region].astype(np.float64) for moment in (tx, ty)]
    seen = t[..., None] * front + up(tm[0][..., None]) * up(fx) + up(tm[1][..., None]) * up(fy)
    want_out[region] += k[..., None] * seen
    want_t = t * (1 - a[..., 0]) - (up(tm[0]) * up(fx[..., 3]) + up(tm[1]) * up(fy[..., 3]))
    mean_t, passing = _cell_means(t, grid), 1 - mean_a[..., 0]
    want_tm = [passing * moment - mean_t * f[..., 3] for f, moment in zip((fx, fy), tm, strict=True)]
    uncovered_before = uncovered.copy()
    visibility.under_moments(front, (fx, fy), out, transmit, (tx, ty), region, keep, uncovered if held else None)
    assert np.abs(out - want_out).max() < 1e-5 and np.abs(transmit[region] - want_t).max() < 1e-5
    for moment, want in zip((tx, ty), want_tm, strict=True):
        assert np.abs(moment[cell_region] - want).max() < 1e-5
    assert held or np.array_equal(uncovered, uncovered_before)
