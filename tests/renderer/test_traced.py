"""Traced visibility for deep input (rays_vfx.renderer.traced) against a brute-force ray tracer through fully
recorded layers, and what it must keep: the fast path's pixels away from edges, no light through an opaque card,
and noise well below the fast path's error."""

from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

import rays_vfx.renderer.traced as traced
from rays_vfx.dpsf.aperture_rays import aperture_rays
from rays_vfx.io.deep import DeepFrame
from rays_vfx.renderer.composite import RenderSettings
from rays_vfx.renderer.deep import defocus_deep
from tests.renderer.test_composite import bank_for
from tests.renderer.test_visibility import HEIGHT, LENS, WIDTH, deep_layers, ray_traced

TRACED = RenderSettings(visibility="traced")


def _wall() -> np.ndarray:
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float32)
    wall = np.ones((HEIGHT, WIDTH, 4), np.float32)
    wall[..., 0] = 0.5 + 0.45 * np.sin(x / 3.0) * np.cos(y / 5.0)
    wall[..., 1] = 0.3 + 0.25 * np.sign(np.sin(x / 4.0 + y / 7.0))
    wall[..., 2] = 0.2 + 0.004 * x
    return wall


def _card(rows: slice, cols: slice, colour) -> np.ndarray:
    card = np.zeros((HEIGHT, WIDTH, 4), np.float32)
    card[rows, cols] = colour
    return card


SCENES = {
    # a dark bar at 1.2 m (blurred to 20 px) over a textured wall at 8 m
    "bar": [(_card(slice(None), slice(38, 46), [0.05, 0.05, 0.05, 1.0]), 1.2), (_wall(), 8.0)],
    # a blurred orange card at 1.6 m over the wall
    "card": [(_card(slice(20, 44), slice(30, 60), [0.9, 0.4, 0.1, 1.0]), 1.6), (_wall(), 8.0)],
    # the bar, a sharp checkered subject at focus and the wall
    "three": [
        (_card(slice(None), slice(38, 46), [0.05, 0.05, 0.05, 1.0]), 1.2),
        (_card(slice(14, 50), slice(38, 66), [0.9, 0.8, 0.2, 1.0]), 2.5),
        (_wall(), 8.0),
    ],
}


def _render(layers, settings: RenderSettings) -> np.ndarray:
    bank = bank_for(np.array([[d for _, d in layers]], np.float32), LENS, width=WIDTH)
    return defocus_deep(deep_layers(layers), bank, settings)


@pytest.mark.parametrize("scene", sorted(SCENES))
def test_traced_visibility_matches_a_ray_tracer_where_the_per_interval_blur_does_not(scene):
    """Each pixel's rays (1024 of them) traced through the samples agree with a brute-force ray tracer two to
    three times better than blurred layers composited with their first aperture moments (RMS, measured 0.0034
    against 0.0114 for the bar, 0.0033 against 0.0083 for the card, 0.0033 against 0.0071 for three layers)."""
    layers = SCENES[scene]
    truth = ray_traced(layers, LENS, WIDTH, 2048)
    inner = (slice(12, -12), slice(12, -12), slice(0, 3))
    errors = {
        v: float(np.sqrt(((_render(layers, RenderSettings(visibility=v, trace_rays=1024)) - truth)[inner] ** 2).mean()))
        for v in ("fast", "traced")
    }
    assert errors["traced"] < 0.5 * errors["fast"] and errors["traced"] < 0.004, errors


def test_away_from_edges_the_traced_frame_is_the_fast_one_to_the_bit():
    """Where no edge is within a blur radius, the per-interval blur is exact and stays: those pixels are the fast
    path's own, bit for bit; the traced share is a real part of the frame but not all of it."""
    layers = SCENES["card"]
    fast, done = _render(layers, RenderSettings()), _render(layers, TRACED)
    changed = np.any(fast != done, axis=-1)
    assert 0.05 < changed.mean() < 0.8, changed.mean()
    card_edge = ndimage.binary_dilation(layers[0][0][..., 3] > 0) ^ ndimage.binary_erosion(layers[0][0][..., 3] > 0)
    far_from_edges = ndimage.distance_transform_edt(~card_edge) > 30
    assert far_from_edges.any() and not changed[far_from_edges].any()


