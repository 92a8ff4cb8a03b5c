import numpy as np
import pytest
from scipy import ndimage

from rays_vfx.compute.fft import next_smooth_size
from rays_vfx.dpsf.thin_lens import aperture_kernel
from rays_vfx.renderer.convolve import SpectrumCache, convolve_direct, convolve_fft, pad_edges

ALL_EDGES = (True, True, True, True)


def reference(layer: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """Direct convolution with edge replication, channel by channel (scipy.ndimage)."""
    channels = [ndimage.convolve(layer[..., c].astype(np.float64), kernel, mode="nearest") for c in range(4)]
    return np.stack(channels, axis=-1)


@pytest.mark.parametrize("diameter", [2.5, 6.0, 13.7])
@pytest.mark.parametrize("blades", [0, 5])
def test_fft_and_direct_match_a_plain_convolution(diameter, blades):
    rng = np.random.default_rng(5)
    layer = rng.random((37, 53, 4)).astype(np.float32)
    kernel = aperture_kernel(diameter, blades=blades, rotation_deg=20)
    expected = reference(layer, kernel)
    fft = convolve_fft([layer], [kernel], ["k"], ALL_EDGES, SpectrumCache())
    assert np.allclose(fft, expected, atol=2e-5)
    assert np.allclose(convolve_direct([layer], [kernel], ALL_EDGES), expected, atol=2e-5)


def test_interior_sides_pad_with_zeros():
    layer = np.ones((20, 20, 1), np.float32)
    kernel = aperture_kernel(6.0)
    out = convolve_fft([layer], [kernel], ["k"], (False, True, True, True), SpectrumCache())
    assert out[0, 10, 0] < 0.8 and np.isclose(out[19, 10, 0], 1.0, atol=1e-5)
    assert np.allclose(convolve_direct([layer], [kernel], (False, True, True, True)), out, atol=1e-5)


@pytest.mark.parametrize("edges", [ALL_EDGES, (False, True, True, False), (False, False, False, False)])
def test_direct_filtering_of_layers_that_arrive_grown(edges):
    rng = np.random.default_rng(8)
    layers = [rng.random((23, 31, 4)).astype(np.float32) for _ in range(2)]
    kernels = [aperture_kernel(7.0), aperture_kernel(3.0)]  # radius 3 and 1: one margin serves both
    expected = convolve_direct(layers, kernels, edges)
    grown = [pad_edges(layer, 3, edges) for layer in layers]
    assert np.allclose(convolve_direct(grown, kernels, edges, margin=3), expected, atol=1e-6)
    short = [pad_edges(layer, 2, edges) for layer in layers]  # a margin short of the widest kernel
    assert np.allclose(convolve_direct(short, kernels, edges, margin=2), expected, atol=1e-6)


def test_smooth_sizes_and_spectrum_cache():
    assert [next_smooth_size(n) for n in (1, 11, 1381, 2221)] == [1, 12, 1400, 2240]
    cache = SpectrumCache(budget_bytes=40_000)
    kernel = aperture_kernel(5.0)
    layer = np.zeros((30, 30, 1), np.float32)
    for _ in range(3):
        convolve_fft([layer], [kernel], ["k"], ALL_EDGES, cache)
    assert cache.misses == 1 and 0 < cache.held_bytes <= 40_000
    for key in "abcdefgh":  # more spectra than fit: the oldest go, the total stays within the budget
        convolve_fft([layer], [kernel], [key], ALL_EDGES, cache)
    assert cache.held_bytes <= 40_000 and "k" not in {k for k, _ in cache._entries}


@pytest.mark.parametrize("factor", [2, 4, 8])
def test_reduced_kernel_is_the_kernel_at_coarser_pixels(factor):
    from rays_vfx.renderer.convolve import reduced_kernel

    kernel = aperture_kernel(48.0, blades=5, rotation_deg=10)
    reduced = reduced_kernel(kernel, factor)
    assert reduced.sum() == pytest.approx(1.0, abs=1e-5)
    h = reduced.shape[0] // 2
    yy, xx = np.mgrid[-h : h + 1, -h : h + 1]
    fine_h = kernel.shape[0] // 2
    fy, fx = np.mgrid[-fine_h : fine_h + 1, -fine_h : fine_h + 1]
    # same centroid, and the same second moment once pixel sizes are accounted for: the continuous kernel has
    # the fine variance + 1/12 px²; grouping it into bins of width f adds f²/12 (Sheppard's correction)
    assert (reduced * xx).sum() * factor == pytest.approx((kernel * fx).sum(), abs=0.05 * factor)
    continuous_var = (kernel * fx**2).sum() + 1 / 12
    assert ((reduced * xx**2).sum() - 1 / 12) * factor**2 == pytest.approx(continuous_var, rel=0.02)
    direct = aperture_kernel(48.0 / factor, blades=5, rotation_deg=10)
    size = min(direct.shape[0], reduced.shape[0])
    crop = lambda k: k[(k.shape[0] - size) // 2 :][:size, (k.shape[0] - size) // 2 :][:, :size]  # noqa: E731
    assert np.abs(crop(reduced) - crop(direct)).max() < 0.25 * direct.max()
