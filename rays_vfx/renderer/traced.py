"""Traced visibility for deep input: each pixel's rays through the aperture marched through the deep samples.

The per-interval blur (:mod:`rays_vfx.renderer.deep`) is exact where what lies behind a blurred layer looks the
same to every ray through the aperture. Near a depth edge it does not: through the part of the aperture that sees
past a blurred foreground edge, the surface behind is seen from a shifted viewpoint, a different part of its
texture for every part of the aperture. Here a pixel's light is instead the mean over its aperture rays of what
each ray meets first, the deep samples read as a layered depth image (Lee, Eisemann & Seidel, "Depth-of-Field
Rendering with Multiview Synthesis", SIGGRAPH Asia 2009; "Real-time lens blur effects and focus control",
SIGGRAPH 2010), here with the bank's own rays.

Rays (:mod:`rays_vfx.dpsf.aperture_rays`): ray j from a point at pixel q and inverse depth D lands at
q + a_j + b_j·(D − D_f); through a thin lens a_j = 0 and the rays are the aperture (its blades, squeeze, aperture
image) scaled by the defocus, drawn from the bank's widest kernel; through an eye or a real lens they are the
ray-optics method's own pupil rays, bent by the wavefront. Pixel x then sees, through ray j, the surface at
x − a_j − b_j·(D − D_f) that lies at D: the ray is marched from the frame's nearest samples to its farthest, in
steps over which no ray moves more than :data:`STEP_PX`, reading at each the samples of the pixel it crosses
whose mean inverse depth falls in the step, front to back, their alpha honoured (a volumetric sample is already
cut into slices no thicker than an interval).

Highlights whose light is traced apart (:class:`~rays_vfx.renderer.highlights.HighlightRays`, which trace the
same rays from the light's side) give the rays their coverage only, so a point light is neither sampled by a
few rays (noise) nor counted twice. A ray that meets nothing where the fast path filled an unrecorded surface
(a deep image that holds only front surfaces) takes the fast path's colour for that missing coverage.

Where to trace: within a blur radius of a depth edge, of the visible surfaces or of a partly covering front
sample's rim (:func:`traced_region`); everywhere else the per-interval blur is exact and kept, with a
:data:`FEATHER_PX` ramp between the two.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rays_vfx.compute.passes import _ONE, _ZERO, compiled_pass
from rays_vfx.compute.threads import by_rows
from rays_vfx.dpsf.aperture_rays import ApertureRays
from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.renderer.highlights import HIGHLIGHT_LEVEL, Occluders

#: The traced region's edge ramps into the fast path's over this many pixels.
FEATHER_PX = 3.0
#: A sample covering at least this is opaque to the rule that keeps rays from slipping through tilted surfaces.
OPAQUE_ALPHA = 0.99
#: The least coverage of a front sample whose rim is an edge (a fainter one is haze).
EDGE_ALPHA = 0.1
#: A ray entering a pixel between two neighbouring steps of its march is stopped by an opaque sample there that
#: it has just passed behind, where the pixel it left holds a surface up to this many steps farther: a surface
#: tilted toward the camera (a floor), whose depth steps between the two pixels, so that the ray would slip
#: through it; a surface facing the camera (the same step in both) or a silhouette (nothing near that depth in
#: the pixel left) is not widened.
CONTINUING_STEPS = 3
#: Most a ray moves across the image (px) in one step of its march; and the most steps.
STEP_PX = 0.5
MAX_STEPS = 4096
#: A ray is stopped once less than this of its light can still pass.
_PASS_MIN = np.float32(1e-4)


@dataclass(frozen=True)
class Surfaces:
    """A deep frame's samples grouped per (pixel, interval), front to back within each pixel: the ``occluders``
    (each group's interval and coverage, pixel p's groups [starts[p], starts[p + 1])) with each group's
    premultiplied ``rgba`` (its samples composited front to back) and mean inverse depth ``diopters``."""

    occluders: Occluders
    rgba: np.ndarray
    diopters: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.occluders.shape

    @property
    def starts(self) -> np.ndarray:
        return self.occluders.starts

    @property
    def interval(self) -> np.ndarray:
        return self.occluders.interval

    @property
    def alpha(self) -> np.ndarray:
        return self.occluders.alpha


def blur_radius_px(bank: DpsfBank, diopters: np.ndarray) -> np.ndarray:
    """Blur radius (px) at ``diopters``: the widest kernel's radius scaled by the defocus (at least each
    kernel's own radius at focus, for optics whose kernel is not a point there)."""
    floor = min(bank.radius_px(i) for i in range(len(bank.diopters)))
    return np.maximum(np.abs(np.asarray(diopters) - bank.focus_diopters) * bank.radius_px_per_diopter, floor)


