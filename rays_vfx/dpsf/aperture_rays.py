"""The rays through an aperture that a bank's kernels are made of, for tracing them one by one
(:mod:`rays_vfx.renderer.traced`).

A ray from a point at inverse depth D lands at an offset linear in D: a + b·(D − D_f). Through a thin lens a = 0
and the rays are the aperture (its blades, squeeze, aperture image) scaled by the defocus, so they are drawn from
the bank's own kernel farthest from focus (:func:`aperture_rays`). Through an eye or a real lens they are the
ray-optics DPSF method's own (Barsky et al., RAYS §3; :mod:`rays_vfx.dpsf.ray`, :mod:`rays_vfx.dpsf.real_lens`):
pupil points on a Vogel spiral, leaving normal to the wavefront, θ = x·(D − D_f + ΔRx(λ)) − ∇W(x) mrad, weighted
by the Stiles–Crawford effect or the lens's transmission, one wavelength or channel per ray in turn
(:func:`optics_rays`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.dpsf.ray import pupil_samples
from rays_vfx.dpsf.real_lens import _slope, design_slopes
from rays_vfx.dpsf.spectral import channel_weights
from rays_vfx.optics.eye import EyeView
from rays_vfx.optics.real_lens import RealLens


@dataclass(frozen=True)
class ApertureRays:
    """``count`` rays through the aperture of optics focused at ``focus_diopters``: from a point at inverse depth D,
    ray j lands ``intercepts_px[j]`` + ``slopes_px[j]``·(D − D_f) pixels away (x right, y down; a slope in px per
    diopter), with channel weights ``weights[j]`` (R, G, B; mean 1 over the rays for each channel)."""

    intercepts_px: np.ndarray
    slopes_px: np.ndarray
    weights: np.ndarray
    focus_diopters: float

    @property
    def count(self) -> int:
        return len(self.slopes_px)

    def landing(self, diopters: float) -> np.ndarray:
        """Where the rays from a point at inverse depth ``diopters`` land (px, (count, 2)): the kernel there."""
        return self.intercepts_px + self.slopes_px * np.float32(diopters - self.focus_diopters)

    def reach_px(self, near_diopters: float, far_diopters: float) -> float:
        """The farthest any ray moves across the image between two inverse depths (px)."""
        return float(np.abs(self.slopes_px).max()) * abs(near_diopters - far_diopters)


def hammersley(count: int) -> np.ndarray:
    """``count`` stratified points in [0, 1)² ((i + ½)/n, the base-2 radical inverse of i): each of n equal rows
    and, by the radical inverse, each dyadic column holds its share."""
    i = np.arange(count, dtype=np.uint64)
    bits = i.copy()
    inverse = np.zeros(count, np.float64)
    scale = 0.5
    while bits.any():
        inverse += (bits & np.uint64(1)).astype(np.float64) * scale
        bits >>= np.uint64(1)
        scale *= 0.5
    return np.stack([(i.astype(np.float64) + 0.5) / count, inverse], axis=1)


def aperture_rays(bank: DpsfBank, count: int) -> ApertureRays | None:
    """``count`` rays of a thin lens's ``bank``, drawn from its kernel farthest from focus (None: every kernel is
    a point, so nothing is blurred), which is the aperture scaled by the defocus: a ray's slope is its offset
    there over that plane's D − D_f. Rows are drawn by their total weight, then the column within the row, each
    by inverse transform of a stratified point, its fraction placed inside the tap (not on the tap grid)."""
    defocus = bank.diopters - bank.focus_diopters
    widest = int(np.argmax(np.abs(defocus)))
    if defocus[widest] == 0 or bank.radius_px(widest) == 0:
        return None
    kernel = np.asarray(bank.kernels[widest], np.float64)
    channels = kernel.reshape(-1, *kernel.shape[-2:])
    total = channels.sum(axis=0)
    total /= total.sum()
    half = kernel.shape[-1] // 2
    points = hammersley(count)
    rows, fy = _inverse_transform(np.cumsum(total.sum(axis=1)), points[:, 0])
    cols, fx = np.empty(count, np.int64), np.empty(count)
    for row in np.unique(rows):
        these = rows == row
        cols[these], fx[these] = _inverse_transform(np.cumsum(total[row]), points[these, 1])
    offsets = np.stack([cols + fx - 0.5 - half, rows + fy - 0.5 - half], axis=1)
    weights = np.ones((count, 3))
    if channels.shape[0] > 1:  # each channel's share of the tap its ray was drawn from
        tap = total[rows, cols]
        weights = np.stack([c[rows, cols] / c.sum() / tap for c in channels], axis=1)
    return _rays(np.zeros_like(offsets), offsets / defocus[widest], weights, bank.focus_diopters)


def _inverse_transform(cdf: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bins of a (unnormalised) ``cdf`` that points ``u`` in [0, 1) fall in, and their fraction across it."""
    cdf = cdf / cdf[-1]
    index = np.minimum(np.searchsorted(cdf, u, side="right"), len(cdf) - 1)
    start = np.where(index > 0, cdf[np.maximum(index - 1, 0)], 0.0)
    return index, np.clip((u - start) / np.maximum(cdf[index] - start, 1e-300), 0, 1)


