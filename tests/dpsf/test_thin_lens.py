import math

import numpy as np
import pytest

from rays_vfx.dpsf.bank import uniform_planes
from rays_vfx.dpsf.thin_lens import aperture_kernel, plane_step_diopters, thin_lens_bank
from rays_vfx.errors import InputError
from rays_vfx.optics.lens import ThinLens

#: Tolerance on a measured blur diameter (the issue's acceptance bound).
DIAMETER_TOL_PX = 0.5


def rms_radius(kernel: np.ndarray) -> float:
    half = kernel.shape[0] // 2
    y, x = np.mgrid[-half : half + 1, -half : half + 1]
    return float(np.sqrt((kernel * (x**2 + y**2)).sum() / kernel.sum()))


@pytest.mark.parametrize("diameter", [1.5, 3.0, 7.3, 20.0, 61.8])
def test_disc_kernel_has_unit_energy_and_the_predicted_diameter(diameter):
    kernel = aperture_kernel(diameter)
    assert kernel.sum() == pytest.approx(1.0, abs=1e-6)
    # A uniform disc of radius R has RMS radius R/√2 (+1/12 px² per axis for pixel area).
    measured = 2 * math.sqrt(rms_radius(kernel) ** 2 - 1 / 6) * math.sqrt(2)
    assert measured == pytest.approx(diameter, abs=DIAMETER_TOL_PX)
    assert kernel.sum() == pytest.approx(1.0)
    area = np.count_nonzero(kernel > kernel.max() * 0.5)
    assert 2 * math.sqrt(area / math.pi) == pytest.approx(diameter, abs=max(DIAMETER_TOL_PX, 0.06 * diameter))


def test_sub_pixel_blur_is_the_identity():
    assert np.array_equal(aperture_kernel(0.0), np.ones((1, 1), np.float32))
    assert np.array_equal(aperture_kernel(0.9), np.ones((1, 1), np.float32))


@pytest.mark.parametrize("blades", [5, 6, 8])
def test_polygon_aperture_area_matches_the_inscribed_polygon(blades):
    diameter = 40.0
    kernel = aperture_kernel(diameter, blades=blades, rotation_deg=10.0)
    r = diameter / 2
    polygon_area = 0.5 * blades * r * r * math.sin(2 * math.pi / blades)
    support = kernel / kernel.max()
    assert support.sum() == pytest.approx(polygon_area, rel=0.01)
    assert kernel.sum() == pytest.approx(1.0, abs=1e-6)


def test_polygon_rotation_turns_the_kernel():
    a = aperture_kernel(30.0, blades=5, rotation_deg=0.0)
    b = aperture_kernel(30.0, blades=5, rotation_deg=36.0)
    assert np.allclose(a[:, ::-1], b, atol=1e-6)  # turning a pentagon by 36° mirrors it left-right
    assert not np.allclose(a, b, atol=1e-3)


def test_planes_are_uniform_anchored_and_capped():
    planes = uniform_planes(0.05, 1.0, 0.1, anchor_diopters=1 / 3, max_planes=64)
    assert np.allclose(np.diff(planes), 0.1)
    assert np.isclose(planes, 1 / 3).any()
    assert planes[0] <= 0.05 and planes[-1] >= 1.0
    capped = uniform_planes(0.0, 10.0, 0.01, max_planes=16)
    assert len(capped) <= 16 and capped[0] <= 0 and capped[-1] >= 10
    assert len(uniform_planes(0.5, 0.5, 0.1, max_planes=8)) == 1
    with pytest.raises(InputError):
        uniform_planes(1.0, 0.5, 0.1, max_planes=8)


def test_bank_kernels_follow_the_lens_and_step_bounds_the_blur_change():
    lens = ThinLens(50.0, 2.0, 2.0, 36.0)
    width = 1920
    step = plane_step_diopters(lens, width, coc_step_px=1.0)
    planes = uniform_planes(0.0, 2.0, step, anchor_diopters=lens.focus_diopters, max_planes=512)
    bank = thin_lens_bank(lens, width, planes)
    diameters = lens.coc_diameter_px_at_diopters(planes, width)
    assert np.diff(diameters).__abs__().max() <= 1.0 + 1e-9
    for kernel, d in zip(bank.kernels, diameters, strict=True):
        assert kernel.shape[0] == (1 if d <= 1 else 2 * math.ceil(d / 2 + 0.5) + 1)
    assert bank.key == thin_lens_bank(lens, width, planes).key
    assert bank.key != thin_lens_bank(ThinLens(50.0, 2.8, 2.0, 36.0), width, planes).key


def test_a_rack_focus_meets_the_same_kernels_again():
    """Planes anchored on the focus keep their blurs as the focus moves (the blur is A·|D − D_f|), so the next
    frame's kernels are this frame's, content for content, and their spectra can be reused."""
    width = 1920
    banks = []
    for focus_m in (2.0, 2.5):
        lens = ThinLens(85.0, 1.4, focus_m, 36.0, blades=5)
        step = plane_step_diopters(lens, width, coc_step_px=1.5)
        planes = uniform_planes(0.1, 1.2, step, anchor_diopters=lens.focus_diopters, max_planes=512)
        banks.append(thin_lens_bank(lens, width, planes))
    first, second = ({(key, bank.side(p)) for p, key in enumerate(bank.kernel_keys)} for bank in banks)
    assert len(first & second) >= 0.8 * min(len(first), len(second))
    assert len(set(banks[0].kernel_keys)) > 0.9 * len(banks[0].kernel_keys)  # distinct blurs, distinct keys


@pytest.mark.parametrize("blades, squeeze", [(0, 1.0), (6, 1.0), (5, 1.0), (0, 2.0), (7, 1.33)])
@pytest.mark.parametrize("diameter_px", [2.3, 9.0, 31.7, 88.0])
def test_only_edge_pixels_need_subsamples(blades, squeeze, diameter_px):
    """Subsampling just the pixels near the edge gives exactly what subsampling every pixel gives."""
    from rays_vfx.dpsf.thin_lens import SUPERSAMPLING, _inside_margin, aperture_kernel

    kernel = aperture_kernel(diameter_px, blades=blades, rotation_deg=11.0, squeeze=squeeze)
    n, ss = kernel.shape[0], SUPERSAMPLING
    offsets = (np.arange(n * ss) + 0.5) / ss - 0.5 - n // 2
    margin = _inside_margin(offsets[None, :], offsets[:, None], diameter_px / 2, blades, 11.0, squeeze)
    every = np.clip(margin * ss + 0.5, 0, 1).reshape(n, ss, n, ss).mean(axis=(1, 3))
    np.testing.assert_allclose(kernel, (every / every.sum()).astype(np.float32), rtol=1e-6, atol=1e-9)
    assert ((kernel > 0) & (kernel < kernel.max())).any()  # the edge is anti-aliased
