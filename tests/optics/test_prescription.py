"""Prescriptions against closed forms: the written form, power vectors (Thibos, Wheeler & Horner 1997), the vertex
formula, the Zernike terms a lens adds, and what an eye wearing one sees."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rays_vfx.dpsf import eye_bank
from rays_vfx.errors import InputError
from rays_vfx.optics.eye import pixel_pitch_rad
from rays_vfx.optics.prescription import Prescription, parse_rx, power_vector, sphero_cylinder
from rays_vfx.optics.wavefront import Wavefront
from rays_vfx.pipeline.shot import eye_view
from tests.dpsf.eye_fixtures import rms_diameter


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("-2.00 -0.75 x 180", (-2.0, -0.75, 180.0, 0.0)),
        ("+1.25 +0.50 x 90", (1.25, 0.5, 90.0, 0.0)),
        ("-3.00 DS", (-3.0, 0.0, 0.0, 0.0)),
        ("plano", (0.0, 0.0, 0.0, 0.0)),
        ("pl -1.00 x 45 add +2.25", (0.0, -1.0, 45.0, 2.25)),
        ("+0.50 / -1.50 x 010, add 1.50", (0.5, -1.5, 10.0, 1.5)),
        ("-.75 -.25 @ 5", (-0.75, -0.25, 5.0, 0.0)),
        ("+2.00", (2.0, 0.0, 0.0, 0.0)),
        ("-1.00 D -0.50 DC x 90", (-1.0, -0.5, 90.0, 0.0)),
    ],
)
def test_the_written_forms_are_read(text, expected):
    rx = parse_rx(text)
    assert (rx.sphere_d, rx.cylinder_d, rx.axis_deg, rx.add_d) == expected and rx.vertex_mm == 12.0


@pytest.mark.parametrize("text", ["-2.00 x 180", "two dioptres", "-2.00 -0.75 x 200", "-40 DS", "+1 add -1", ""])
def test_what_is_no_prescription_is_refused_by_name(text):
    with pytest.raises(InputError, match=r"^--rx: "):
        parse_rx(text)


def test_power_vectors_of_the_paper_and_the_two_cylinder_forms():
    # Thibos, Wheeler & Horner 1997: M = S + C/2, J0 = −C/2·cos 2A, J45 = −C/2·sin 2A
    vector = power_vector(-2.0, -1.0, 90.0)
    assert (vector.M, vector.J0, vector.J45) == pytest.approx((-2.5, -0.5, 0.0), abs=1e-12)
    assert power_vector(-2.0, -1.0, 45.0).J45 == pytest.approx(0.5)
    minus = power_vector(-1.0, -2.0, 30.0)
    plus = power_vector(-3.0, 2.0, 120.0)  # the same lens transposed
    assert (minus.M, minus.J0, minus.J45) == pytest.approx((plus.M, plus.J0, plus.J45), abs=1e-12)
    assert sphero_cylinder(minus, minus_cylinder=False) == pytest.approx((-3.0, 2.0, 120.0))


def test_a_prescription_round_trips_through_zernikes_within_a_hundredth_and_a_degree():
    rng = np.random.default_rng(3)
    for _ in range(200):
        sphere, cylinder = rng.uniform(-10, 10), rng.uniform(-6, 6)
        axis = float(rng.integers(0, 180)) if abs(cylinder) > 0.25 else 0.0
        rx = Prescription(round(sphere * 4) / 4, round(cylinder * 4) / 4, axis, vertex_mm=0.0)  # a contact lens
        for pupil in (3.0, 6.0):
            worn = rx.worn_by(Wavefront({}, pupil))
            lens = worn.power_vector()  # eye + lens is refracted by −lens
            back = sphero_cylinder(type(lens)(-lens.M, -lens.J0, -lens.J45), minus_cylinder=rx.cylinder_d <= 0)
            assert back[0] == pytest.approx(rx.sphere_d, abs=0.01) and back[1] == pytest.approx(rx.cylinder_d, abs=0.01)
            if abs(rx.cylinder_d) > 0.01:
                assert abs((back[2] - rx.axis_deg + 90) % 180 - 90) <= 1.0


def test_the_vertex_formula_carries_each_meridian_to_the_cornea():
    assert Prescription(2.0).corneal_power_vector().M == pytest.approx(2.0 / (1 - 0.012 * 2.0))
    assert Prescription(-8.0, vertex_mm=14).corneal_power_vector().M == pytest.approx(-8.0 / (1 + 0.014 * 8.0))
    rx = Prescription(-4.0, -2.0, 90.0)  # meridians −4 D at 90°, −6 D at 180°
    sphere, cylinder, axis = sphero_cylinder(rx.corneal_power_vector())
    assert sphere == pytest.approx(-4.0 / (1 + 0.048)) and axis == pytest.approx(90.0)
    assert sphere + cylinder == pytest.approx(-6.0 / (1 + 0.072))
    assert Prescription(1.0, add_d=2.0).lens_power_vector().M == pytest.approx(3.0)


def test_worn_and_taken_off_is_the_eye_again():
    eye = Wavefront({(2, 0): 1.2, (2, 2): -0.3, (3, 1): 0.1, (4, 0): 0.05}, 6.0, 555.0, "test")
    rx = parse_rx("-1.75 -0.50 x 20 add +1.00")
    back = rx.taken_off(rx.worn_by(eye))
    for term, value in eye.coefficients_um.items():
        assert back.coefficients_um[term] == pytest.approx(value, abs=1e-12)
    assert rx.worn_by(eye).coefficients_um[(3, 1)] == 0.1  # only second order changes


WIDTH = 640
PITCH = pixel_pitch_rad(46.0, WIDTH)


def _kernel(eye: str, rx: str | None, diopters: float, **kwargs) -> np.ndarray:
    view = eye_view(
        eye,
        fov_deg=46.0,
        focus_distance_m=math.inf,
        pupil_mm=5.0,
        wavelengths_nm="555",
        no_lca=True,
        no_sce=True,
        rx=rx,
        **kwargs,
    )
    (kernel,) = eye_bank(view.eye, np.array([diopters]), PITCH, view.wavelengths_nm, method="ray").kernels
    return kernel


def test_plus_two_on_an_unaccommodated_eye_makes_half_a_metre_sharp_and_infinity_blurred_by_pupil_times_two():
    near = _kernel("aberration_free", "+2.00 DS", 2.0)  # a point at 0.5 m
    assert rms_diameter(near, PITCH) / PITCH < 1.5
    far = rms_diameter(_kernel("aberration_free", "+2.00 DS", 0.0), PITCH)
    assert far == pytest.approx(5e-3 * 2.0, rel=0.04)
    assert far == pytest.approx(5e-3 * 2.0 / (1 - 0.024), rel=0.02)  # the vertex formula's 2.05 D
    contact = rms_diameter(_kernel("aberration_free", "+2.00 DS", 0.0, vertex_mm=0.0), PITCH)
    assert contact == pytest.approx(5e-3 * 2.0, rel=0.02)


def test_a_myope_wearing_its_own_correction_sees_a_distant_point_with_only_its_higher_order_blur():
    from rays_vfx.io.wavefront_files import load_wavefront

    wavefront, _ = load_wavefront("myope_3d")
    sphere, cylinder, axis = sphero_cylinder(wavefront.power_vector())
    ocular = f"{sphere:+.4f} {cylinder:+.4f} x {axis:.4f}"
    naked = rms_diameter(_kernel("myope_3d", None, 0.0), PITCH)
    assert naked == pytest.approx(5e-3 * 3.0, rel=0.05)  # −3 D: a distant point blurred by pupil × 3 D
    corrected = _kernel("myope_3d", ocular, 0.0, vertex_mm=0.0)
    higher_order = Wavefront(
        {t: c for t, c in wavefront.coefficients_um.items() if t[0] != 2},
        wavefront.pupil_diameter_mm,
        wavefront.wavelength_nm,
    )
    view = eye_view(
        "aberration_free",
        fov_deg=46.0,
        focus_distance_m=math.inf,
        pupil_mm=5.0,
        wavelengths_nm="555",
        no_lca=True,
        no_sce=True,
    )
    import dataclasses

    alone = dataclasses.replace(view.eye, wavefront=higher_order)
    (expected,) = eye_bank(alone, np.array([0.0]), PITCH, (555.0,), method="ray").kernels
    assert rms_diameter(corrected, PITCH) == pytest.approx(rms_diameter(expected, PITCH), abs=0.3 * PITCH)
    assert rms_diameter(corrected, PITCH) < naked / 5
    ocular_m = wavefront.power_vector().M
    spectacle = ocular_m / (1 + 0.012 * ocular_m)  # the lens at 12 mm whose power at the cornea is the refraction
    worn = _kernel("myope_3d", f"{spectacle:+.4f} DS", 0.0)
    assert rms_diameter(worn, PITCH) == pytest.approx(rms_diameter(expected, PITCH), abs=0.3 * PITCH)
