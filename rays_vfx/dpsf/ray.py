"""Ray-optics DPSFs, the paper's method (Barsky et al., RAYS §3, Fig. 2): sample the pupil densely, cast rays
normal to the wavefront, intersect them with each depth plane, and histogram where they land.

Rays leave pupil point x (mm) at angle θ = ∇W_eff(x) (mrad), W_eff = ½·(D − D_a + ΔRx(λ))·|x|² − W(x) (see
:mod:`rays_vfx.optics.eye`); on a plane at inverse depth D they land at angle θ from the eye, i.e. at θ/pitch
pixels of the image. Each ray is weighted by the Stiles–Crawford efficiency and splatted bilinearly (tent
anti-aliasing) onto the pixel grid. Pupil samples follow a Vogel (sunflower) spiral: uniform density, no grid
aliasing, deterministic.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from rays_vfx.dpsf.bank import check_kernel_diameter
from rays_vfx.dpsf.spectral import channel_weights, combine_channels
from rays_vfx.optics.eye import Eye

DEFAULT_RAYS = 1_000_000
_GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))


def pupil_samples(pupil_diameter_mm: float, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Vogel-spiral sample positions (mm) filling the pupil disc with uniform density."""
    i = np.arange(count, dtype=np.float64)
    r = 0.5 * pupil_diameter_mm * np.sqrt((i + 0.5) / count)
    theta = i * _GOLDEN_ANGLE
    return r * np.cos(theta), r * np.sin(theta)


#: Sub-bins per pixel and axis: rays are binned on a grid this much finer, then each pixel sums its sub-bins
#: (the pixel's area), which anti-aliases like a box filter.
SUB_BINS = 4


def splat(u: np.ndarray, v: np.ndarray, weights: np.ndarray, half: int) -> np.ndarray:
    """Area-sampled histogram of points at (u, v) pixels (u right, v up, 0 at the centre; |u|, |v| < half + ½)
    in a (2h+1)² image whose rows run downward (image orientation)."""
    size = 2 * half + 1
    fine = size * SUB_BINS
    col = ((u + (half + 0.5)) * SUB_BINS).astype(np.int32)
    row = (((half + 0.5) - v) * SUB_BINS).astype(np.int32)
    np.clip(col, 0, fine - 1, out=col)
    np.clip(row, 0, fine - 1, out=row)
    counts = np.bincount(row * fine + col, weights=weights, minlength=fine * fine)
    return counts.reshape(size, SUB_BINS, size, SUB_BINS).sum(axis=(1, 3))


def ray_kernels(
    eye: Eye,
    plane_diopters: Sequence[float],
    pitch_rad: float,
    wavelengths_nm: Sequence[float],
    *,
    rays: int = DEFAULT_RAYS,
) -> list[np.ndarray]:
    """One kernel per plane: (k, k) for a single wavelength, else (3, k, k) RGB; unit energy per channel."""
    wavefront = eye.simulated_wavefront
    x64, y64 = pupil_samples(eye.pupil_diameter_mm, rays)
    x, y = x64.astype(np.float32), y64.astype(np.float32)
    gx, gy = wavefront.slope(x, y)  # mrad, float32 like the samples
    weights = channel_weights(wavelengths_nm)
    apodisation = {lam: eye.intensity_apodisation(x64, y64, lam) for lam in wavelengths_nm}
    to_px = np.float32(1e-3 / pitch_rad)
    worst = max(abs(eye.defocus_diopters(p, lam)) for p in plane_diopters for lam in wavelengths_nm)
    extent_px = (0.5 * eye.pupil_diameter_mm * worst + float(np.max(np.hypot(gx, gy)))) * float(to_px)
    check_kernel_diameter(2 * extent_px + 1, "--fov-deg, --pupil-mm or the plane span")
    kernels = []
    for plane in plane_diopters:
        landings = []
        for lam in wavelengths_nm:
            d = np.float32(eye.defocus_diopters(plane, lam))
            landings.append(((x * d - gx) * to_px, (y * d - gy) * to_px, apodisation[lam]))
        extent = max(max(float(np.abs(u).max()), float(np.abs(v).max())) for u, v, _ in landings)
        half = int(math.ceil(extent + 0.5))
        kernels.append(combine_channels([splat(u, v, w, half) for u, v, w in landings], weights))
    return kernels
