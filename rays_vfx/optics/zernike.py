"""Zernike polynomials on the unit disc, ophthalmic convention (ANSI Z80.28 / ISO 24157).

Kept as (n, m) inside; the single indices are converted only at the edges:

* OSA/ANSI: j = (n(n + 2) + m)/2, j = 0 piston; inverse n = ⌈(−3 + √(9 + 8j))/2⌉, m = 2j − n(n + 2).
* Noll (1976), 1-based, as astronomy packages use.

Normalisation is unit RMS over the disc: Z = N·R_n^|m|(ρ)·{cos mθ (m ≥ 0), sin |m|θ (m < 0)},
N = √(2(n + 1)/(1 + δ_m0)). Sources: ANSI Z80.28-2017 Annex; Thibos et al. 2002, JOSA A 19:2329 (VSIA standard);
Noll 1976, JOSA 66:207. Gradients are analytic (no finite differences).
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np

from rays_vfx.errors import InputError


def nm_from_ansi(j: int) -> tuple[int, int]:
    """(n, m) of OSA/ANSI index j ≥ 0."""
    if j < 0:
        raise InputError(f"Zernike: OSA/ANSI index must be >= 0, got {j}")
    n = math.ceil((-3 + math.sqrt(9 + 8 * j)) / 2)
    return n, 2 * j - n * (n + 2)


def ansi_from_nm(n: int, m: int) -> int:
    """OSA/ANSI index of (n, m); |m| ≤ n and n − m even."""
    _check_nm(n, m)
    return (n * (n + 2) + m) // 2


def nm_from_noll(j: int) -> tuple[int, int]:
    """(n, m) of Noll index j ≥ 1 (Noll 1976: within an order |m| grows; even j ↔ cosine (m > 0), odd ↔ sine)."""
    if j < 1:
        raise InputError(f"Zernike: Noll index must be >= 1, got {j}")
    n = math.floor((-1 + math.sqrt(8 * (j - 1) + 1)) / 2)
    position = j - n * (n + 1) // 2  # 1-based position within order n
    parity = n % 2
    m_abs = 2 * ((position + parity) // 2) - parity
    return n, (0 if m_abs == 0 else (m_abs if j % 2 == 0 else -m_abs))


def noll_from_nm(n: int, m: int) -> int:
    """Noll index of (n, m)."""
    _check_nm(n, m)
    first = n * (n + 1) // 2 + 1
    for j in range(first, first + n + 1):
        if nm_from_noll(j) == (n, m):
            return j
    raise AssertionError("unreachable")  # every valid (n, m) appears in its order


def _check_nm(n: int, m: int) -> None:
    if n < 0 or abs(m) > n or (n - m) % 2:
        raise InputError(f"Zernike: invalid (n, m) = ({n}, {m})")


def normalisation(n: int, m: int) -> float:
    """Unit-RMS factor √(2(n + 1)/(1 + δ_m0))."""
    return math.sqrt(2 * (n + 1) / (1 + (m == 0)))


@cache
def radial_coefficients(n: int, m_abs: int) -> tuple[tuple[int, float], ...]:
    """R_n^m(ρ) = Σ (power, coefficient): the explicit sum over s of (−1)^s (n−s)! / (s! ((n+m)/2−s)! ((n−m)/2−s)!)."""
    terms = []
    for s in range((n - m_abs) // 2 + 1):
        c = (-1) ** s * math.factorial(n - s)
        c /= math.factorial(s) * math.factorial((n + m_abs) // 2 - s) * math.factorial((n - m_abs) // 2 - s)
        terms.append((n - 2 * s, float(c)))
    return tuple(terms)


def _radial(n: int, m_abs: int, rho: np.ndarray, derivative: bool = False) -> np.ndarray:
    out = np.zeros_like(rho)
    for power, c in radial_coefficients(n, m_abs):
        if derivative:
            if power > 0:
                out += c * power * rho ** (power - 1)
        else:
            out += c * rho**power
    return out


def _radial_over_rho(n: int, m_abs: int, rho: np.ndarray) -> np.ndarray:
    """R_n^m(ρ)/ρ without dividing by zero (m ≥ 1, so every power is ≥ 1)."""
    out = np.zeros_like(rho)
    for power, c in radial_coefficients(n, m_abs):
        out += c * rho ** (power - 1)
    return out


def zernike(n: int, m: int, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Unit-RMS Zernike (n, m) at normalised pupil coordinates x, y (ρ ≤ 1 inside the pupil)."""
    _check_nm(n, m)
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    rho, theta = np.hypot(x, y), np.arctan2(y, x)
    angular = np.cos(m * theta) if m >= 0 else np.sin(-m * theta)
    return normalisation(n, m) * _radial(n, abs(m), rho) * angular


def zernike_gradient(n: int, m: int, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(∂Z/∂x, ∂Z/∂y) of the unit-RMS Zernike (n, m), per unit of normalised pupil coordinate."""
    return weighted_gradient({(n, m): 1.0}, x, y)


def weighted_gradient(
    coefficients: dict[tuple[int, int], float], x: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Σ c·∇Z_n^m at normalised pupil coordinates, sharing the polar coordinates and harmonics between terms.

    ∂/∂x = cosθ ∂/∂ρ − (sinθ/ρ) ∂/∂θ and ∂/∂y = sinθ ∂/∂ρ + (cosθ/ρ) ∂/∂θ, with R/ρ evaluated as a polynomial
    (every power ≥ 1 when m ≠ 0), so the centre needs no special case.
    """
    for n, m in coefficients:
        _check_nm(n, m)
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    rho, theta = np.hypot(x, y), np.arctan2(y, x)
    cos_t, sin_t = np.cos(theta), np.sin(theta)
    harmonics = {k: (np.cos(k * theta), np.sin(k * theta)) for k in {abs(m) for _, m in coefficients}}
    gx, gy = np.zeros_like(rho), np.zeros_like(rho)
    for (n, m), c in coefficients.items():
        k = abs(m)
        weight = c * normalisation(n, m)
        d_radial = _radial(n, k, rho, derivative=True)
        if m == 0:
            gx += weight * d_radial * cos_t
            gy += weight * d_radial * sin_t
            continue
        cos_k, sin_k = harmonics[k]
        angular, d_angular = (cos_k, -k * sin_k) if m > 0 else (sin_k, k * cos_k)
        radial_term = d_radial * angular
        tangential = _radial_over_rho(n, k, rho) * d_angular
        gx += weight * (radial_term * cos_t - tangential * sin_t)
        gy += weight * (radial_term * sin_t + tangential * cos_t)
    return gx, gy


def radial_monomial_matrix(m_abs: int, max_order: int) -> tuple[list[int], np.ndarray]:
    """For azimuthal order |m|: the radial orders n = |m|, |m|+2, … ≤ max_order, and the matrix C with
    N_n·R_n^|m|(ρ) = Σ_k C[n, k] ρ^k over the same powers k. Used to rescale pupils exactly."""
    orders = list(range(m_abs, max_order + 1, 2))
    matrix = np.zeros((len(orders), len(orders)))
    for row, n in enumerate(orders):
        for power, c in radial_coefficients(n, m_abs):
            matrix[row, orders.index(power)] = normalisation(n, m_abs) * c
    return orders, matrix
