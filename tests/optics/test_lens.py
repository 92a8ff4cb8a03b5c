import numpy as np
import pytest

from rays_vfx.errors import InputError
from rays_vfx.optics.lens import ThinLens, planar_depth_from_ray_distance

LENS = ThinLens(focal_length_mm=50.0, f_number=1.4, focus_distance_m=3.0, sensor_width_mm=36.0)
WIDTH = 1920


def test_aperture_is_focal_length_over_f_number():
    assert LENS.aperture_diameter_mm == pytest.approx(50.0 / 1.4)


def test_coc_matches_potmesil_chakravarty_sensor_formula_scaled_to_the_pinhole_frame():
    # Closed form on the sensor: c = A·f·|z − z_f| / (z·(z_f − f)) (metres); the pinhole frame has
    # magnification f instead of v = f·z_f/(z_f − f), so c_px = c · (f / v) · W / s.
    f, a, zf = 0.05, 0.05 / 1.4, 3.0
    for z in (0.5, 1.1, 2.0, 3.0, 7.5, 100.0):
        c_sensor = a * f * abs(z - zf) / (z * (zf - f))
        v = f * zf / (zf - f)
        expected = c_sensor * (f / v) * WIDTH / 0.036
        assert LENS.coc_diameter_px(z, WIDTH) == pytest.approx(expected, rel=1e-9)


def test_coc_is_zero_in_focus_linear_in_inverse_depth_and_finite_at_infinity():
    assert LENS.coc_diameter_px(3.0, WIDTH) == pytest.approx(0.0, abs=1e-9)
    k = LENS.coc_px_per_diopter(WIDTH)
    assert LENS.coc_diameter_px(np.inf, WIDTH) == pytest.approx(k / 3.0)
    d = np.array([0.0, 0.1, 0.2, 0.3])
    assert np.allclose(np.diff(LENS.coc_diameter_px_at_diopters(d, WIDTH)), -0.1 * k)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"f_number": 0.0},
        {"focal_length_mm": -50.0},
        {"focus_distance_m": float("nan")},
        {"focus_distance_m": 0.04},  # inside the 50 mm focal length
        {"blades": 2},
    ],
)
def test_bad_lens_parameters_are_refused_by_name(kwargs):
    params = {"focal_length_mm": 50.0, "f_number": 2.0, "focus_distance_m": 3.0, "sensor_width_mm": 36.0}
    params.update(kwargs)
    with pytest.raises(InputError, match=next(iter(kwargs))):
        ThinLens(**params)


def test_ray_distance_to_planar_depth_matches_3d_geometry():
    height, width, f_mm, s_mm = 9, 16, 35.0, 36.0
    rng = np.random.default_rng(1)
    planar = rng.uniform(1.0, 10.0, (height, width))
    pitch = s_mm / width
    x = (np.arange(width) + 0.5 - width / 2) * pitch
    y = (np.arange(height) + 0.5 - height / 2) * pitch
    # The 3-D point on pixel (i, j)'s ray at planar depth z is (x·z/f, y·z/f, z).
    points = np.stack(np.broadcast_arrays(x[None, :] * planar / f_mm, y[:, None] * planar / f_mm, planar))
    distance = np.linalg.norm(points, axis=0)
    assert np.allclose(planar_depth_from_ray_distance(distance, f_mm, s_mm), planar, rtol=1e-6)
