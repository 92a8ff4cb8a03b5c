"""Real-lens DPSFs by ray optics, the eye's method (rays_vfx.dpsf.ray) for a camera's entrance pupil: rays from a
Vogel spiral over the pupil, weighted by its transmission (blades, aperture image, cat-eye clipping), leave
normal to the wavefront and land at θ = x·(D − D_f) − ∇W (see rays_vfx.optics.real_lens), area-sampled onto
the pinhole frame's pixels. An anamorphic lens narrows the landing pattern horizontally by its squeeze.

Rays per plane grow with the kernel's area (at least :data:`RAYS_PER_PIXEL` per pixel of the blur, between
2^16 and 2^20), so a small blur costs little and a large one stays smooth.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np

from rays_vfx.dpsf.bank import DpsfBank, check_kernel_diameter
from rays_vfx.dpsf.ray import pupil_samples, splat
from rays_vfx.optics.real_lens import RealLens

RAYS_PER_PIXEL = 256
MIN_RAYS, MAX_RAYS = 1 << 16, 1 << 20


@functools.lru_cache(maxsize=8)
def _spiral(pupil_diameter_mm: float, count: int) -> tuple[np.ndarray, np.ndarray]:
    x, y = pupil_samples(pupil_diameter_mm, count)
    x.flags.writeable = y.flags.writeable = False
    return x, y


def _rays_for(diameter_px: float) -> int:
    wanted = RAYS_PER_PIXEL * math.pi / 4 * max(diameter_px, 1.0) ** 2
    return int(min(MAX_RAYS, max(MIN_RAYS, 2 ** math.ceil(math.log2(wanted)))))


def real_lens_kernels(
    lens: RealLens, plane_diopters: Sequence[float], width_px: int, at: tuple[float, float] = (0.0, 0.0)
) -> list[np.ndarray]:
    """One kernel per plane for a point at frame position ``at`` (from the centre, in half-diagonals): (k, k), or
    (3, k, k) for a colour aperture image or longitudinal chromatic aberration; unit energy per channel."""
    pupil = lens.pupil_diameter_mm
    wavefront = lens.pupil_wavefront
    to_px = lens.pixels_per_mrad(width_px)
    squeeze = lens.lens.anamorphic_squeeze
    focus = lens.lens.focus_diopters
    slope_limit = 0.0
    designed = lens.design_wavefronts(at) if lens.design is not None else None
    slope_cache: dict[int, list] = {}
    for slope_x, slope_y in (
        [_slope(wavefront, *_spiral(pupil, MIN_RAYS))]
        if designed is None
        else design_slopes(designed, *_spiral(pupil, MIN_RAYS), at)
    ):
        slope_limit = max(slope_limit, float(np.max(np.hypot(slope_x, slope_y))))
    worst = max(abs(p - focus) for p in plane_diopters) + abs(lens.lca_diopters)
    check_kernel_diameter(2 * (0.5 * pupil * worst + slope_limit) * to_px + 1, "--fstop, --lens-wavefront or the depth")
    shifts = lens.channel_focus_shift_diopters()
    kernels = []
    for plane in plane_diopters:
        defocus = [plane - focus + shift for shift in shifts]
        diameter = (pupil * max(abs(d) for d in defocus) + 2 * slope_limit) * to_px
        x, y = _spiral(pupil, _rays_for(diameter))
        weight = lens.transmission(x, y, at)
        if len(x) not in slope_cache:
            slope_cache[len(x)] = design_slopes(designed, x, y, at) if designed else [_slope(wavefront, x, y)]
        slopes = slope_cache[len(x)]
        count = max(len(weight), len(defocus), len(slopes))
        weights = [weight[min(c, len(weight) - 1)] for c in range(count)]
        landings = []
        for c in range(count):
            d = defocus[min(c, len(defocus) - 1)]
            gx, gy = slopes[min(c, len(slopes) - 1)]
            landings.append(((x * d - gx) * (to_px / squeeze), (y * d - gy) * to_px))
        half = int(math.ceil(max(max(float(np.abs(u).max()), float(np.abs(v).max())) for u, v in landings) + 0.5))
        channels = [splat(u, v, w, half) for (u, v), w in zip(landings, weights, strict=True)]
        if any(c.sum() <= 0 for c in channels):
            channels = [np.pad(np.ones((1, 1)), half) for _ in channels]  # the aperture blocks every ray
        normalised = np.stack([c / c.sum() for c in channels]).astype(np.float32)
        kernels.append(normalised[0] if len(normalised) == 1 else normalised)
    return kernels


def _slope(wavefront, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if wavefront is None:
        return np.zeros_like(x), np.zeros_like(y)
    return wavefront.slope(x, y)


def design_slopes(wavefronts, x: np.ndarray, y: np.ndarray, at: tuple[float, float]) -> list:
    """Per-channel slopes (mrad) of a lens design's ``wavefronts`` (RealLens.design_wavefronts at ``at``) at
    pupil points (mm): evaluated in the design's frame and turned back (the turn is orthogonal and symmetric)."""
    angle = math.atan2(at[1], at[0]) if at != (0.0, 0.0) else math.pi / 2
    c, s = math.cos(angle), math.sin(angle)
    xd, yd = s * x - c * y, -c * x - s * y  # rays_vfx.optics.lens_design.to_design_frame
    slopes = []
    for wavefront in wavefronts:
        gxd, gyd = wavefront.slope(xd, yd)
        slopes.append((s * gxd - c * gyd, -c * gxd - s * gyd))
    return slopes


def real_lens_bank(
    lens: RealLens, plane_diopters: np.ndarray, width_px: int, at: tuple[float, float] = (0.0, 0.0)
) -> DpsfBank:
    """The bank of ``lens`` over ``plane_diopters`` for points at frame position ``at``."""
    return DpsfBank(
        diopters=np.asarray(plane_diopters, dtype=np.float64),
        kernels=tuple(real_lens_kernels(lens, plane_diopters, width_px, at)),
        focus_diopters=lens.lens.focus_diopters,
        method="real_lens",
        pupil_diameter_mm=lens.pupil_diameter_mm,
    )
