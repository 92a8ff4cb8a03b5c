"""A measured wavefront: Zernike coefficients (µm) over a stated pupil, with rescaling, refraction and fitting.

Sign convention (OSA/ANSI, Thibos et al. 2002): W is the wavefront error, positive c(2,0) is a myopic eye
(power vector M < 0). Power vectors (Thibos, Hong, Bradley & Applegate 2004, J. Vision 4:329):
M = −4√3·c(2,0)/r², J0 = −2√6·c(2,2)/r², J45 = −2√6·c(2,−2)/r², r = pupil radius in mm, c in µm, result in D.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from rays_vfx.errors import InputError
from rays_vfx.optics.zernike import radial_monomial_matrix, weighted_gradient, zernike, zernike_gradient

#: Highest Zernike radial order accepted, and the number of terms up to it.
MAX_ZERNIKE_ORDER = 20
MAX_TERMS = (MAX_ZERNIKE_ORDER + 1) * (MAX_ZERNIKE_ORDER + 2) // 2
#: Largest coefficient accepted, µm (a keratoconic eye's coma is a few µm; 1 mm of wavefront is no eye or lens).
MAX_COEFFICIENT_UM = 1000.0


@dataclass(frozen=True)
class PowerVector:
    """Sphero-cylindrical refraction as a power vector, diopters."""

    M: float
    J0: float
    J45: float


@dataclass(frozen=True)
class Wavefront:
    """Zernike coefficients in µm keyed by (n, m), over a pupil of ``pupil_diameter_mm``, at ``wavelength_nm``
    (None if the measurement does not say)."""

    coefficients_um: Mapping[tuple[int, int], float]
    pupil_diameter_mm: float
    wavelength_nm: float | None = None
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.pupil_diameter_mm) and self.pupil_diameter_mm > 0):
            raise InputError(
                f"wavefront {self.source}: pupil_diameter_mm must be positive, got {self.pupil_diameter_mm}"
            )
        if len(self.coefficients_um) > MAX_TERMS:
            raise InputError(
                f"wavefront {self.source}: {len(self.coefficients_um)} Zernike terms, more than the {MAX_TERMS} of "
                f"orders up to {MAX_ZERNIKE_ORDER}"
            )
        for (n, m), value in self.coefficients_um.items():
            if n > MAX_ZERNIKE_ORDER:
                raise InputError(
                    f"wavefront {self.source}: Zernike order {n} is over {MAX_ZERNIKE_ORDER} (no aberrometer "
                    "resolves it; ANSI Z80.28 tabulates up to 10)"
                )
            if n < 0 or abs(m) > n or (n - m) % 2:
                raise InputError(f"wavefront {self.source}: invalid Zernike (n, m) = ({n}, {m})")
            if not (np.isfinite(value) and abs(value) <= MAX_COEFFICIENT_UM):
                raise InputError(
                    f"wavefront {self.source}: coefficient ({n}, {m}) is {value} µm, beyond ±{MAX_COEFFICIENT_UM:g}"
                )

    def __hash__(self) -> int:  # the coefficients are a mapping: hash its items (banks are cached by optics)
        return hash((tuple(sorted(self.coefficients_um.items())), self.pupil_diameter_mm, self.wavelength_nm))

    @property
    def pupil_radius_mm(self) -> float:
        return 0.5 * self.pupil_diameter_mm

    @property
    def max_order(self) -> int:
        return max((n for n, _ in self.coefficients_um), default=0)

    def opd_um(self, x_mm: np.ndarray, y_mm: np.ndarray) -> np.ndarray:
        """Wavefront error in µm at pupil positions in mm (defined inside the measured pupil)."""
        r = self.pupil_radius_mm
        out = np.zeros(np.broadcast(x_mm, y_mm).shape)
        for (n, m), c in self.coefficients_um.items():
            out += c * zernike(n, m, np.asarray(x_mm) / r, np.asarray(y_mm) / r)
        return out

    def slope(self, x_mm: np.ndarray, y_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(∂W/∂x, ∂W/∂y) in µm per mm (= milliradians) at pupil positions in mm."""
        r = np.asarray(self.pupil_radius_mm, dtype=np.asarray(x_mm).dtype)  # keeps float32 samples float32
        gx, gy = weighted_gradient(dict(self.coefficients_um), np.asarray(x_mm) / r, np.asarray(y_mm) / r)
        return gx / r, gy / r

    def rms_um(self, *, exclude_piston_tilt: bool = True) -> float:
        """RMS wavefront error: the root sum of squares of unit-RMS coefficients."""
        skip = 1 if exclude_piston_tilt else -1
        return math.sqrt(sum(c * c for (n, _), c in self.coefficients_um.items() if n > skip))

    def power_vector(self) -> PowerVector:
        """Refraction (M, J0, J45) in diopters from the second-order terms (Thibos et al. 2004)."""
        r2 = self.pupil_radius_mm**2
        c = self.coefficients_um
        return PowerVector(
            M=-4 * math.sqrt(3) * c.get((2, 0), 0.0) / r2,
            J0=-2 * math.sqrt(6) * c.get((2, 2), 0.0) / r2,
            J45=-2 * math.sqrt(6) * c.get((2, -2), 0.0) / r2,
        )

    def rescaled(self, pupil_diameter_mm: float) -> Wavefront:
        """The same wavefront described over a smaller concentric pupil (exact for a finite expansion).

        Each azimuthal order's radial polynomials are written in powers ρ^k, scaled by ε^k with ε = r_new/r_old,
        and converted back (the method of Lundström & Unsbo 2007, JOSA A 24:569; for 4th order it reduces to
        Schwiegerling 2002, JOSA A 19:1937). Enlarging is refused: it would extrapolate outside the measurement.
        """
        if pupil_diameter_mm > self.pupil_diameter_mm * (1 + 1e-9):
            raise InputError(
                f"wavefront {self.source}: cannot enlarge the pupil from {self.pupil_diameter_mm} mm to "
                f"{pupil_diameter_mm} mm (the measurement says nothing outside it)"
            )
        epsilon = pupil_diameter_mm / self.pupil_diameter_mm
        order = self.max_order
        new: dict[tuple[int, int], float] = {}
        for m in sorted({m for _, m in self.coefficients_um}):
            orders, matrix = radial_monomial_matrix(abs(m), order)
            c = np.array([self.coefficients_um.get((n, m), 0.0) for n in orders])
            monomial = matrix.T @ c
            monomial *= epsilon ** np.array(orders, dtype=float)
            for n, value in zip(orders, np.linalg.solve(matrix.T, monomial), strict=True):
                new[(n, m)] = float(value)
        return Wavefront(new, pupil_diameter_mm, self.wavelength_nm, self.source)

    def with_defocus_diopters(self, diopters: float) -> Wavefront:
        """Add ``diopters`` of defocus (positive = more myopic) as c(2,0) = ΔD·r²/(4√3)."""
        coefficients = dict(self.coefficients_um)
        coefficients[(2, 0)] = coefficients.get((2, 0), 0.0) + diopters * self.pupil_radius_mm**2 / (4 * math.sqrt(3))
        return Wavefront(coefficients, self.pupil_diameter_mm, self.wavelength_nm, self.source)


