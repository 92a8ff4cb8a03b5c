"""Thin-lens DPSFs: the geometric image of the aperture, a uniform disc (or N-blade polygon).

For a thin lens the point spread function of a point at inverse depth D is the aperture's shadow scaled to the
circle of confusion c(D) = K·|D − D_f| (see :mod:`rays_vfx.optics.lens`). Each kernel is anti-aliased by
supersampling every pixel with an analytic edge ramp, and normalised to unit energy.
"""

from __future__ import annotations

import math

import numpy as np

from rays_vfx import params
from rays_vfx.dpsf.bank import DpsfBank, check_kernel_diameter
from rays_vfx.optics.lens import ThinLens, blade_normals_rad

#: Subsamples per pixel and axis when rasterising an aperture.
SUPERSAMPLING = 4


def aperture_kernel(
    diameter_px: float,
    *,
    blades: int = params.default("blades"),
    rotation_deg: float = params.default("blade_rotation_deg"),
    squeeze: float = params.default("anamorphic_squeeze"),
) -> np.ndarray:
    """Unit-energy image of an aperture of ``diameter_px`` (circle, or a polygon inscribed in that circle),
    ``squeeze`` times narrower than tall (anamorphic bokeh).

    Below one pixel in diameter the kernel is the identity (a single 1). Returns a square float32 array of odd
    size 2h + 1, h = ceil(diameter/2 + 1/2). Each pixel is the mean of SUPERSAMPLING² subsamples' coverage, an
    analytic ramp one subsample wide; only pixels the edge passes near are subsampled (the others are wholly
    inside or outside, so their mean is exactly 1 or 0), which makes a 100 px kernel about 30× quicker.
    """
    radius = 0.5 * float(diameter_px)
    half = int(math.ceil(radius + 0.5))
    if radius <= 0.5:
        return np.ones((1, 1), dtype=np.float32)
    n = 2 * half + 1
    centres = np.arange(n, dtype=np.float64) - half
    margin = _inside_margin(centres[None, :], centres[:, None], radius, blades, rotation_deg, squeeze)
    # a subsample lies at most (ss − 1)/(2 ss)·√2 px from its pixel's centre (squeeze stretches x); its coverage
    # is 1 from a margin of 1/(2 ss) and 0 below −1/(2 ss)
    ss = SUPERSAMPLING
    reach = (ss - 1) / (2 * ss) * math.sqrt(2) * max(squeeze, 1.0) + 0.5 / ss + 1e-9
    kernel = (margin > 0).astype(np.float64)
    edge_rows, edge_cols = np.nonzero(np.abs(margin) <= reach)
    offsets = (np.arange(ss) + 0.5) / ss - 0.5
    x = centres[edge_cols][:, None, None] + offsets[None, None, :]
    y = centres[edge_rows][:, None, None] + offsets[None, :, None]
    coverage = np.clip(_inside_margin(x, y, radius, blades, rotation_deg, squeeze) * ss + 0.5, 0.0, 1.0)
    kernel[edge_rows, edge_cols] = coverage.mean(axis=(1, 2))
    return (kernel / kernel.sum()).astype(np.float32)


def _inside_margin(
    x: np.ndarray, y: np.ndarray, radius: float, blades: int, rotation_deg: float, squeeze: float
) -> np.ndarray:
    """How far (px) points (x, y) (kernel pixel units, rows downward) lie inside the aperture's edge."""
    x = x * squeeze
    if blades == 0:
        return radius - np.hypot(x, y)
    apothem = radius * math.cos(math.pi / blades)
    angles = blade_normals_rad(blades, rotation_deg)
    y_up = -y  # kernel rows run downward; the convention is stated with y up
    support = np.max([math.cos(a) * x + math.sin(a) * y_up for a in angles], axis=0)
    return apothem - support


def thin_lens_bank(lens: ThinLens, image_width_px: int, plane_diopters: np.ndarray) -> DpsfBank:
    """One aperture kernel per plane (inverse depth in diopters) for ``lens`` in a ``image_width_px`` frame. A point
    behind the focus plane sees the aperture turned by 180° (its rays cross before the film), which an odd
    polygon shows."""
    diameters = lens.coc_diameter_px_at_diopters(plane_diopters, image_width_px)
    check_kernel_diameter(float(np.max(diameters)), "the lens's largest blur (--fstop, --focal-length-mm, the depth)")
    kernels = tuple(
        _oriented(
            aperture_kernel(
                d, blades=lens.blades, rotation_deg=lens.blade_rotation_deg, squeeze=lens.anamorphic_squeeze
            ),
            plane < lens.focus_diopters,
        )
        for d, plane in zip(diameters, plane_diopters, strict=True)
    )
    return DpsfBank(
        diopters=np.asarray(plane_diopters, dtype=np.float64),
        kernels=kernels,
        focus_diopters=lens.focus_diopters,
        method="thin_lens",
    )


def _oriented(kernel: np.ndarray, behind_focus: bool) -> np.ndarray:
    return np.ascontiguousarray(kernel[::-1, ::-1]) if behind_focus else kernel


def plane_step_diopters(lens: ThinLens, image_width_px: int, coc_step_px: float) -> float:
    """Plane spacing (diopters) that keeps the blur-diameter step between neighbouring planes ≤ coc_step_px."""
    return coc_step_px / lens.coc_px_per_diopter(image_width_px)
