import math

import hcipy
import numpy as np
import pytest

from rays_vfx.dpsf.ray import ray_kernels
from rays_vfx.dpsf.wave import monochromatic_psf, strehl_ratio, wave_kernels
from rays_vfx.optics.eye import Eye
from rays_vfx.optics.wavefront import Wavefront
from tests.dpsf.eye_fixtures import ABERRATED, PERFECT, plain_eye, rms_diameter

LAMBDA_NM = 550.0
#: L1 distance allowed between our wave PSF and HCIPy's (both unit energy).
HCIPY_L1_TOL = 0.01


def radial_profile(psf: np.ndarray) -> np.ndarray:
    h = psf.shape[0] // 2
    return psf[h, h:]


def test_airy_first_zero_at_1_22_lambda_over_d():
    pupil_mm = 3.0
    airy_rad = 1.22 * LAMBDA_NM * 1e-9 / (pupil_mm * 1e-3)
    pitch = airy_rad / 10
    psf = monochromatic_psf(plain_eye(PERFECT, pupil_mm), 0.0, pitch, LAMBDA_NM, 30)
    profile = radial_profile(psf)
    i = int(np.argmin(profile[:20]))
    y0, y1, y2 = profile[i - 1 : i + 2]
    zero = (i + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)) * pitch
    assert zero == pytest.approx(airy_rad, rel=0.02)


def test_perfect_eye_has_strehl_one_and_small_aberrations_follow_marechal():
    assert strehl_ratio(plain_eye(PERFECT, 5.0), 0.0, LAMBDA_NM) == pytest.approx(1.0, abs=1e-6)
    for rms_um in (0.02, 0.04):
        w = Wavefront({(4, 0): rms_um}, 5.0)  # unit-RMS coefficient: the RMS error itself
        marechal = math.exp(-((2 * math.pi * rms_um / (LAMBDA_NM * 1e-3)) ** 2))
        assert strehl_ratio(plain_eye(w, 5.0), 0.0, LAMBDA_NM, samples=512) == pytest.approx(marechal, abs=0.02)


def test_strehl_from_the_psf_peak_matches_the_pupil_formula():
    pitch = 0.1 * LAMBDA_NM * 1e-9 / 5e-3
    w = Wavefront({(3, 1): 0.03, (2, 2): 0.02}, 5.0)
    perfect = monochromatic_psf(plain_eye(PERFECT, 5.0), 0.0, pitch, LAMBDA_NM, 20)
    aberrated = monochromatic_psf(plain_eye(w, 5.0), 0.0, pitch, LAMBDA_NM, 20)
    assert aberrated.max() / perfect.max() == pytest.approx(strehl_ratio(plain_eye(w, 5.0), 0.0, LAMBDA_NM), abs=0.03)


@pytest.mark.parametrize("defocus_d", [1.0, 2.5])
def test_wave_blur_converges_to_the_geometric_diameter_and_agrees_with_rays(defocus_d):
    pitch = 2 * math.tan(math.radians(23)) / 1280
    eye = plain_eye(ABERRATED, 5.0)
    (wave,) = wave_kernels(eye, [defocus_d], pitch, [LAMBDA_NM])
    (ray,) = ray_kernels(eye, [defocus_d], pitch, [LAMBDA_NM], rays=300_000)
    perfect_wave = wave_kernels(plain_eye(PERFECT, 5.0), [defocus_d], pitch, [LAMBDA_NM])[0]
    assert rms_diameter(perfect_wave, pitch, area_px2=1 / 6) == pytest.approx(5e-3 * defocus_d, rel=0.02)
    size = max(wave.shape[0], ray.shape[0])
    a, b = (np.pad(k, (size - k.shape[0]) // 2) for k in (wave, ray))
    assert np.abs(a - b).sum() < (0.35 if defocus_d < 2 else 0.25)  # the geometric regime


def test_energy_and_polychromatic_channels():
    pitch = 2 * math.tan(math.radians(23)) / 1280
    eye = Eye(ABERRATED, 5.0, 2.0)
    kernels = wave_kernels(eye, [0.0, 0.5, 1.25], pitch, [450.0, 550.0, 610.0])
    for k in kernels:
        assert k.shape[0] == 3 and np.allclose(k.sum(axis=(1, 2)), 1.0, atol=1e-5)
        assert np.all(k >= 0)
    # at the accommodation plane (0.5 D) green (555 nm reference) is sharper than blue
    sharp = kernels[1]
    assert sharp[1].max() > sharp[2].max()


@pytest.mark.parametrize(
    "coefficients",
    [{(2, 2): -0.1, (3, 1): 0.12, (3, -3): 0.05, (4, 0): 0.06}, {(3, -1): 0.2, (4, 2): 0.08}, {(2, 0): 0.25}],
)
@pytest.mark.parametrize("pixels_per_airy", [1.0, 2.0])
def test_matches_hcipy(coefficients, pixels_per_airy):
    """Independent reference: HCIPy's Fraunhofer propagator on a 512² pupil, point samples binned 9×9 per pixel.
    HCIPy's focal grid has +y up; our kernels run downward, hence the flip."""
    pupil_m = 4e-3
    lam_m = LAMBDA_NM * 1e-9
    pitch = lam_m / pupil_m / pixels_per_airy
    eye = plain_eye(Wavefront(coefficients, 6.0), 4.0)
    half = 24
    ours = monochromatic_psf(eye, 0.0, pitch, LAMBDA_NM, half)
    sub = 9
    n = sub * (2 * half + 1)
    grid = hcipy.make_pupil_grid(512, pupil_m * 1.05)
    aperture = hcipy.evaluate_supersampled(hcipy.make_circular_aperture(pupil_m), grid, 4)
    phase = 2 * np.pi * (-eye.simulated_wavefront.opd_um(grid.x * 1e3, grid.y * 1e3)) / (LAMBDA_NM * 1e-3)
    focal = hcipy.make_uniform_grid((n, n), (n * pitch / sub, n * pitch / sub))
    image = hcipy.FraunhoferPropagator(grid, focal, focal_length=1.0)(
        hcipy.Wavefront(aperture * np.exp(1j * phase), lam_m)
    )
    reference = np.asarray(image.power.shaped).reshape(2 * half + 1, sub, 2 * half + 1, sub).sum(axis=(1, 3))[::-1]
    reference /= reference.sum()
    assert np.abs(ours - reference).sum() < HCIPY_L1_TOL


def test_an_accommodating_eye_reuses_its_pupil_grid_and_gets_the_same_kernels():
    from dataclasses import replace

    from rays_vfx.dpsf import wave

    eye = Eye(ABERRATED, 4.0, 2.0)
    pitch = math.radians(20) / 160
    wave._pupil_grid.cache_clear()
    first = wave_kernels(eye, [0.5, 1.0], pitch, [550.0])
    misses = wave._pupil_grid.cache_info().misses
    wave_kernels(replace(eye, focus_distance_m=1.0), [1.0, 1.5], pitch, [550.0])  # accommodated 0.5 D more
    assert wave._pupil_grid.cache_info().misses == misses  # the same grids, evaluated once
    wave._pupil_grid.cache_clear()
    again = wave_kernels(eye, [0.5, 1.0], pitch, [550.0])
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
