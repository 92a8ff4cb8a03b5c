"""Wave-optics DPSFs: the PSF is |FFT(pupil function)|² (Fraunhofer; Goodman, *Introduction to Fourier Optics*
§6.2), P = A·exp(i·2π·W_eff/λ) with W_eff = ½·(D − D_a + ΔRx(λ))·|x|² − W(x) (see :mod:`rays_vfx.optics.eye`) and
A = √(Stiles–Crawford η) inside the pupil.

Sampling. A pupil plane of side L gives PSF samples λ/L radians apart. L is chosen per wavelength so that
``oversampling`` samples (odd) fall in each image pixel — every wavelength lands on the same angular grid, as in
ISETBio — and so that Q = L/pupil ≥ 4 (twice Nyquist for the intensity, so pixels integrate their area). The
grid must also span the PSF: N ≥ oversampling × (2h + 1) for a kernel of half-size h pixels, which is the same
condition as the wavefront phase changing by less than π between pupil samples; and at least 128 samples cross
the pupil. Each pixel is the sum of its oversampling² samples (box filter: the pixel's area), and each channel
is normalised to unit energy.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from rays_vfx.compute.fft import FFT_WORKERS, next_smooth_size
from rays_vfx.dpsf.bank import check_kernel_diameter
from rays_vfx.dpsf.ray import pupil_samples
from rays_vfx.dpsf.spectral import channel_weights, combine_channels
from rays_vfx.errors import InputError
from rays_vfx.io.limits import memory_budget_mb
from rays_vfx.optics.eye import Eye

#: Airy radii of margin around the geometric extent of a kernel.
DIFFRACTION_MARGIN_AIRY = 4.0
#: Pupil-plane padding Q = L/pupil: 2 is Nyquist for the intensity; 4 also samples each pixel finely enough to
#: integrate its area (1 % L1 against a 9×9-per-pixel reference at one pixel per λ/D).
Q_MIN = 4.0
#: Fewest samples across the pupil diameter (the aperture's edge and the phase must be resolved).
MIN_PUPIL_SAMPLES = 128


def oversampling_for(pupil_diameter_mm: float, pitch_rad: float, wavelength_nm: float) -> int:
    """Smallest odd number of PSF samples per pixel with Q = L/pupil ≥ Q_MIN."""
    needed = Q_MIN * pupil_diameter_mm * 1e-3 * pitch_rad / (wavelength_nm * 1e-9)
    k = max(1, math.ceil(needed - 1e-9))
    return k if k % 2 else k + 1


def kernel_half_px(eye: Eye, plane: float, pitch_rad: float, wavelengths_nm: Sequence[float], slopes) -> int:
    """Half-size in pixels covering the geometric ray extent plus a diffraction margin."""
    x, y, gx, gy = slopes
    extent = max(
        float(np.max(np.hypot(x * eye.defocus_diopters(plane, lam) - gx, y * eye.defocus_diopters(plane, lam) - gy)))
        for lam in wavelengths_nm
    )  # mrad
    airy = 1.22 * max(wavelengths_nm) * 1e-9 / (eye.pupil_diameter_mm * 1e-3)
    return int(math.ceil((extent * 1e-3 + DIFFRACTION_MARGIN_AIRY * airy) / pitch_rad)) + 1


def pupil_grid_size(pupil_diameter_mm: float, pitch_rad: float, wavelength_nm: float, half: int):
    """(oversampling, pupil-plane side L in mm, grid samples n) of a PSF of half-size ``half`` px."""
    oversampling = oversampling_for(pupil_diameter_mm, pitch_rad, wavelength_nm)
    side_mm = wavelength_nm * 1e-6 * oversampling / pitch_rad  # L, so that λ/L = pitch/oversampling
    pupil_fraction = pupil_diameter_mm / side_mm  # 1/Q
    n = next_smooth_size(max(oversampling * (2 * half + 3), math.ceil(MIN_PUPIL_SAMPLES / pupil_fraction)))
    return oversampling, side_mm, n + n % 2


#: Bytes per pupil-grid sample while a PSF is computed (complex64 field, intensity, phase and amplitude).
_GRID_BYTES_PER_SAMPLE = 32


def monochromatic_psf(eye: Eye, plane: float, pitch_rad: float, wavelength_nm: float, half: int) -> np.ndarray:
    """Unit-energy wave PSF (2h+1)² at the pixel pitch, image orientation (rows downward)."""
    import scipy.fft  # (imported when a frame first needs an FFT: 0.17 s)

    oversampling, side_mm, n = pupil_grid_size(eye.pupil_diameter_mm, pitch_rad, wavelength_nm, half)
    pupil, phase = _pupil_phase(eye, plane, wavelength_nm, side_mm, n)
    field = scipy.fft.fft2(pupil * np.exp(1j * phase).astype(np.complex64), workers=FFT_WORKERS)
    intensity = scipy.fft.fftshift(np.abs(field) ** 2)
    c = n // 2  # zero angle after fftshift
    first = c - oversampling * half - oversampling // 2
    size = oversampling * (2 * half + 1)
    block = intensity[first : first + size, first : first + size]
    psf = block.reshape(2 * half + 1, oversampling, 2 * half + 1, oversampling).sum(axis=(1, 3))
    return (psf / psf.sum())[::-1, :]  # grid rows run along +y; images run downward


def _pupil_phase(eye: Eye, plane: float, wavelength_nm: float, side_mm: float, n: int):
    """Pupil amplitude √η and phase 2π·W_eff/λ on an n×n grid of side ``side_mm`` (axis 0 = +y, axis 1 = +x)."""
    inside, amplitude, r2, opd_um = _pupil_grid(replace(eye, focus_distance_m=math.inf), wavelength_nm, side_mm, n)
    w_um = np.zeros((n, n))
    w_um[inside] = 0.5 * eye.defocus_diopters(plane, wavelength_nm) * r2 - opd_um
    phase = (2 * math.pi / (wavelength_nm * 1e-3)) * w_um
    return amplitude, phase.astype(np.float32)


@functools.lru_cache(maxsize=8)
def _pupil_grid(eye: Eye, wavelength_nm: float, side_mm: float, n: int):
    """What the pupil grid holds whatever the plane and accommodation: the pupil mask, amplitude √η, and r² and
    the wavefront's OPD (µm) inside the pupil. Cached: a bank evaluates it once per wavelength and grid, not once
    per plane, and an accommodating eye's banks share it."""
    coords = (np.arange(n) - n // 2) * (side_mm / n)
    x, y = np.meshgrid(coords, coords)
    r2 = x * x + y * y
    inside = r2 <= (0.5 * eye.pupil_diameter_mm) ** 2
    amplitude = np.zeros((n, n), dtype=np.float32)
    amplitude[inside] = np.sqrt(eye.intensity_apodisation(x[inside], y[inside], wavelength_nm))
    grid = (inside, amplitude, r2[inside], eye.simulated_wavefront.opd_um(x[inside], y[inside]))
    for array in grid:
        array.flags.writeable = False  # shared by every caller of the cache
    return grid


def wave_kernels(
    eye: Eye, plane_diopters: Sequence[float], pitch_rad: float, wavelengths_nm: Sequence[float]
) -> list[np.ndarray]:
    """One kernel per plane: (k, k) for a single wavelength, else (3, k, k) RGB; unit energy per channel."""
    x, y = pupil_samples(eye.pupil_diameter_mm, 20_000)
    gx, gy = eye.simulated_wavefront.slope(x, y)
    weights = channel_weights(wavelengths_nm)
    halves = [kernel_half_px(eye, plane, pitch_rad, wavelengths_nm, (x, y, gx, gy)) for plane in plane_diopters]
    check_kernel_diameter(2 * max(halves) + 1, "--fov-deg, --pupil-mm or the plane span")
    n = max(pupil_grid_size(eye.pupil_diameter_mm, pitch_rad, lam, max(halves))[2] for lam in wavelengths_nm)
    budget = memory_budget_mb()
    if n * n * _GRID_BYTES_PER_SAMPLE > budget * 2**20:
        raise InputError(
            f"wave optics: a {n}x{n} pupil grid needs {n * n * _GRID_BYTES_PER_SAMPLE / 2**20:.0f} MiB, over the "
            f"{budget} MiB budget (RAYS_MEMORY_BUDGET_MB): use --method ray, or a larger --fov-deg or smaller span"
        )
    kernels = []
    for plane, half in zip(plane_diopters, halves, strict=True):
        psfs = [monochromatic_psf(eye, plane, pitch_rad, lam, half) for lam in wavelengths_nm]
        kernels.append(combine_channels(psfs, weights))
    return kernels


def strehl_ratio(eye: Eye, plane: float, wavelength_nm: float, samples: int = 256) -> float:
    """On-axis intensity relative to the aberration-free pupil of the same amplitude: |ΣA·e^{iφ}|² / (ΣA)²."""
    pupil, phase = _pupil_phase(eye, plane, wavelength_nm, eye.pupil_diameter_mm * 1.01, samples)
    return float(np.abs(np.sum(pupil * np.exp(1j * phase.astype(np.float64)))) ** 2 / np.sum(pupil) ** 2)
