"""The eye as an optical system: a measured wavefront, a pupil, accommodation, chromatic aberration and the
Stiles–Crawford effect, and the viewing geometry that maps angles to image pixels.

Conventions:

* Longitudinal chromatic aberration, Thibos et al. 1992 ("the chromatic eye", Appl. Opt. 31:3594):
  Rx(λ) = p − q/(λ − c) diopters, λ in µm, p = 1.68524, q = 0.63346, c = 0.21410. Rx < 0 is myopic, so the eye
  is more myopic for blue: blue focuses in front of red.
* Stiles–Crawford apodisation (Berendschot et al. 2001, ρ = 0.041 mm⁻² at 550 nm): the retina's efficiency is
  η(r) = 10^(−ρ r²) for light entering the pupil at r mm from the peak. rays_vfx applies η to *intensity*: the
  ray method weights each ray by η, the wave method multiplies the pupil amplitude by √η = 10^(−ρ r²/2).
* Defocus of an object plane: an eye focused (accommodated) at D_a diopters sees a point at inverse depth D with
  its rays leaving the pupil at angles θ(x) = x·(D − D_a + ΔRx(λ)) − ∇W(x) (x in mm, θ in mrad; positive
  c(2,0) is myopic, pulling the sharp plane nearer). Equivalently the effective wavefront is
  W_eff = ½·(D − D_a + ΔRx(λ))·|x|² − W, and θ = ∇W_eff.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rays_vfx import params
from rays_vfx.errors import InputError
from rays_vfx.optics.prescription import Prescription, sphero_cylinder
from rays_vfx.optics.wavefront import Wavefront

#: Thibos et al. 1992 chromatic-eye constants (λ in µm, result in diopters).
LCA_P, LCA_Q, LCA_C = 1.68524, 0.63346, 0.21410

#: Stiles–Crawford ρ (mm⁻²) at 400, 410, …, 700 nm (Berendschot et al. 2001 as tabulated in ISETCam sceCreate.m).
SCE_RHO_PER_MM2 = (
    0.0565,
    0.0585,
    0.0605,
    0.06,
    0.05875,
    0.05775,
    0.0565,
    0.0545,
    0.0525,
    0.051,
    0.04925,
    0.04675,
    0.044,
    0.041,
    0.04,
    0.041,
    0.041,
    0.0415,
    0.0425,
    0.04275,
    0.04325,
    0.045,
    0.047,
    0.048,
    0.0485,
    0.049,
    0.04975,
    0.05,
    0.04975,
    0.04925,
    0.049,
)
SCE_WAVELENGTHS_NM = tuple(range(400, 701, 10))


def chromatic_refraction_diopters(wavelength_nm: float | np.ndarray) -> np.ndarray:
    """Rx(λ) of the chromatic eye, diopters (zero at 590 nm; −1.72 D at 400 nm)."""
    lam_um = np.asarray(wavelength_nm, dtype=np.float64) * 1e-3
    return LCA_P - LCA_Q / (lam_um - LCA_C)


def sce_rho_per_mm2(wavelength_nm: float) -> float:
    """Stiles–Crawford ρ at ``wavelength_nm`` (linear interpolation of the table, clamped to 400–700 nm)."""
    return float(np.interp(wavelength_nm, SCE_WAVELENGTHS_NM, SCE_RHO_PER_MM2))


@dataclass(frozen=True)
class Eye:
    """A viewer: measured ``wavefront`` seen through a ``pupil_diameter_mm`` pupil (≤ the measured one),
    accommodated to ``focus_distance_m``. ``reference_wavelength_nm`` is where the wavefront's refraction
    holds (the LCA is zero there); ``stiles_crawford`` turns the apodisation on, with a constant ρ if
    ``stiles_crawford_rho_per_mm2`` is given, else Berendschot's ρ(λ)."""

    wavefront: Wavefront
    pupil_diameter_mm: float
    focus_distance_m: float
    reference_wavelength_nm: float = 555.0
    chromatic_aberration: bool = True
    stiles_crawford: bool = True
    stiles_crawford_rho_per_mm2: float | None = None

    def __post_init__(self) -> None:
        params.check("pupil_mm", self.pupil_diameter_mm, "eye: pupil_diameter_mm")
        params.check("focus_distance_m", self.focus_distance_m, "eye: focus_distance_m")
        params.check("measurement_wavelength_nm", self.reference_wavelength_nm, "eye: reference_wavelength_nm")
        if self.stiles_crawford_rho_per_mm2 is not None:
            params.check("stiles_crawford_rho", self.stiles_crawford_rho_per_mm2, "eye: stiles_crawford_rho_per_mm2")

    @property
    def accommodation_diopters(self) -> float:
        return 0.0 if math.isinf(self.focus_distance_m) else 1.0 / self.focus_distance_m

    @cached_property
    def simulated_wavefront(self) -> Wavefront:
        """The measured wavefront rescaled to the simulation pupil (refuses to enlarge), without piston and tilt:
        they move the image, not its blur, and an aberrometer's tilt is fixation, not optics."""
        scaled = self.wavefront.rescaled(self.pupil_diameter_mm)
        shape = {nm: c for nm, c in scaled.coefficients_um.items() if nm[0] >= 2}
        return Wavefront(shape, scaled.pupil_diameter_mm, scaled.wavelength_nm, scaled.source)

    def chromatic_shift_diopters(self, wavelength_nm: float) -> float:
        """ΔRx(λ) = Rx(λ) − Rx(λ_ref), zero when chromatic aberration is off."""
        if not self.chromatic_aberration:
            return 0.0
        return float(
            chromatic_refraction_diopters(wavelength_nm) - chromatic_refraction_diopters(self.reference_wavelength_nm)
        )

    def defocus_diopters(self, plane_diopters: float, wavelength_nm: float) -> float:
        """D − D_a + ΔRx(λ): the defocus term of the effective wavefront for an object at ``plane_diopters``."""
        return plane_diopters - self.accommodation_diopters + self.chromatic_shift_diopters(wavelength_nm)

    def intensity_apodisation(self, x_mm: np.ndarray, y_mm: np.ndarray, wavelength_nm: float) -> np.ndarray:
        """Stiles–Crawford η = 10^(−ρ r²) (1 when off)."""
        if not self.stiles_crawford:
            return np.ones(np.broadcast(x_mm, y_mm).shape)
        rho = self.stiles_crawford_rho_per_mm2 or sce_rho_per_mm2(wavelength_nm)
        return 10.0 ** (-rho * (np.asarray(x_mm) ** 2 + np.asarray(y_mm) ** 2))


