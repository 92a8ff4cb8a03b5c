import math

import numpy as np
import pytest

from rays_vfx.dpsf.ray import pupil_samples, ray_kernels
from rays_vfx.optics.eye import Eye
from rays_vfx.optics.wavefront import Wavefront
from tests.dpsf.eye_fixtures import PERFECT, plain_eye, rms_diameter

PITCH = 2 * math.tan(math.radians(23)) / 1280  # 46° over 1280 px
GEOMETRIC_TOL = 0.02


@pytest.mark.parametrize(("pupil_mm", "defocus_d"), [(5.0, 1.0), (5.0, 2.5), (3.0, 2.0), (6.0, 0.5)])
def test_defocus_blur_diameter_is_pupil_times_defocus(pupil_mm, defocus_d):
    eye = plain_eye(PERFECT, pupil_mm)
    (kernel,) = ray_kernels(eye, [defocus_d], PITCH, [555.0], rays=400_000)
    expected = pupil_mm * 1e-3 * defocus_d
    assert rms_diameter(kernel, PITCH, area_px2=1 / 6) == pytest.approx(expected, rel=GEOMETRIC_TOL)
    assert kernel.sum() == pytest.approx(1.0, abs=1e-6)


def test_accommodation_and_myopia_move_the_sharp_plane():
    # a −3 D myope focused at infinity sees 3 D (33 cm) sharply; the plane at 0 D is blurred by p·3 D
    myope = Wavefront({}, 5.0).with_defocus_diopters(3.0)
    eye = plain_eye(myope, 5.0)
    sharp, far = ray_kernels(eye, [3.0, 0.0], PITCH, [555.0], rays=200_000)
    assert sharp.shape[0] <= 3 and sharp.max() > 0.2
    assert rms_diameter(far, PITCH) == pytest.approx(5e-3 * 3.0, rel=GEOMETRIC_TOL)
    accommodating = plain_eye(PERFECT, 5.0, focus_m=0.5)
    (focused,) = ray_kernels(accommodating, [2.0], PITCH, [555.0], rays=200_000)
    assert focused.shape[0] <= 3


def second_moments(kernel):
    h = kernel.shape[0] // 2
    yy, xx = np.mgrid[-h : h + 1, -h : h + 1]
    return (kernel * xx**2).sum(), (kernel * yy**2).sum()


def test_astigmatism_blurs_along_the_predicted_axis():
    # Power vectors (Thibos et al. 1997): the refraction of meridian θ is M + J0·cos 2θ + J45·sin 2θ and its
    # rays are sharp at D = D_a − M(θ). c(2,2) < 0 gives J0 > 0: the horizontal meridian (θ = 0) is sharp at
    # D = −J0, where the vertical meridian's rays still spread: a vertical line; at D = +J0, a horizontal one.
    w = Wavefront({(2, 2): -0.6}, 5.0)
    j0 = w.power_vector().J0
    assert j0 > 0
    eye = plain_eye(w, 5.0)
    least_confusion, vertical, horizontal = ray_kernels(eye, [0.0, -j0, j0], PITCH, [555.0], rays=200_000)
    var_x, var_y = second_moments(least_confusion)
    assert var_x == pytest.approx(var_y, rel=0.05)
    var_x, var_y = second_moments(vertical)
    assert var_x < 0.05 * var_y
    var_x, var_y = second_moments(horizontal)
    assert var_y < 0.05 * var_x
    oblique = Wavefront({(2, -2): -0.6}, 5.0)  # J45 > 0: the 45° meridian is sharp at D = −J45
    (line,) = ray_kernels(plain_eye(oblique, 5.0), [-oblique.power_vector().J45], PITCH, [555.0], rays=200_000)
    h = line.shape[0] // 2
    yy, xx = np.mgrid[-h : h + 1, -h : h + 1]
    up = -yy  # image rows run downward
    along_45 = (line * ((xx + up) / math.sqrt(2)) ** 2).sum()
    along_135 = (line * ((xx - up) / math.sqrt(2)) ** 2).sum()
    assert along_45 < 0.05 * along_135  # the 135° meridian's rays still spread: a line along 135°


def test_chromatic_aberration_focuses_blue_in_front_of_red():
    # an eye focused at infinity for 555 nm: blue is myopic (sharp nearer), red hyperopic (sharp farther)
    eye = Eye(PERFECT, 5.0, math.inf, chromatic_aberration=True, stiles_crawford=False)
    planes = np.linspace(-1.0, 1.5, 11)
    blue = [rms_diameter(k, PITCH) for k in ray_kernels(eye, planes, PITCH, [450.0], rays=50_000)]
    red = [rms_diameter(k, PITCH) for k in ray_kernels(eye, planes, PITCH, [650.0], rays=50_000)]
    assert planes[int(np.argmin(blue))] > 0.5 and planes[int(np.argmin(red))] < 0.0


def test_pupil_samples_fill_the_disc_uniformly():
    x, y = pupil_samples(6.0, 100_000)
    r = np.hypot(x, y)
    assert r.max() <= 3.0
    assert np.mean(r <= 1.5) == pytest.approx(0.25, abs=1e-3)  # area fraction of the inner half radius
    assert abs(x.mean()) < 1e-3 and abs(y.mean()) < 1e-3
