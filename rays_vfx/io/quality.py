"""Image-quality measures used to validate renders against ray-traced truth.

PSNR is measured on display-encoded values, as a viewer sees them: scene-linear RGB clipped to [0, 1] and
encoded with the sRGB transfer function (IEC 61966-2-1), peak 1. Occlusion edges are depth discontinuities of
the pinhole frame: neighbouring pixels whose inverse depth differs by more than a threshold.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 sRGB encoding of linear values clipped to [0, 1]."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def psnr_srgb(result: np.ndarray, reference: np.ndarray, mask: np.ndarray | None = None) -> float:
    """PSNR in dB of the RGB channels after sRGB encoding, over ``mask`` (H, W) if given."""
    diff = srgb_encode(result[..., :3]) - srgb_encode(reference[..., :3])
    squared = (diff**2).mean(axis=-1)
    mse = float(squared[mask].mean() if mask is not None else squared.mean())
    return float("inf") if mse == 0 else 10.0 * np.log10(1.0 / mse)


def occlusion_edge_mask(depth_m: np.ndarray, *, within_px: int = 12, step_diopters: float = 0.05) -> np.ndarray:
    """Pixels within ``within_px`` of a depth discontinuity (an inverse-depth jump > ``step_diopters``)."""
    with np.errstate(divide="ignore"):
        diopters = 1.0 / depth_m.astype(np.float64)
    jump = np.zeros(depth_m.shape, dtype=bool)
    dy = np.abs(np.diff(diopters, axis=0)) > step_diopters
    dx = np.abs(np.diff(diopters, axis=1)) > step_diopters
    jump[:-1] |= dy
    jump[1:] |= dy
    jump[:, :-1] |= dx
    jump[:, 1:] |= dx
    if not jump.any():
        return jump
    distance = ndimage.distance_transform_edt(~jump)
    return distance <= within_px
