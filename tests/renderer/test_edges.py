"""Anti-aliased edge pixels split by coverage: the matting recovers a mixed pixel's coverage, an in-focus
silhouette keeps its anti-aliased edge over a blurred background, and the split is linear (AOVs follow the
beauty)."""

from dataclasses import replace

import numpy as np
import pytest

from rays_vfx.optics.lens import ThinLens
from rays_vfx.renderer.composite import RenderSettings, defocus, frame_edge_split
from rays_vfx.renderer.edges import split_edges
from tests.renderer.test_composite import bank_for

H, W = 64, 96
CARD, WALL = np.array([0.9, 0.5, 0.2, 1.0], np.float32), np.array([0.1, 0.3, 0.6, 1.0], np.float32)


def _edge_frame(coverage: float, edge_depth_m: float):
    """A card at 2 m on the left, a wall at 20 m on the right, and between them one column of pixels holding
    ``coverage`` of the card, whose (point-sampled) depth is ``edge_depth_m``."""
    rgba = np.empty((H, W, 4), np.float32)
    rgba[:, :40], rgba[:, 40:] = CARD, WALL
    rgba[:, 40] = coverage * CARD + (1 - coverage) * WALL
    depth = np.full((H, W), 20.0, np.float32)
    depth[:, :40] = 2.0
    depth[:, 40] = edge_depth_m
    return rgba, depth


@pytest.mark.parametrize("edge_depth_m", [2.0, 20.0])
def test_a_mixed_pixel_is_matted_against_its_neighbours(edge_depth_m):
    rgba, depth = _edge_frame(0.35, edge_depth_m)
    split = split_edges(rgba, depth, 0.03, 0.5)
    column = split.pixels % W
    mixed = column == 40
    assert mixed.sum() == H and set(column) <= {39, 40, 41}
    np.testing.assert_allclose(split.coverage[mixed], 0.35, atol=1e-5)
    np.testing.assert_allclose(split.near_m[mixed], 2.0)
    np.testing.assert_allclose(split.far_m[mixed], 20.0)
    near, far = split.fragments(rgba)
    np.testing.assert_allclose(near[mixed], np.broadcast_to(0.35 * CARD, (H, 4)), atol=1e-5)
    np.testing.assert_allclose(far[mixed], np.broadcast_to(WALL, (H, 4)), atol=1e-6)


def test_an_in_focus_silhouette_keeps_its_anti_aliased_edge_over_a_blurred_wall():
    """Focused on the card: its edge pixels are half card, half wall, and the (uniform) wall behind blurs to
    itself, so the truth keeps them as they are. Their depth says wall: unsplit, the card's half is blurred away
    with the wall's kernel."""
    lens = ThinLens(50.0, 1.4, 2.0, 36.0)
    rgba, depth = _edge_frame(0.5, 20.0)
    bank = bank_for(depth, lens, width=W)
    assert bank.radius_px(0) >= 2  # the wall is well out of focus
    edge = (slice(8, -8), 40)
    split = defocus(rgba, depth, bank)[edge]
    whole = defocus(rgba, depth, bank, replace(RenderSettings(), split_edges=False))[edge]
    expected = 0.5 * CARD + 0.5 * WALL
    assert np.abs(split - expected).max() < 2e-3, np.abs(split - expected).max()
    assert np.abs(whole - expected).max() > 0.05  # the test can fail: without the split the edge is lost


def test_the_split_is_linear_so_aovs_follow_the_beauty():
    rgba, depth = _edge_frame(0.4, 20.0)
    bank = bank_for(depth, ThinLens(50.0, 1.4, 2.0, 36.0), width=W)
    split = frame_edge_split(rgba, depth, bank)
    aov = rgba.copy()
    aov[..., :3] *= 0.5  # a pass half the beauty, over the beauty's coverage (as AOV stacks are defocused)
    beauty = defocus(rgba, depth, bank, split=split)
    np.testing.assert_allclose(
        defocus(aov, depth, bank, split=split)[..., :3], 0.5 * beauty[..., :3], rtol=1e-5, atol=1e-6
    )
    near, far = split.fragments(rgba)
    near2, far2 = split.fragments(3 * rgba)
    np.testing.assert_allclose(near2, 3 * near, rtol=1e-6)
    np.testing.assert_allclose(far2, 3 * far, rtol=1e-6)


def test_texture_without_a_depth_edge_is_never_split():
    rng = np.random.default_rng(1)
    rgba = np.concatenate([rng.random((H, W, 3)), np.ones((H, W, 1))], -1).astype(np.float32)
    depth = np.broadcast_to(np.linspace(2.0, 2.4, H, dtype=np.float32)[:, None], (H, W)).copy()
    assert split_edges(rgba, depth, 0.03, 0.5) is None


def test_an_edge_pixel_beside_a_light_has_its_far_fragment_blurred_as_a_highlight():
    """A card's anti-aliased edge over an HDR light: the mixed pixel's far fragment has the light's colour, so it
    is taken as highlight (kept out of the fill and the reduced path) although the mixed pixel itself is not
    bright enough to be one; pixels with no light on their far side keep their share."""
    from rays_vfx.renderer.highlights import highlight_share

    rgba, depth = _edge_frame(0.9, 2.0)
    light = np.array([10.0, 9.0, 8.0, 1.0], np.float32)
    rgba[20:30, 41:] = light
    rgba[20:30, 40] = 0.9 * CARD + 0.1 * light  # brightest channel 1.81: below the highlight threshold, 2
    share = highlight_share(rgba)
    assert share[25, 40] == 0 and share[25, 41] == 1
    split = split_edges(rgba, depth, 0.03, 0.5)
    widened = split.with_far_highlights(share)
    assert (widened[20:30, 40] == 1).all()
    assert (widened[:15, 40] == 0).all() and (widened[40:, 40] == 0).all()  # their far side is the plain wall
    assert (widened >= share).all() and np.array_equal(widened[:, 42:], share[:, 42:])
