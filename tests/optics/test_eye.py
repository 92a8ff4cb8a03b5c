import math

import numpy as np
import pytest

from rays_vfx.errors import InputError
from rays_vfx.optics.eye import Eye, chromatic_refraction_diopters, pixel_pitch_rad, sce_rho_per_mm2
from rays_vfx.optics.wavefront import Wavefront

FLAT = Wavefront({}, 6.0)


def test_chromatic_eye_reference_values():
    # Thibos et al. 1992: zero at c + q/p = 0.5900 µm, Rx(400 nm) = −1.722 D, Rx(700 nm) = +0.382 D
    assert chromatic_refraction_diopters(590.0) == pytest.approx(0.0, abs=2e-3)
    assert chromatic_refraction_diopters(400.0) == pytest.approx(-1.722, abs=1e-3)
    assert chromatic_refraction_diopters(700.0) == pytest.approx(0.382, abs=1e-3)
    eye = Eye(FLAT, 5.0, 2.0, reference_wavelength_nm=555.0)
    assert eye.chromatic_shift_diopters(555.0) == 0.0
    assert eye.chromatic_shift_diopters(450.0) < 0 < eye.chromatic_shift_diopters(650.0)  # blue myopic
    assert Eye(FLAT, 5.0, 2.0, chromatic_aberration=False).chromatic_shift_diopters(450.0) == 0.0


def test_stiles_crawford_is_an_intensity_factor_from_the_table():
    assert sce_rho_per_mm2(550.0) == pytest.approx(0.041)
    assert sce_rho_per_mm2(405.0) == pytest.approx(0.5 * (0.0565 + 0.0585))
    eye = Eye(FLAT, 6.0, math.inf)
    eta = eye.intensity_apodisation(np.array([0.0, 3.0]), np.array([0.0, 0.0]), 550.0)
    assert eta == pytest.approx([1.0, 10 ** (-0.041 * 9)])
    assert np.all(Eye(FLAT, 6.0, math.inf, stiles_crawford=False).intensity_apodisation(3.0, 0.0, 550.0) == 1)


def test_perspective_pixel_pitch_is_not_fov_over_width():
    pitch = pixel_pitch_rad(46.0, 1280)
    assert pitch == pytest.approx(2 * math.tan(math.radians(23)) / 1280)
    assert pitch != pytest.approx(math.radians(46) / 1280, rel=1e-3)
    with pytest.raises(InputError):
        pixel_pitch_rad(190.0, 1280)


def test_accommodation_defocus_and_validation():
    eye = Eye(FLAT, 5.0, 2.0, chromatic_aberration=False)
    assert eye.accommodation_diopters == pytest.approx(0.5)
    assert eye.defocus_diopters(1.5, 555.0) == pytest.approx(1.0)
    assert Eye(FLAT, 5.0, math.inf).accommodation_diopters == 0.0
    with pytest.raises(InputError, match="cannot enlarge"):
        _ = Eye(FLAT, 7.0, 2.0).simulated_wavefront
    with pytest.raises(InputError, match="pupil_diameter_mm"):
        Eye(FLAT, -1.0, 2.0)


def test_simulation_drops_piston_and_tilt():
    eye = Eye(Wavefront({(0, 0): 1.0, (1, 1): 0.5, (2, 0): 0.2}, 6.0), 6.0, 2.0)
    assert set(eye.simulated_wavefront.coefficients_um) == {(2, 0)}