def test_a_light_behind_an_opaque_card_does_not_show_through_it():
    """An HDR light (3×3 px at 200) at 8 m wholly behind an opaque card at 1.8 m (7 px of blur), in every mode, with
    its rays traced apart or (no budget left) blurred with its layer: inside the card the frame is the card."""
    wall = np.zeros((HEIGHT, WIDTH, 4), np.float32)
    wall[..., :3], wall[..., 3] = 0.05, 1.0
    light = _card(slice(30, 33), slice(46, 49), [200.0, 180.0, 150.0, 1.0])
    light[30:33, 86:89] = [200.0, 180.0, 150.0, 1.0]  # and one in the open beside the card
    card = _card(slice(8, 56), slice(20, 76), [0.3, 0.2, 0.1, 1.0])
    layers = [(card, 1.8), (light, 8.0), (wall, 30.0)]
    inside = ndimage.binary_erosion(card[..., 3] > 0, iterations=10)
    import rays_vfx.renderer.highlights as highlights

    for budget in (highlights.HIGHLIGHT_RAY_STEPS, 0):
        for mode in ("fast", "traced"):
            settings = RenderSettings(visibility=mode)
            original = highlights.HighlightRays.steps
            highlights.HighlightRays.steps = budget
            try:
                out = _render(layers, settings)
            finally:
                highlights.HighlightRays.steps = original
            assert np.abs(out[inside][:, :3] - [0.3, 0.2, 0.1]).max() < 1e-3, (budget, mode)
    assert _render(layers, TRACED)[31, 87, 0] > 1  # the light in the open shows


def test_traced_noise_is_well_below_the_fast_paths_error():
    """256 stratified rays a pixel: their difference from 4096 rays (the noise) is under a third of the fast
    path's error against the ray tracer, within the traced region."""
    layers = SCENES["three"]
    truth = ray_traced(layers, LENS, WIDTH, 2048)
    fast = _render(layers, RenderSettings())
    few, many = (
        _render(layers, RenderSettings(visibility="traced", trace_rays=256)),
        _render(layers, RenderSettings(visibility="traced", trace_rays=4096)),
    )
    region = np.any(few != fast, axis=-1)
    noise = float(np.sqrt(((few - many)[region][:, :3] ** 2).mean()))
    error = float(np.sqrt(((fast - truth)[region][:, :3] ** 2).mean()))
    assert noise < error / 3, (noise, error)


def test_a_ray_crossing_a_tilted_surface_does_not_slip_through_it(monkeypatch):
    """A floor receding from 1 m to 6 m in front of a bright wall at 40 m, a dark post in front of both: no traced ray
    slips between two rows of the floor to the wall (the frame is nowhere brighter than the fast path's, by
    0.005); without the rule that stops it, rays slip (by up to 0.1, measured)."""
    rows = np.arange(HEIGHT, dtype=np.float32)
    depth = 1.0 / np.linspace(1.0, 1 / 6.0, HEIGHT)
    floor = np.zeros((HEIGHT, WIDTH, 4), np.float32)
    floor[..., 0] = 0.1 + 0.05 * np.sin(rows / 2.0)[:, None]
    floor[..., 1:3], floor[..., 3] = 0.1, 1.0
    bright = np.ones((HEIGHT, WIDTH, 4), np.float32)
    pixel = np.arange(HEIGHT * WIDTH)

    z = np.repeat(depth, WIDTH).astype(np.float32)
    deep = DeepFrame(
        Path("floor.exr"),
        HEIGHT,
        WIDTH,
        np.repeat(pixel, 2),
        np.stack([floor.reshape(-1, 4), bright.reshape(-1, 4)], 1).reshape(-1, 4),
        np.stack([z, np.full_like(z, 40.0)], 1).ravel(),
        np.stack([z, np.full_like(z, 40.0)], 1).ravel(),
    )
    bank = bank_for(np.array([[depth.min(), depth.max(), 40.0]], np.float32), LENS, width=WIDTH)
    # a near-edge mark so that the frame is traced: a dark post at 1 m down the middle
    post = np.flatnonzero(np.arange(HEIGHT * WIDTH) % WIDTH == 48)
    deep = DeepFrame(
        deep.path,
        HEIGHT,
        WIDTH,
        np.concatenate([deep.pixel, post]),
        np.concatenate([deep.rgba, np.tile([0.0, 0.0, 0.0, 1.0], (post.size, 1))]).astype(np.float32),
        np.concatenate([deep.z, np.full(post.size, 0.9, np.float32)]),
        np.concatenate([deep.zback, np.full(post.size, 0.9, np.float32)]),
    )
    settings = RenderSettings(visibility="traced", highlights=False)
    out = defocus_deep(deep, bank, settings)
    fast = defocus_deep(deep, bank, RenderSettings(highlights=False))
    inner = (slice(8, -8), slice(8, -8), 1)  # the floor's own green is 0.1, the wall's behind it 1
    gained = (out - fast)[inner]
    assert gained.max() < 0.005, gained.max()
    monkeypatch.setattr(traced, "CONTINUING_STEPS", 0)
    assert (defocus_deep(deep, bank, settings) - fast)[inner].max() > 0.03  # without the rule, rays slip through


def test_fewer_rays_than_the_declared_least_are_refused_by_the_declaration():
    from rays_vfx import params
    from rays_vfx.errors import InputError

    with pytest.raises(InputError, match="--trace-rays"):
        params.check("trace_rays", 8)
    assert aperture_rays(bank_for(np.array([[1.2, 8.0]], np.float32), LENS, width=WIDTH), 64).count == 64
