"""HDR highlights: a bright light's bokeh keeps the aperture's edge at full resolution however wide the blur, and
the hidden-surface fill never spreads a highlight's radiance under nearer layers (no glow)."""

import numpy as np
import pytest

import rays_vfx.renderer.highlights as highlights
from rays_vfx.dpsf.bank import uniform_planes
from rays_vfx.dpsf.thin_lens import plane_step_diopters, thin_lens_bank
from rays_vfx.optics.lens import ThinLens
from rays_vfx.renderer.composite import RenderSettings, defocus

W, H = 192, 160
LENS = ThinLens(focal_length_mm=85.0, f_number=1.2, focus_distance_m=0.8, sensor_width_mm=36.0, blades=6)
FAR_M = 12.0


def _bank(depth_m: np.ndarray):
    d = 1.0 / depth_m
    step = plane_step_diopters(LENS, W, 1.5)
    planes = uniform_planes(float(d.min()), float(d.max()), step, anchor_diopters=LENS.focus_diopters, max_planes=512)
    return thin_lens_bank(LENS, W, planes)


def _light_scene(light: float = 400.0) -> tuple[np.ndarray, np.ndarray]:
    """A dim far wall with a 2×2 px light on it (blurred to the bank's widest kernel, reduced-resolution path)."""
    rgba = np.zeros((H, W, 4), np.float32)
    rgba[..., :3], rgba[..., 3] = 0.02, 1.0
    rgba[79:81, 95:97, :3] = light
    return rgba, np.full((H, W), FAR_M, np.float32)


@pytest.fixture(params=["highlights apart", "no highlight path"])
def level(request, monkeypatch):
    if request.param == "no highlight path":
        monkeypatch.setattr(highlights, "HIGHLIGHT_LEVEL", 1e30)
    return request.param


def test_bokeh_edge_stays_sharp_through_the_reduced_path(level):
    """The hexagon's edge ramp (10 → 90 % of the plateau, across a flat side) spans at most 2 px, as the
    full-resolution kernel's does, and at most 0.1 % of the light lies over 1 px outside the kernel's support."""
    rgba, depth = _light_scene()
    bank = _bank(depth)
    kernel = bank.kernels[0]
    assert RenderSettings().reduction(bank.narrow_radius_px(0)) > 1  # the wide-kernel path is what is tested
    out = defocus(rgba, depth, bank)[..., 0] - 0.02
    row = out[80, 96 - kernel.shape[0] // 2 - 4 : 96]  # from outside the disc to its centre, across a side
    plateau = row[-4:].mean()
    ramp = np.count_nonzero((row > 0.1 * plateau) & (row < 0.9 * plateau))
    support = np.zeros((H, W), bool)
    half = kernel.shape[0] // 2
    grown = np.pad(kernel > 0, 1) | np.pad(kernel > 0, ((2, 0), (1, 1))) | np.pad(kernel > 0, ((0, 2), (1, 1)))
    grown = grown | np.pad(kernel > 0, ((1, 1), (2, 0))) | np.pad(kernel > 0, ((1, 1), (0, 2)))
    support[80 - half - 1 : 80 + half + 2, 96 - half - 1 : 96 + half + 2] = grown
    outside = out[~support].clip(0).sum() / out.clip(0).sum()
    if level == "highlights apart":
        assert ramp <= 2 and outside < 1e-3, (ramp, outside)  # measured 3e-4
    else:  # the test can fail: the reduced path alone softens the edge
        assert ramp > 2 or outside >= 5e-3


def test_fill_does_not_spread_a_highlight_under_a_nearer_layer(level):
    """A light beside the silhouette of a sharp foreground card: the visible pixels get exactly the part of the
    light's bokeh that falls beside the card (the fill does not copy the light under the card, from where
    blurring would bring it back as a glow)."""
    rgba, depth = _light_scene(light=200.0)
    rgba[:, :90] = (0.3, 0.3, 0.3, 1.0)  # the card, in focus, left of the light
    depth[:, :90] = LENS.focus_distance_m
    bank = _bank(depth)
    out = defocus(rgba, depth, bank)
    reference = rgba.copy()
    reference[79:81, 95:97, :3] = 0.02  # the same frame without the light
    without = defocus(reference, depth, bank)
    kernel = bank.kernels[0]
    half = kernel.shape[0] // 2
    columns = np.arange(kernel.shape[1]) - half  # light pixels at x = 95, 96: the kernel's share landing at x ≥ 90
    beside = sum(kernel[:, columns + x >= 90].sum() for x in (95, 96)) / 2
    expected = 4 * (200.0 - 0.02) * beside
    excess = float((out[:, 90:, 0] - without[:, 90:, 0]).sum())
    if level == "highlights apart":
        assert excess == pytest.approx(expected, rel=0.02), excess / expected
    else:
        assert excess > 1.02 * expected


def test_aovs_take_the_beautys_highlight_share():
    """A light component AOV (half the beauty) blurred with the beauty's share stays exactly half the blurred
    beauty through the fill and the reduced path; by its own values it would not (its highlights differ)."""
    rgba, depth = _light_scene(light=3.0)
    rgba[:, :90] = (0.3, 0.3, 0.3, 1.0)
    depth[:, :90] = 0.5  # a blurred card beside the light: the far layer is filled under it
    bank = _bank(depth)
    beauty = defocus(rgba, depth, bank)
    half = rgba.copy()
    half[..., :3] *= 0.5
    with_share = defocus(half, depth, bank, share=highlights.highlight_share(rgba))
    assert np.allclose(with_share[..., :3], 0.5 * beauty[..., :3], rtol=1e-4, atol=1e-5)
    own = defocus(half, depth, bank)
    assert not np.allclose(own[..., :3], 0.5 * beauty[..., :3], rtol=1e-3, atol=1e-4)
