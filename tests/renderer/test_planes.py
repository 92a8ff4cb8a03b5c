import numpy as np

from rays_vfx.renderer.planes import assign_intervals, interval_count, inverse_depth, visible_range_diopters

PLANES = np.array([0.0, 0.25, 0.5, 0.75, 1.0])


def test_each_pixel_lies_in_one_interval_split_linearly():
    d = np.linspace(-0.2, 1.3, 301).astype(np.float32)
    index, t = assign_intervals(d, PLANES)
    assert index.min() == 0 and index.max() == interval_count(PLANES) - 1 == 3
    assert np.all((t >= 0) & (t <= 1))
    # (1 − t)·D_i + t·D_{i+1} reproduces the depth inside the span: the blur is linear in depth, no banding
    inside = (d >= 0) & (d <= 1)
    mean_plane = (1 - t) * PLANES[index] + t * PLANES[index + 1]
    assert np.allclose(mean_plane[inside], d[inside], atol=1e-6)
    assert np.allclose(mean_plane[d < 0], 0) and np.allclose(mean_plane[d > 1], 1)


def test_a_single_plane_is_one_interval():
    index, t = assign_intervals(np.array([0.1, 3.0], np.float32), np.array([0.5]))
    assert interval_count(np.array([0.5])) == 1 and not index.any() and not t.any()


def test_inverse_depth_and_visible_range():
    depth = np.array([[2.0, np.inf], [0.5, 4.0]], np.float32)
    diopters = inverse_depth(depth)
    assert np.allclose(diopters, [[0.5, 0.0], [2.0, 0.25]])
    alpha = np.array([[1, 1], [0, 1]], np.float32)
    assert visible_range_diopters(diopters, alpha) == (0.0, 0.5)


def test_a_surface_on_a_plane_stays_in_one_interval_through_rounding():
    planes = np.array([0.0, 1 / 6, 1 / 3, 0.5])
    on_plane = np.float32(1 / 3)  # 3 m, the focus plane
    rounded = np.array([on_plane, np.nextafter(on_plane, 0), np.nextafter(on_plane, 1), on_plane * (1 - 3e-7)])
    index, t = assign_intervals(rounded.astype(np.float32), planes)
    assert np.all(index == 2) and np.all(t == 0)
    index, t = assign_intervals(np.array([1 / 3 - 0.01], np.float32), planes)  # 6 % of a step away: not snapped
    assert index[0] == 1 and 0.9 < t[0] < 1
