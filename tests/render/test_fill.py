"""Hidden-surface fill: thin holes bridged across, the rest by the pull-push pyramid."""

import numpy as np

from rays_vfx.render.fill import bridge_thin_holes, pull_push_fill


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
    layer, near_out, known_out = bridge_thin_holes(hidden.copy(), near * known, known, 4)
    bar = (slice(8, 24), slice(18, 24))
    assert np.abs(layer[bar] - truth[bar]).max() < 1e-6  # the stripes go on behind the bar
    assert np.abs(near_out[bar] - near[bar]).max() < 1e-6 and (known_out[bar] == 1).all()
    # above and below the subject the bar's pixels have empty on both sides or only on one: not bridged
    assert (known_out[:8, 18:24] == 0).all() and (known_out[24:, 18:24] == 0).all()
    # the pyramid alone averages the stripes into a ghost of the bar
    (smooth,) = pull_push_fill([hidden], known)
    assert np.abs(smooth[bar][..., 0] - truth[bar][..., 0]).max() > 0.2


def test_a_hole_wider_than_the_reach_is_left_to_the_pyramid():
    truth, near, known = striped_subject_behind_a_bar(12)
    _, _, known_out = bridge_thin_holes(truth * known[..., None], near * known, known, 4)
    assert (known_out[8:24, 18:30] == 0).all()
