import numpy as np
import pytest

from rays_vfx.errors import InputError
from rays_vfx.optics.zernike import (
    ansi_from_nm,
    nm_from_ansi,
    nm_from_noll,
    noll_from_nm,
    weighted_gradient,
    zernike,
    zernike_gradient,
)

TERMS = [(n, m) for n in range(7) for m in range(-n, n + 1, 2)]


def disc_grid(samples: int = 801):
    c = (np.arange(samples) + 0.5) / samples * 2 - 1
    x, y = np.meshgrid(c, c)
    inside = x**2 + y**2 <= 1
    return x[inside], y[inside]


def test_index_conversions_match_the_standard_tables():
    # ANSI Z80.28 Table 1 and Noll 1976 Table 1
    assert [nm_from_ansi(j) for j in range(10)] == [
        (0, 0),
        (1, -1),
        (1, 1),
        (2, -2),
        (2, 0),
        (2, 2),
        (3, -3),
        (3, -1),
        (3, 1),
        (3, 3),
    ]
    assert [nm_from_noll(j) for j in range(1, 12)] == [
        (0, 0),
        (1, 1),
        (1, -1),
        (2, 0),
        (2, -2),
        (2, 2),
        (3, -1),
        (3, 1),
        (3, -3),
        (3, 3),
        (4, 0),
    ]
    for j in range(200):
        assert ansi_from_nm(*nm_from_ansi(j)) == j
        assert noll_from_nm(*nm_from_noll(j + 1)) == j + 1
    with pytest.raises(InputError):
        ansi_from_nm(2, 1)


def test_unit_rms_and_orthogonal_over_the_disc():
    x, y = disc_grid()
    values = np.stack([zernike(n, m, x, y) for n, m in TERMS])
    gram = values @ values.T / x.size
    assert np.allclose(np.diag(gram)[1:], 1.0, atol=5e-3)
    assert np.abs(gram - np.diag(np.diag(gram))).max() < 5e-3


def test_closed_forms_of_low_orders():
    x, y = np.array([0.3, -0.5, 0.0]), np.array([0.4, 0.2, -0.9])
    rho2 = x**2 + y**2
    assert np.allclose(zernike(2, 0, x, y), np.sqrt(3) * (2 * rho2 - 1))
    assert np.allclose(zernike(2, 2, x, y), np.sqrt(6) * (x**2 - y**2))
    assert np.allclose(zernike(2, -2, x, y), np.sqrt(6) * 2 * x * y)
    assert np.allclose(zernike(3, 1, x, y), np.sqrt(8) * (3 * rho2 - 2) * x)
    assert np.allclose(zernike(4, 0, x, y), np.sqrt(5) * (6 * rho2**2 - 6 * rho2 + 1))


@pytest.mark.parametrize(("n", "m"), TERMS[1:])
def test_analytic_gradient_matches_finite_differences(n, m):
    rng = np.random.default_rng(n * 10 + m)
    x, y = rng.uniform(-0.65, 0.65, (2, 50))
    h = 1e-6
    gx, gy = zernike_gradient(n, m, x, y)
    assert np.allclose(gx, (zernike(n, m, x + h, y) - zernike(n, m, x - h, y)) / (2 * h), atol=1e-6)
    assert np.allclose(gy, (zernike(n, m, x, y + h) - zernike(n, m, x, y - h)) / (2 * h), atol=1e-6)
    centre = zernike_gradient(n, m, np.zeros(1), np.zeros(1))
    assert np.all(np.isfinite(centre))


def test_weighted_gradient_is_the_sum_of_gradients():
    x, y = disc_grid(41)
    coefficients = {(2, 0): 0.3, (3, -1): -0.2, (4, 4): 0.1}
    gx, gy = weighted_gradient(coefficients, x, y)
    parts = [zernike_gradient(n, m, x, y) for n, m in coefficients]
    assert np.allclose(gx, sum(c * p[0] for c, p in zip(coefficients.values(), parts, strict=True)))
    assert np.allclose(gy, sum(c * p[1] for c, p in zip(coefficients.values(), parts, strict=True)))
