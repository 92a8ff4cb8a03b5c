"""Lateral chromatic aberration: each colour channel imaged at its own scale about the optical centre."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rays_vfx.renderer.opencv import cv2


def scale_channels(image: np.ndarray, scales: Sequence[float], centre_px: tuple[float, float]) -> np.ndarray:
    """``image`` (H, W, C) with channel c magnified by ``scales[c]`` about ``centre_px`` (x, y, in pixel
    coordinates where pixel (0, 0) spans [0, 1]²), bilinearly; channels past ``scales`` are unchanged. A scale
    of exactly 1 leaves a channel bit for bit."""
    height, width = image.shape[:2]
    out = np.array(image, dtype=np.float32, copy=True)
    cx, cy = centre_px[0] - 0.5, centre_px[1] - 0.5  # in OpenCV's pixel-centre coordinates
    for channel, scale in enumerate(scales):
        if scale == 1.0:
            continue
        matrix = np.array([[scale, 0, cx * (1 - scale)], [0, scale, cy * (1 - scale)]], dtype=np.float64)
        out[..., channel] = cv2.warpAffine(
            np.ascontiguousarray(image[..., channel]),
            matrix,
            (width, height),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )
    return out
