import math

import numpy as np
import pytest

from rays_vfx.errors import InputError
from rays_vfx.optics.wavefront import Wavefront, fit_slopes
from rays_vfx.optics.zernike import zernike

ABERRATED = Wavefront(
    {(2, 0): 0.8, (2, 2): -0.3, (2, -2): 0.15, (3, -1): 0.12, (3, 3): -0.05, (4, 0): 0.09, (4, -2): 0.03, (6, 0): 0.02},
    pupil_diameter_mm=6.0,
    wavelength_nm=555.0,
)


def test_power_vector_check_value_for_a_minus_3_d_myope():
    # optics_conventions.md: a −3 D myope at a 5 mm pupil has c(2,0) = 3·2.5²/(4√3) = +2.7063 µm
    c20 = 3 * 2.5**2 / (4 * math.sqrt(3))
    assert c20 == pytest.approx(2.7063, abs=1e-4)
    pv = Wavefront({(2, 0): c20}, 5.0).power_vector()
    assert (pv.M, pv.J0, pv.J45) == pytest.approx((-3.0, 0.0, 0.0))
    assert Wavefront({}, 5.0).with_defocus_diopters(3.0).power_vector().M == pytest.approx(-3.0)
    astig = Wavefront({(2, 2): -0.5, (2, -2): 0.25}, 6.0).power_vector()
    assert (astig.J0, astig.J45) == pytest.approx((2 * math.sqrt(6) * 0.5 / 9, -2 * math.sqrt(6) * 0.25 / 9))


@pytest.mark.parametrize("new_pupil", [5.7, 4.0, 3.0])
def test_rescaling_matches_a_numerical_re_projection(new_pupil):
    scaled = ABERRATED.rescaled(new_pupil)
    # re-project numerically: sample W inside the new pupil and fit the same terms by least squares
    c = (np.arange(301) + 0.5) / 301 * 2 - 1
    u, v = np.meshgrid(c, c)
    keep = u**2 + v**2 <= 1
    u, v = u[keep], v[keep]
    w = ABERRATED.opd_um(u * new_pupil / 2, v * new_pupil / 2)
    terms = sorted(scaled.coefficients_um)
    design = np.stack([zernike(n, m, u, v) for n, m in terms], axis=1)
    fitted, *_ = np.linalg.lstsq(design, w, rcond=None)
    assert np.allclose([scaled.coefficients_um[t] for t in terms], fitted, atol=1e-6)


def test_rescaling_matches_schwiegerlings_fourth_order_closed_form():
    w = Wavefront({(2, 0): 0.8, (2, 2): -0.3, (4, 0): 0.09, (4, 2): 0.04, (4, -2): -0.02, (2, -2): 0.1}, 6.0)
    eps = 4.5 / 6.0
    c = w.rescaled(4.5).coefficients_um
    assert c[(4, 0)] == pytest.approx(eps**4 * 0.09)
    assert c[(2, 0)] == pytest.approx(eps**2 * (0.8 - math.sqrt(15) * (1 - eps**2) * 0.09))
    assert c[(2, 2)] == pytest.approx(eps**2 * (-0.3 - math.sqrt(15) * (1 - eps**2) * 0.04))
    assert c[(2, -2)] == pytest.approx(eps**2 * (0.1 - math.sqrt(15) * (1 - eps**2) * -0.02))


def test_enlarging_the_pupil_is_refused():
    with pytest.raises(InputError, match="cannot enlarge"):
        ABERRATED.rescaled(7.0)


def test_bad_coefficients_are_refused():
    with pytest.raises(InputError, match=r"invalid Zernike \(n, m\) = \(2, 1\)"):
        Wavefront({(2, 1): 0.1}, 5.0)
    with pytest.raises(InputError, match="is nan"):
        Wavefront({(2, 0): float("nan")}, 5.0)
    with pytest.raises(InputError, match="pupil_diameter_mm"):
        Wavefront({}, 0.0)


def shack_hartmann_lenslets(pupil_mm: float, pitch_mm: float):
    c = np.arange(-pupil_mm / 2, pupil_mm / 2 + 1e-9, pitch_mm)
    x, y = np.meshgrid(c, c)
    keep = np.hypot(x, y) <= pupil_mm / 2 - pitch_mm / 2
    return x[keep], y[keep]


def test_shack_hartmann_fit_recovers_known_coefficients():
    x, y = shack_hartmann_lenslets(6.0, 0.3)
    sx, sy = ABERRATED.slope(x, y)
    fitted, residual = fit_slopes(x, y, sx, sy, pupil_diameter_mm=6.0, max_order=6)
    for term, value in ABERRATED.coefficients_um.items():
        assert fitted.coefficients_um[term] == pytest.approx(value, abs=1e-3)
    assert residual < 1e-9


def test_shack_hartmann_with_too_few_lenslets_is_an_error():
    x, y = shack_hartmann_lenslets(6.0, 2.0)
    sx, sy = ABERRATED.slope(x, y)
    with pytest.raises(InputError, match="lenslets give"):
        fit_slopes(x, y, sx, sy, pupil_diameter_mm=6.0, max_order=6)
