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
    """Σ c·∇Z_n^m at normalised pupil coordinates.

    ∂/∂x = cosθ ∂/∂ρ − (sinθ/ρ) ∂/∂θ and ∂/∂y = sinθ ∂/∂ρ + (cosθ/ρ) ∂/∂θ. Terms of one m share their angular
    factor, so their radial parts are summed first into two polynomials (dR/dρ and R/ρ, the latter free of 1/ρ
    since every power is ≥ 1 when m ≠ 0), each evaluated once by Horner's rule.
    """
    for n, m in coefficients:
        _check_nm(n, m)
    dtype = np.float32 if np.asarray(x).dtype == np.float32 else np.float64  # float32 in, float32 out
    x, y = np.asarray(x, dtype=dtype), np.asarray(y, dtype=dtype)
    rho = np.hypot(x, y)
    safe = np.where(rho > 0, rho, dtype(1.0))
    cos_t, sin_t = np.where(rho > 0, x / safe, dtype(1.0)), y / safe
    harmonics = _harmonics(cos_t, sin_t, max((abs(m) for _, m in coefficients), default=0))
    gx, gy = np.zeros_like(rho), np.zeros_like(rho)
    for m in sorted({m for _, m in coefficients}):
        k = abs(m)
        derivative: dict[int, float] = {}  # power -> coefficient of d/dρ Σ c·N·R
        over_rho: dict[int, float] = {}  # power -> coefficient of Σ c·N·R/ρ
        for (n, m_term), c in coefficients.items():
            if m_term != m:
                continue
            weight = c * normalisation(n, m)
            for power, a in radial_coefficients(n, k):
                if power > 0:
                    derivative[power - 1] = derivative.get(power - 1, 0.0) + weight * a * power
                    over_rho[power - 1] = over_rho.get(power - 1, 0.0) + weight * a
        d_radial = _horner(derivative, rho)
        if m == 0:
            gx += d_radial * cos_t
            gy += d_radial * sin_t
            continue
        cos_k, sin_k = harmonics[k]
        angular, d_angular = (cos_k, -k * sin_k) if m > 0 else (sin_k, k * cos_k)
        radial_term = d_radial * angular
        tangential = _horner(over_rho, rho) * d_angular
        gx += radial_term * cos_t - tangential * sin_t
        gy += radial_term * sin_t + tangential * cos_t
    return gx, gy


def _harmonics(cos_t: np.ndarray, sin_t: np.ndarray, k_max: int) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """cos kθ and sin kθ for k = 0..k_max by the angle-addition recurrence (no trigonometric calls)."""
    out = {0: (np.ones_like(cos_t), np.zeros_like(cos_t))}
    for k in range(1, k_max + 1):
        c, s = out[k - 1]
        out[k] = (c * cos_t - s * sin_t, s * cos_t + c * sin_t)
    return out


def _horner(polynomial: dict[int, float], rho: np.ndarray) -> np.ndarray:
    """Σ a_p ρ^p by Horner's rule."""
    if not polynomial:
        return np.zeros_like(rho)
    out = np.full_like(rho, polynomial.get(max(polynomial), 0.0))
    for power in range(max(polynomial) - 1, -1, -1):
        out *= rho
        out += rho.dtype.type(polynomial.get(power, 0.0))
    return out


def radial_monomial_matrix(m_abs: int, max_order: int) -> tuple[list[int], np.ndarray]:
    """For azimuthal order |m|: the radial orders n = |m|, |m|+2, … ≤ max_order, and the matrix C with
    N_n·R_n^|m|(ρ) = Σ_k C[n, k] ρ^k over the same powers k. Used to rescale pupils exactly."""
    orders = list(range(m_abs, max_order + 1, 2))
    matrix = np.zeros((len(orders), len(orders)))
    for row, n in enumerate(orders):
        for power, c in radial_coefficients(n, m_abs):
            matrix[row, orders.index(power)] = normalisation(n, m_abs) * c
    return orders, matrix