def _rays(intercepts: np.ndarray, slopes: np.ndarray, weights: np.ndarray, focus: float) -> ApertureRays:
    keep = weights.sum(axis=1) > 0
    weights = weights[keep] / weights[keep].mean(axis=0, keepdims=True)
    return ApertureRays(
        intercepts[keep].astype(np.float32), slopes[keep].astype(np.float32), weights.astype(np.float32), float(focus)
    )


def pupil_rays(
    x_mm: np.ndarray,
    y_mm: np.ndarray,
    slopes_mrad: list[tuple[np.ndarray, np.ndarray]],
    shifts_diopters: list[float],
    weights: np.ndarray,
    px_per_mrad: tuple[float, float],
    focus_diopters: float,
) -> ApertureRays:
    """Rays of the ray-optics DPSF method (:mod:`rays_vfx.dpsf.ray`, :mod:`rays_vfx.dpsf.real_lens`) at pupil points
    (mm): each leaves normal to the wavefront, at θ = x·(D − D_f + s) − ∇W mrad, and lands θ·px_per_mrad pixels
    away (x right; the pupil's y is up, the image's down). Ray j belongs to colour group j mod G, G the number of
    groups (wavelengths or channels) in ``slopes_mrad`` (∇W per group), ``shifts_diopters`` (s per group) and
    ``weights`` (N, G, 3: each group's RGB weights times the ray's transmission)."""
    groups = max(len(slopes_mrad), len(shifts_diopters))
    group = np.arange(x_mm.size) % groups
    gx = np.choose(group % len(slopes_mrad), [g[0] for g in slopes_mrad])
    gy = np.choose(group % len(slopes_mrad), [g[1] for g in slopes_mrad])
    shift = np.asarray(shifts_diopters)[group % len(shifts_diopters)]
    sx, sy = px_per_mrad
    slopes = np.stack([x_mm * sx, -y_mm * sy], axis=1)
    intercepts = np.stack([(x_mm * shift - gx) * sx, -(y_mm * shift - gy) * sy], axis=1)
    return _rays(intercepts, slopes, weights[np.arange(x_mm.size), group % weights.shape[1]], focus_diopters)


def optics_rays(optics: Any, bank: DpsfBank, count: int, width_px: int) -> ApertureRays | None:
    """``count`` rays of the ``optics`` that filled ``bank`` (an eye, a real lens, else a thin lens's bank) for a
    frame ``width_px`` wide; None where nothing is blurred."""
    if isinstance(optics, EyeView):
        return eye_rays(optics, bank, count)
    if isinstance(optics, RealLens):
        return real_lens_rays(optics, count, width_px)
    return aperture_rays(bank, count)


def eye_rays(view: EyeView, bank: DpsfBank, count: int) -> ApertureRays:
    """The rays of :func:`rays_vfx.dpsf.ray.ray_kernels` for ``view``'s eye at the bank's pixel pitch: a wavelength
    per ray in turn, each weighted by its RGB share and the Stiles–Crawford efficiency."""
    eye, wavelengths = view.eye, view.wavelengths_nm
    x, y = pupil_samples(eye.pupil_diameter_mm, count)
    shares = channel_weights(wavelengths)
    rgb = np.ones((3, len(wavelengths))) if shares.shape[0] == 1 else shares
    group = np.arange(count) % len(wavelengths)
    weights = np.zeros((count, len(wavelengths), 3))
    for i, lam in enumerate(wavelengths):
        these = group == i
        weights[these, i] = rgb[:, i] * eye.intensity_apodisation(x[these], y[these], lam)[:, None]
    shifts = [eye.defocus_diopters(bank.focus_diopters, lam) for lam in wavelengths]
    to_px = 1e-3 / float(bank.pixel_pitch_rad)
    slope = eye.simulated_wavefront.slope(x, y)
    return pupil_rays(x, y, [slope], shifts, weights, (to_px, to_px), bank.focus_diopters)


def real_lens_rays(lens: RealLens, count: int, width_px: int) -> ApertureRays:
    """The rays of :func:`rays_vfx.dpsf.real_lens.real_lens_kernels` at the frame's centre: a channel per ray in
    turn where the channels differ (longitudinal chromatic aberration, a colour aperture image), each weighted by
    the pupil's transmission."""
    x, y = pupil_samples(lens.pupil_diameter_mm, count)
    centre = (0.0, 0.0)
    designed = lens.design_wavefronts(centre) if lens.design is not None else None
    slopes = design_slopes(designed, x, y, centre) if designed else [_slope(lens.pupil_wavefront, x, y)]
    shifts = list(lens.channel_focus_shift_diopters())
    transmission = lens.transmission(x, y, centre)
    groups = max(len(transmission), len(shifts), len(slopes))
    weights = np.zeros((count, groups, 3))
    group = np.arange(count) % groups
    for c in range(groups):
        these = group == c
        colour = np.ones(3) if groups == 1 else np.eye(3)[c]
        weights[these, c] = colour * transmission[min(c, len(transmission) - 1)][these, None]
    to_px = lens.pixels_per_mrad(width_px)
    return pupil_rays(
        x, y, slopes, shifts, weights, (to_px / lens.lens.anamorphic_squeeze, to_px), lens.lens.focus_diopters
    )
