"""Hidden-surface fill: thin holes filled with the layer's repeating texture or bridged across, the rest by the
pull-push pyramid."""

import numpy as np

from rays_vfx.renderer.fill import pull_push_fill
from rays_vfx.renderer.holes import TextureBudget, fill_thin_holes, plan_texture
from rays_vfx.renderer.texture import self_difference


def fill_with_budget(layer, near_share, known, budget: TextureBudget | None):
    """:func:`fill_thin_holes` (reach 4 px) with the texture fill ``budget`` pays for, as a frame plans it."""
    return fill_thin_holes(layer, near_share, known, 4, plan_texture(known, budget))


def striped_subject_behind_a_bar(bar_px: int):
    """A subject with horizontal stripes (2 px) across the frame's middle, background known empty above and
    below it, and a vertical bar ``bar_px`` wide hiding part of both (premultiplied by what is known)."""
    height, width = 32, 40
    rows = np.arange(height)[:, None] * np.ones((1, width))
    layer = np.zeros((height, width, 4), np.float32)
    subject = (rows >= 8) & (rows < 24)
    layer[subject] = 1.0
    layer[..., 0] = np.where(subject, 0.2 + 0.6 * ((rows // 2) % 2), 0)
    near = (0.25 * layer[..., 3]).astype(np.float32)
    known = np.ones((height, width), np.float32)
    known[:, 18 : 18 + bar_px] = 0.0
    return layer, near, known


def test_texture_continues_behind_a_thin_bar_and_not_past_the_silhouette():
    truth, near, known = striped_subject_behind_a_bar(6)
    hidden = truth * known[..., None]
    layer, near_out, known_out = fill_with_budget(hidden.copy(), near * known, known, TextureBudget())
    bar = (slice(8, 24), slice(18, 24))
    assert np.abs(layer[bar] - truth[bar]).max() < 1e-6  # the stripes go on behind the bar
    assert np.abs(near_out[bar] - near[bar]).max() < 1e-6 and (known_out[bar] == 1).all()
    # above and below the subject the bar's pixels have empty on both sides or only on one: not bridged
    assert (known_out[:8, 18:24] == 0).all() and (known_out[24:, 18:24] == 0).all()
    # the pyramid alone averages the stripes into a ghost of the bar
    (smooth,) = pull_push_fill([hidden], known)
    assert np.abs(smooth[bar][..., 0] - truth[bar][..., 0]).max() > 0.2


def checkered_subject(height=64, width=96, square=8, subject=(slice(12, 52), slice(8, 88))):
    """A sharp checker (two colours, ``square`` px) on a subject surrounded by known-empty background."""
    y, x = np.indices((height, width))
    layer = np.zeros((height, width, 4), np.float32)
    layer[subject] = 1.0
    light = ((y // square + x // square) % 2).astype(np.float32)
    layer[..., 0] = np.where(layer[..., 3] > 0, 0.15 + 0.7 * light, 0)
    layer[..., 2] = np.where(layer[..., 3] > 0, 0.8 - 0.5 * light, 0)
    return layer, (0.25 * layer[..., 3]).astype(np.float32)


def test_a_check_edge_under_a_thin_bar_comes_back_where_the_checker_puts_it():
    truth, near = checkered_subject()
    known = np.ones(truth.shape[:2], np.float32)
    known[:, 36:44] = 0  # an 8 px bar over the check edge at x = 40
    assert (truth[20, 36:44, 0] > 0.5).any() and (truth[20, 36:44, 0] < 0.5).any()  # interpolation cannot
    layer, near_out, known_out = fill_with_budget(truth * known[..., None], near * known, known, TextureBudget())
    inside = (slice(12, 52), slice(36, 44))
    assert np.abs(layer[inside] - truth[inside]).max() < 1e-6
    assert np.abs(near_out[inside] - near[inside]).max() < 1e-6 and (known_out[inside] == 1).all()
    assert (known_out[:10, 36:44] == 0).all() and (known_out[54:, 36:44] == 0).all()  # not past the silhouette


def test_a_silhouette_under_a_bar_keeps_its_texture_at_the_expected_coverage():
    truth, near = checkered_subject(subject=(slice(12, 52), slice(8, 60)))
    known = np.ones(truth.shape[:2], np.float32)
    known[:, 52:60] = 0  # the subject's right edge lies under the bar's right side
    layer, _, known_out = fill_with_budget(truth * known[..., None], near * known, known, TextureBudget())
    row = layer[30, 52:60]
    coverage = row[:, 3]
    assert (np.diff(coverage) < 0).all() and 0.7 < coverage[0] < 1 and 0 < coverage[-1] < 0.2  # a ramp
    colour = row[:, 0] / coverage
    assert np.abs(colour - truth[30, 52:60, 0]).max() < 1e-5  # the checker, not an average of it
    assert (known_out[:10, 52:60] == 0).all()  # the bar above the subject: nothing there to continue


def test_the_repeats_of_a_tile_are_its_periods():
    rng = np.random.default_rng(3)
    tile = rng.random((12, 20)).astype(np.float32)
    value = np.tile(tile, (8, 6))
    mask = np.ones_like(value)
    mask[30:50, 40:48] = 0
    offsets = self_difference(value, mask, 48).repeats(10, 8)
    assert len(offsets) >= 4 and (0, 20) in offsets and (12, 0) in offsets
    assert all(dy % 12 == 0 and dx % 20 == 0 for dy, dx in offsets)


def test_noise_has_no_repeat_and_is_bridged_across():
    rng = np.random.default_rng(4)
    value = rng.random((64, 96)).astype(np.float32)
    assert self_difference(value, np.ones_like(value), 48).repeats(10, 8) == []
    truth = np.zeros((64, 96, 4), np.float32)
    truth[..., 0], truth[..., 3] = value, 1
    known = np.ones(value.shape, np.float32)
    known[:, 40:46] = 0
    layer, _, _ = fill_with_budget(truth * known[..., None], np.zeros_like(known), known, TextureBudget())
    expected = (3 * truth[20, 39, 0] + 4 * truth[20, 46, 0]) / 7  # x = 43: 4 steps left, 3 right
    assert abs(layer[20, 43, 0] - expected) < 1e-6


def test_a_bar_as_wide_as_at_1080p_is_filled_from_the_checker_and_a_wall_is_not():
    truth, near = checkered_subject(height=128, width=200, square=16, subject=(slice(16, 112), slice(8, 192)))
    for bar_px, filled in ((40, True), (60, False)):  # TEXTURE_REACHES_PX: holes up to 48 px
        known = np.ones(truth.shape[:2], np.float32)
        known[:, 80 : 80 + bar_px] = 0
        layer, _, known_out = fill_with_budget(truth * known[..., None], near * known, known, TextureBudget())
        inside = (slice(16, 112), slice(80, 80 + bar_px))
        if filled:
            assert np.abs(layer[inside] - truth[inside]).max() < 1e-6
        else:
            assert (known_out[inside] == 0).all()  # left to the pyramid


def test_the_texture_fill_stops_when_the_frames_budget_is_spent():
    truth, near = checkered_subject()
    known = np.ones(truth.shape[:2], np.float32)
    known[:, 36:44] = 0
    budget = TextureBudget(1_000)  # less than the window around the bar (the whole 64 × 96 frame)
    layer, _, _ = fill_with_budget(truth * known[..., None], near * known, known, budget)
    inside = (slice(12, 52), slice(36, 44))
    assert budget.pixels == 1_000 and np.abs(layer[inside] - truth[inside]).max() > 0.3  # only bridged
    for spare in (TextureBudget(), None):
        layer, _, _ = fill_with_budget(truth * known[..., None], near * known, known, spare)
        assert (np.abs(layer[inside] - truth[inside]).max() < 1e-6) == (spare is not None)