def pixel_pitch_rad(fov_deg: float, width_px: int) -> float:
    """Angle one pixel subtends at the centre of a perspective image: 2·tan(fov/2)/W (not fov/W)."""
    if not 0 < fov_deg < 180 or width_px < 1:
        raise InputError(
            f"view: field of view must be in (0, 180) degrees and width >= 1 px, got {fov_deg}, {width_px}"
        )
    return 2.0 * math.tan(math.radians(fov_deg) / 2.0) / width_px


@dataclass(frozen=True)
class EyeView:
    """Seeing a frame with an eye: the eye, the frame's horizontal field of view, the DPSF method, wavelengths,
    and the plane spacing (¼ D, about the eye's blur threshold, as in the RAYS paper)."""

    eye: Eye
    fov_deg: float
    method: str = params.default("method")
    wavelengths_nm: tuple[float, ...] = (450.0, 550.0, 610.0)
    plane_step_diopters: float = 0.25
    description: str = ""
    #: The lens worn in front of the eye (already in ``eye``'s wavefront: :func:`wearing`), None: none.
    prescription: Prescription | None = None

    def __post_init__(self) -> None:
        params.check("fov_deg", self.fov_deg, "view: fov_deg")
        params.check("method", self.method, "view: method")
        params.check("plane_step_d", self.plane_step_diopters, "view: plane_step_diopters")
        params.wavelengths(self.wavelengths_nm, "view: wavelengths_nm")

    @property
    def pinhole_camera_mm(self) -> tuple[float, float]:
        """(focal length, film width) in mm of the pinhole camera with this field of view (36 mm film)."""
        return 18.0 / math.tan(math.radians(self.fov_deg) / 2), 36.0


def wearing(view: EyeView, prescription: Prescription | None) -> EyeView:
    """``view`` with ``prescription`` worn in front of the eye instead of the lens it wore (None: none)."""
    wavefront = view.eye.wavefront
    if view.prescription is not None:
        wavefront = view.prescription.taken_off(wavefront)
    if prescription is not None:
        wavefront = prescription.worn_by(wavefront)
    eye = dataclasses.replace(view.eye, wavefront=wavefront)
    return dataclasses.replace(view, eye=eye, prescription=prescription)


def refraction_text(wavefront: Wavefront) -> str:
    """The refraction of a wavefront's second-order terms as a minus-cylinder prescription and power vector."""
    vector = wavefront.power_vector()
    sphere, cylinder, axis = sphero_cylinder(vector)
    written = f"{sphere:+.2f} DS" if abs(cylinder) < 0.005 else f"{sphere:+.2f} {cylinder:+.2f} x {axis:.0f}"
    return f"{written} (M {vector.M:+.2f} D, J0 {vector.J0:+.2f} D, J45 {vector.J45:+.2f} D)"