def fit_slopes(
    x_mm: np.ndarray,
    y_mm: np.ndarray,
    slope_x: np.ndarray,
    slope_y: np.ndarray,
    *,
    pupil_diameter_mm: float,
    max_order: int,
    source: str = "",
) -> tuple[Wavefront, float]:
    """Least-squares Zernike fit (orders 1..max_order, no piston) to wavefront slopes in µm/mm (mrad) sampled at
    lenslet centres (mm): the paper's "fitting the wavefront surface from sparse Shack-Hartmann output".

    Returns the wavefront and the RMS slope residual (mrad).
    """
    terms = [(n, m) for n in range(1, max_order + 1) for m in range(-n, n + 1, 2)]
    if 2 * len(x_mm) < len(terms):
        raise InputError(
            f"Shack-Hartmann {source}: {len(x_mm)} lenslets give {2 * len(x_mm)} slopes, fewer than the "
            f"{len(terms)} Zernike terms of order {max_order}"
        )
    r = pupil_diameter_mm / 2
    xn, yn = np.asarray(x_mm) / r, np.asarray(y_mm) / r
    if np.any(np.hypot(xn, yn) > 1 + 1e-9):
        raise InputError(f"Shack-Hartmann {source}: lenslets lie outside the {pupil_diameter_mm} mm pupil")
    columns = [np.concatenate(zernike_gradient(n, m, xn, yn)) / r for n, m in terms]
    design = np.stack(columns, axis=1)
    rank = int(np.linalg.matrix_rank(design))
    if rank < len(terms):
        raise InputError(
            f"Shack-Hartmann {source}: the lenslets do not span the pupil (they determine {rank} of the "
            f"{len(terms)} Zernike terms of order {max_order}): lower max_order or check the lenslet positions"
        )
    target = np.concatenate([slope_x, slope_y])
    solution, *_ = np.linalg.lstsq(design, target, rcond=None)
    residual = float(np.sqrt(np.mean((design @ solution - target) ** 2)))
    coefficients = {term: float(c) for term, c in zip(terms, solution, strict=True)}
    return Wavefront(coefficients, pupil_diameter_mm, source=source), residual
