"""Which wavelengths feed which colour channel of a polychromatic DPSF.

Each RGB channel integrates the eye's PSF over wavelength with a Gaussian spectral sensitivity (centres and widths
chosen to sit on the peaks of Rec. 709 / sRGB primaries' colour-matching lobes: R 600 nm, G 550 nm, B 455 nm,
σ = 40 nm; an approximation stated here, not a colourimetric model). The weights of the requested wavelengths are
normalised per channel. A single wavelength gives a monochromatic bank (one kernel for every channel).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rays_vfx.errors import InputError

CHANNEL_CENTRES_NM = (600.0, 550.0, 455.0)  # R, G, B
CHANNEL_SIGMA_NM = 40.0


def channel_weights(wavelengths_nm: Sequence[float]) -> np.ndarray:
    """(channels, wavelengths) weights, rows summing to 1: shape (1, 1) for one wavelength, else (3, n)."""
    lam = np.asarray(wavelengths_nm, dtype=np.float64)
    if lam.size == 0 or np.any(~np.isfinite(lam)) or np.any((lam < 380) | (lam > 780)):
        raise InputError(f"wavelengths must be visible (380-780 nm), got {list(wavelengths_nm)}")
    if lam.size == 1:
        return np.ones((1, 1))
    centres = np.asarray(CHANNEL_CENTRES_NM)[:, None]
    weights = np.exp(-0.5 * ((lam[None, :] - centres) / CHANNEL_SIGMA_NM) ** 2)
    return weights / weights.sum(axis=1, keepdims=True)


def combine_channels(psfs: Sequence[np.ndarray], weights: np.ndarray) -> np.ndarray:
    """Weighted sums of unit-energy monochromatic PSFs (k, k), one per channel: (k, k) if mono else (3, k, k),
    each channel normalised to unit energy."""
    stack = np.stack([p / p.sum() for p in psfs])
    combined = np.tensordot(weights, stack, axes=(1, 0))
    combined /= combined.sum(axis=(1, 2), keepdims=True)
    return (combined[0] if weights.shape[0] == 1 else combined).astype(np.float32)