def traced_region(surfaces: Surfaces, bank: DpsfBank, middles: np.ndarray, gap_intervals: int) -> np.ndarray:
    """Weight (H, W) of the traced result per pixel, 0 to 1: 1 within the blur radius (the larger of the two
    sides') of an edge, ramping to 0 over :data:`FEATHER_PX` beyond. An edge lies between neighbouring pixels
    whose visible surfaces (where their coverage reaches ½) or whose front samples (covering at least
    :data:`EDGE_ALPHA`) lie at least ``gap_intervals`` apart; a haze over the whole frame is no edge, its rim is."""
    height, width = surfaces.shape
    visible, front = np.full(height * width, -1, np.int32), np.full(height * width, -1, np.int32)
    _surface_intervals(surfaces.starts, surfaces.interval, surfaces.alpha, np.float32(EDGE_ALPHA), visible, front)
    radius = blur_radius_px(bank, middles).astype(np.float32)

    def of(interval: np.ndarray) -> np.ndarray:
        return np.where(interval >= 0, radius[np.maximum(interval, 0)], 0).astype(np.float32)

    reach = np.zeros((height, width), np.float32)  # blur radius of each edge pixel's edge (0: none)
    for which in (visible.reshape(height, width), front.reshape(height, width)):
        for axis in (0, 1):
            a = which[:-1, :] if axis == 0 else which[:, :-1]
            b = which[1:, :] if axis == 0 else which[:, 1:]
            jump = (np.abs(a.astype(np.int64) - b) >= gap_intervals) & ((a >= 0) | (b >= 0))
            both = np.where(jump, np.maximum(of(a), of(b)), 0)
            head = reach[:-1, :] if axis == 0 else reach[:, :-1]
            tail = reach[1:, :] if axis == 0 else reach[:, 1:]
            np.maximum(head, both, out=head)
            np.maximum(tail, both, out=tail)
    weight = np.zeros((height, width), np.float32)
    if not reach.any():
        return weight
    from scipy import ndimage  # (imported by traced frames only: 0.2 s)

    # each edge pixel's disc of its own radius: by buckets of radius (each bucket's largest), a distance map each
    edges = reach > 0
    bucket = np.where(edges, np.ceil(np.log2(np.maximum(reach, 1)) * 2) / 2, -1)  # radius buckets, √2 apart
    for level in np.unique(bucket[edges]):
        top = float(2**level)
        members = bucket == level
        distance = ndimage.distance_transform_edt(~members)
        np.maximum(weight, np.clip((top + 1 + FEATHER_PX - distance) / FEATHER_PX, 0, 1), out=weight)
    return weight


@compiled_pass("(i8[::1], i4[::1], f4[::1], f4, i4[::1], i4[::1])")
def _surface_intervals(starts, interval, alpha, least, visible, front):  # pragma: no cover - compiled
    for p in range(front.size):
        through = np.float32(1.0)
        for s in range(starts[p], starts[p + 1]):
            if front[p] < 0 and alpha[s] >= least:
                front[p] = interval[s]
            through *= np.float32(1.0) - alpha[s]
            if through <= np.float32(0.5):
                visible[p] = interval[s]
                break


def trace(surfaces: Surfaces, rays: ApertureRays, pixels: np.ndarray, colourless: np.ndarray) -> np.ndarray:
    """Premultiplied RGBA (N, 4) at row-major ``pixels``: the mean over ``rays`` of what each meets first. Each ray
    is marched near to far in steps of inverse depth over which no ray moves more than :data:`STEP_PX`, a group
    met in the step its mean inverse depth falls in; a ``colourless`` group (a highlight whose light is traced
    apart) brings its coverage only."""
    diopters = surfaces.diopters.astype(np.float64)
    near, far = float(diopters.max()), float(diopters.min())
    steps = int(min(max(np.ceil(rays.reach_px(near, far) / STEP_PX), 1), MAX_STEPS))
    width = (near - far) / steps if near > far else 1.0
    step = np.minimum(((diopters - far) / width).astype(np.int64), steps - 1).astype(np.int32)
    order = np.flatnonzero(np.bincount(step, minlength=steps))[::-1].astype(np.int32)
    defocus = (far + (order + 0.5) * width - rays.focus_diopters).astype(np.float32)
    nearest, farthest = _step_span(surfaces.starts, step)
    out = np.empty((pixels.size, 4), np.float32)
    by_rows(
        _gather,
        pixels.size,
        pixels.size * rays.count,
        pixels.astype(np.int64),
        rays.intercepts_px,
        rays.slopes_px,
        rays.weights,
        order,
        defocus,
        surfaces.shape,
        surfaces.starts,
        step,
        surfaces.alpha,
        surfaces.rgba,
        nearest,
        farthest,
        colourless.astype(np.bool_),
        np.float32(OPAQUE_ALPHA),
        np.int32(CONTINUING_STEPS),
        out,
    )
    return out


def colourless_groups(surfaces: Surfaces, lit_intervals: set[int]) -> np.ndarray:
    """Which groups are highlights (by :data:`~rays_vfx.renderer.highlights.HIGHLIGHT_LEVEL`, as their layer's
    pixels are) of the intervals whose highlights are traced apart."""
    lit = np.zeros(int(surfaces.interval.max(initial=0)) + 1, np.bool_)
    lit[[k for k in lit_intervals if k < lit.size]] = True
    bright = surfaces.rgba[:, :3].max(axis=1) > HIGHLIGHT_LEVEL * (surfaces.alpha + 1)
    return lit[surfaces.interval] & bright


def _step_span(starts: np.ndarray, step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each pixel's nearest and farthest ``step`` (−1 and int32 max where it has none)."""
    has = np.diff(starts) > 0
    nearest = np.full(has.size, -1, np.int32)
    farthest = np.full(has.size, np.iinfo(np.int32).max, np.int32)
    nearest[has] = step[starts[:-1][has]]
    farthest[has] = step[starts[1:][has] - 1]
    return nearest, farthest


@compiled_pass(
    "(i8[::1], f4[:, ::1], f4[:, ::1], f4[:, ::1], i4[::1], f4[::1], UniTuple(i8, 2), i8[::1], i4[::1], f4[::1], "
    "f4[:, ::1], i4[::1], i4[::1], b1[::1], f4, i4, f4[:, ::1], i8, i8)"
)
def _gather(
    pixels,
    intercepts,
    slopes,
    weights,
    order,
    defocus,
    shape,
    starts,
    interval,
    alpha,
    rgba,
    nearest,
    farthest,
    colourless,
    opaque,
    continuing,
    out,
    row0,
    row1,
):  # pragma: no cover - compiled
    height, width = shape
    right, bottom = np.float32(width - 1), np.float32(height - 1)
    count = slopes.shape[0]
    inverse = _ONE / np.float32(count)
    for m in range(row0, row1):
        y0, x0 = np.float32(pixels[m] // width), np.float32(pixels[m] % width)
        r_sum, g_sum, b_sum, a_sum = _ZERO, _ZERO, _ZERO, _ZERO
        for j in range(count):
            ax, ay, bx, by = intercepts[j, 0], intercepts[j, 1], slopes[j, 0], slopes[j, 1]
            through, r, g, b = _ONE, _ZERO, _ZERO, _ZERO
            q_prev, k_prev, cursor = -1, -1, 0
            for n in range(order.size):
                k = order[n]
                # the nearest pixel, the frame's edge repeated beyond it (clamped first: truncation rounds then)
                x = int(min(max(x0 - ax - bx * defocus[n], _ZERO), right) + np.float32(0.5))
                y = int(min(max(y0 - ay - by * defocus[n], _ZERO), bottom) + np.float32(0.5))
                q = y * width + x
                # entering a pixel, the steps passed since the last one are searched there too
                moved = q != q_prev
                top = k_prev if q_prev >= 0 and moved and k_prev - k <= continuing else k
                before = q_prev
                q_prev, k_prev = q, k
                if moved:  # a pixel's groups are read from its nearest; staying, from the first not yet met
                    cursor = starts[q]
                if k > nearest[q] or top < farthest[q]:  # all its groups farther, or all passed in front
                    continue
                end = starts[q + 1]
                for s in range(cursor, end):
                    if interval[s] < k:
                        break
                    cursor = s + 1
                    if interval[s] > top:
                        continue
                    if interval[s] > k and not (
                        alpha[s] >= opaque and _continues(starts, interval, before, interval[s], continuing)
                    ):
                        continue
                    a = alpha[s]
                    cr, cg, cb = rgba[s, 0], rgba[s, 1], rgba[s, 2]
                    if colourless[s]:
                        cr, cg, cb = _ZERO, _ZERO, _ZERO
                    r += through * cr
                    g += through * cg
                    b += through * cb
                    through *= _ONE - a
                if through < _PASS_MIN:
                    through = _ZERO
                    break
            r_sum += weights[j, 0] * r
            g_sum += weights[j, 1] * g
            b_sum += weights[j, 2] * b
            a_sum += _ONE - through
        out[m, 0], out[m, 1], out[m, 2], out[m, 3] = r_sum * inverse, g_sum * inverse, b_sum * inverse, a_sum * inverse


@compiled_pass()
def _continues(starts, interval, pixel, near, reach):  # pragma: no cover - compiled
    """Whether ``pixel`` holds a surface up to ``reach`` steps farther than step ``near`` (not at it: a surface
    facing the camera has no side to block a ray with)."""
    if pixel < 0:
        return False
    for s in range(starts[pixel], starts[pixel + 1]):
        if near - reach <= interval[s] < near:
            return True
    return False
