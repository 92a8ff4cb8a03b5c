"""Visibility across the aperture, to first order: which side of the lens a blurred edge blocks.

Blurring each depth layer and compositing with "over" treats a blurred edge's transparency as the same for every
ray through the aperture, which is exact only where what lies behind looks the same to every ray. Through a real
lens a foreground edge blocks the rays through one side of the aperture, so the background is seen through the
other side only; a ray tracer through a layered scene gets this right (Lee, Eisemann & Seidel 2009, "Depth-of-
Field Rendering with Multiview Synthesis"), one aperture sample at a time.

Here the light a layer sends to a pixel through aperture point u is a function f(u) whose mean over the aperture
is the blurred layer; each layer also gets its first moments μ = E[u′·f(u)] in whitened aperture coordinates
(E[u′u′ᵀ] = I), by convolving it with K(x)·u′(x). A thin lens's kernel at inverse depth D is the aperture scaled
by D − D_f (turned by 180° behind focus), so the kernel's point x is reached through aperture point
u′ = sign(D − D_f)·C^(−1/2)·x, C = Σ K·x·xᵀ: the same u′ for every plane. Compositing keeps the result's mean and
moments, with E[f·g] ≈ f̄·ḡ + μ_f·μ_g and μ_(f·g) ≈ f̄·μ_g + ḡ·μ_f. That is exact for two layers where either
varies linearly across the aperture (a blurred edge over a gradient; tests/renderer/test_visibility.py checks it
against a ray tracer to 6e-4) and reduces to "over" where the moments vanish (a layer in focus, or one the same
for every ray). For an eye's or an aberrated lens's kernels, which are not a scaled aperture, it is an
approximation of the same order.

Means stay per pixel; moments live on a grid of :data:`MOMENT_GRID_PX` (they vary as slowly as the blur that
makes them, which is at least :data:`MOMENT_MIN_RADIUS_PX`), each pixel reading its cell's.

HDR highlights, where first order is least enough (a thin bar across a light's bokeh blocks the middle of the
lens, not one side), are traced ray by ray instead (:class:`rays_vfx.renderer.highlights.HighlightRays`).
"""

from __future__ import annotations

from collections.abc import Hashable

import numpy as np

from rays_vfx.compute.passes import _ONE, _ZERO, compiled_pass
from rays_vfx.compute.threads import by_rows
from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.renderer.convolve import (
    DIRECT_MAX_RADIUS_PX,
    Edges,
    SpectrumCache,
    convolve_direct,
    reduced_kernel,
    rgba_kernel,
)
from rays_vfx.renderer.highlights import Highlights, add_highlights
from rays_vfx.renderer.resample import enlarge, reduce_area

#: Layers blurred by kernels up to this radius get no moments (the direct filters' kernels): on the moment grid
#: they are too coarse to help (down to 2 px they cost up to 1.3 dB on the truth suite).
MOMENT_MIN_RADIUS_PX = DIRECT_MAX_RADIUS_PX
#: Moments are kept on a grid this many pixels apart; windows start on multiples of it. 2 px is within 0.5 dB of
#: per-pixel moments on the truth suite; 4 px loses up to 1.5 dB.
MOMENT_GRID_PX = 2
#: A layer's or a frame's (x, y) moments on the moment grid, each (⌈h/grid⌉, ⌈w/grid⌉[, 4]).
Moments = tuple[np.ndarray, np.ndarray]


def moment_kernels(kernel: np.ndarray, sign: float) -> tuple[np.ndarray, np.ndarray]:
    """(K·u′_x, K·u′_y) for a plane's ``kernel`` ((k, k) or (C, k, k), each channel summing to 1) on the ``sign``
    side of focus (+1 nearer, −1 farther): u′ = sign·C^(−1/2)·(x − x̄), x the offset from the kernel's centre (px;
    y down), x̄ = Σ K·x its centroid (an aperture image's may be off centre), C = Σ K·(x − x̄)(x − x̄)ᵀ, per
    channel. Zero for a kernel of one pixel (in focus)."""
    planar = kernel.reshape(-1, *kernel.shape[-2:]).astype(np.float64)
    half = kernel.shape[-1] // 2
    y, x = np.mgrid[-half : half + 1, -half : half + 1].astype(np.float64)
    out = np.zeros((2, *planar.shape))
    for c, k in enumerate(planar):
        dx, dy = x - (k * x).sum(), y - (k * y).sum()
        cxx, cxy, cyy = (k * dx * dx).sum(), (k * dx * dy).sum(), (k * dy * dy).sum()
        values, vectors = np.linalg.eigh(np.array([[cxx, cxy], [cxy, cyy]]))
        if values.min() <= 1e-6:
            continue
        whiten = sign * (vectors / np.sqrt(values)) @ vectors.T  # C^(−1/2), signed
        out[0, c] = k * (whiten[0, 0] * dx + whiten[0, 1] * dy)
        out[1, c] = k * (whiten[1, 0] * dx + whiten[1, 1] * dy)
    shape = kernel.shape
    return out[0].reshape(shape).astype(np.float32), out[1].reshape(shape).astype(np.float32)


def reduced_signed_kernel(kernel: np.ndarray, factor: int) -> np.ndarray:
    """:func:`reduced_kernel` of a kernel with negative values (its positive and negative parts apart)."""
    if factor == 1:
        return kernel
    return reduced_kernel(np.maximum(kernel, 0), factor) - reduced_kernel(np.maximum(-kernel, 0), factor)


def plane_moments(bank: DpsfBank, plane: int, factor: int, cache: SpectrumCache) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) :func:`moment_kernels` of ``bank``'s plane ``plane`` for premultiplied RGBA, reduced by ``factor``
    (kept in ``cache``)."""

    def build() -> tuple[np.ndarray, np.ndarray]:
        moments = moment_kernels(bank.kernels[plane], bank.side(plane))
        return tuple(rgba_kernel(reduced_signed_kernel(k, factor)) for k in moments)  # type: ignore[return-value]

    return cache.get(("moment kernels", bank.kernel_keys[plane], bank.side(plane), factor), build)


def grid_shape(height: int, width: int) -> tuple[int, int]:
    """The moment grid over (height, width) pixels."""
    return -(-height // MOMENT_GRID_PX), -(-width // MOMENT_GRID_PX)


def moment_kernel_sets(
    bank: DpsfBank, planes: tuple[int, ...], factor: int, cache: SpectrumCache
) -> tuple[list[list[np.ndarray]], list[list[Hashable]]]:
    """The x and the y :func:`plane_moments` kernels of ``planes`` (one set each) for layers at 1/``factor``
    resolution, and their spectrum keys."""
    kernels = [[plane_moments(bank, p, factor, cache)[axis] for p in planes] for axis in (0, 1)]
    keys = [[(bank.kernel_keys[p], bank.side(p), factor, "moment", axis) for p in planes] for axis in (0, 1)]
    return kernels, keys


def layer_moments(
    layer: np.ndarray,
    near_share: np.ndarray,
    bank: DpsfBank,
    lo: int,
    hi: int,
    factor: int,
    shape: tuple[int, int],
    edges: Edges,
    cache: SpectrumCache,
    highlights: Highlights | None,
    blurred: list[np.ndarray] | None = None,
) -> Moments:
    """The (x, y) moments, on the moment grid over a ``shape`` window, of an interval's filled ``layer`` (h, w, 4,
    with ``near_share``) at 1/``factor`` resolution between planes ``lo`` and ``hi`` (``blurred``: already
    convolved at that resolution with :func:`moment_kernel_sets`' kernels), and of its ``highlights`` (those
    taken out of the layer, at full resolution)."""
    grid = MOMENT_GRID_PX
    coarse = max(factor, grid)
    if blurred is None:  # a narrow interval: both planes' moment kernels blended by its mean share of each
        if coarse > factor:
            layer = reduce_area(layer, coarse // factor, edges)
            near_share = reduce_area(near_share, coarse // factor, edges)
        share = float(near_share.sum() / max(float(layer[..., 3].sum()), 1e-6))
        kernel_sets, _ = moment_kernel_sets(bank, (lo, hi), coarse, cache)
        blurred = [convolve_direct([layer], [_blend(*kernels, share)], edges) for kernels in kernel_sets]
    on_grid = grid_shape(*shape)
    moments = [enlarge(m, coarse // grid, on_grid) if coarse > grid else m for m in blurred]
    if highlights is not None:
        width = highlights.shape[1]
        pixels = (highlights.pixels // width // grid) * on_grid[1] + highlights.pixels % width // grid
        area = np.float32(1 / grid**2)  # a grid cell's mean, as the reduced layer's
        gridded = Highlights(pixels, highlights.far * area, highlights.near * area, on_grid)
        for kernels, keys, m in zip(*moment_kernel_sets(bank, (lo, hi), grid, cache), moments, strict=True):
            add_highlights(m, gridded, kernels, keys, edges, cache)
    return moments[0], moments[1]


def _blend(far: np.ndarray, near: np.ndarray, share: float) -> np.ndarray:
    """(1 − share)·far + share·near for centred kernels of odd sizes, the smaller padded with zeros."""
    size = max(far.shape[-1], near.shape[-1])

    def padded(kernel: np.ndarray) -> np.ndarray:
        grow = (size - kernel.shape[-1]) // 2
        return np.pad(kernel, [(0, 0)] * (kernel.ndim - 2) + [(grow, grow), (grow, grow)])

    return ((1 - share) * padded(far) + share * padded(near)).astype(np.float32)


def frame_moments(height: int, width: int, channels: int) -> Moments:
    """Zero moments on the moment grid of a frame: of its colour (``channels`` = 4) or transmittance (1)."""
    shape = (*grid_shape(height, width), channels) if channels > 1 else grid_shape(height, width)
    return np.zeros(shape, np.float32), np.zeros(shape, np.float32)


@compiled_pass(
    "(f4[:, :, ::1], f4[:, :, ::1], f4[:, :, ::1], f4[:, :, ::1], f4[:, :, ::1], f4[:, :, ::1], "
    "f4[:, ::1], f4[:, ::1], i8, i8, i8, i8)",
)
def _over(front, fx, fy, back, gx, gy, held, uncovered, top, left, row0, row1):  # noqa: E501  # pragma: no cover
    height, width = front.shape[:2]
    grid = MOMENT_GRID_PX
    scaled = held.shape[0] > 0
    g_top, g_left = top // grid, left // grid
    for cy in range(row0, row1):
        for cx in range(fx.shape[1]):
            ax, ay = fx[cy, cx, 3], fy[cy, cx, 3]
            gy_, gx_ = g_top + cy, g_left + cx
            c0 = ax * gx[gy_, gx_, 0] + ay * gy[gy_, gx_, 0]
            c1 = ax * gx[gy_, gx_, 1] + ay * gy[gy_, gx_, 1]
            c2 = ax * gx[gy_, gx_, 2] + ay * gy[gy_, gx_, 2]
            c3 = ax * gx[gy_, gx_, 3] + ay * gy[gy_, gx_, 3]
            s0, s1, s2, s3, covered, kept, count = _ZERO, _ZERO, _ZERO, _ZERO, _ZERO, _ZERO, _ZERO
            for y in range(cy * grid, min(cy * grid + grid, height)):
                for x in range(cx * grid, min(cx * grid + grid, width)):
                    a = front[y, x, 3]
                    keep = held[y, x] if scaled else _ONE
                    pass_ = _ONE - a
                    m0, m1 = back[top + y, left + x, 0], back[top + y, left + x, 1]
                    m2, m3 = back[top + y, left + x, 2], back[top + y, left + x, 3]
                    back[top + y, left + x, 0] = keep * front[y, x, 0] + pass_ * m0 - c0
                    back[top + y, left + x, 1] = keep * front[y, x, 1] + pass_ * m1 - c1
                    back[top + y, left + x, 2] = keep * front[y, x, 2] + pass_ * m2 - c2
                    back[top + y, left + x, 3] = keep * a + pass_ * m3 - c3
                    s0 += m0
                    s1 += m1
                    s2 += m2
                    s3 += m3
                    covered += a
                    kept += keep
                    count += _ONE
                    if scaled:
                        uncovered[top + y, left + x] *= pass_
            inverse = _ONE / count
            transmit = _ONE - covered * inverse
            keep = kept * inverse
            for c, total in ((0, s0), (1, s1), (2, s2), (3, s3)):
                m = total * inverse
                gx[gy_, gx_, c] = keep * fx[cy, cx, c] + transmit * gx[gy_, gx_, c] - m * ax
                gy[gy_, gx_, c] = keep * fy[cy, cx, c] + transmit * gy[gy_, gx_, c] - m * ay


def over_moments(
    front: np.ndarray,
    front_moments: Moments,
    back: np.ndarray,
    back_moments: Moments,
    region: tuple[slice, slice],
    held: np.ndarray | None = None,
    uncovered: np.ndarray | None = None,
) -> None:
    """back ← front over back within ``region``, to first order in the aperture, in place: premultiplied RGBA
    means (``back`` the whole frame's, ``front`` the region's) with their moments on the moment grid (a layer
    without moments goes by plain "over" and :func:`attenuate_moments`). ``held`` (a holdout's transmittance
    over the region) scales what the front layer brings, and ``uncovered`` (H, W) ·= 1 − front.a, as
    :func:`rays_vfx.renderer.holdout.over_held` does. Means are updated per pixel with their cell's moments,
    moments per grid cell from the cell's mean coverage and colour."""
    rows, cols = region
    cells = grid_shape(*front.shape[:2])
    held, uncovered = (_NONE_2D, _NONE_2D) if held is None else (held, uncovered)
    pixels = front.shape[0] * front.shape[1]
    by_rows(
        _over, cells[0], pixels, front, *front_moments, back, *back_moments, held, uncovered, rows.start, cols.start
    )


@compiled_pass(
    "(f4[:, :, ::1], f4[:, :, ::1], f4[:, :, ::1], f4[:, :, ::1], f4[:, ::1], f4[:, ::1], f4[:, ::1], "
    "f4[:, ::1], f4[:, ::1], i8, i8, i8, i8)",
)
def _under(layer, lx, ly, out, transmit, tx, ty, held, uncovered, top, left, row0, row1):  # noqa: E501  # pragma: no cover
    height, width = layer.shape[:2]
    grid = MOMENT_GRID_PX
    scaled = held.shape[0] > 0
    g_top, g_left = top // grid, left // grid
    for cy in range(row0, row1):
        for cx in range(lx.shape[1]):
            gy_, gx_ = g_top + cy, g_left + cx
            tmx, tmy = tx[gy_, gx_], ty[gy_, gx_]
            seen_t, covered, count = _ZERO, _ZERO, _ZERO
            for y in range(cy * grid, min(cy * grid + grid, height)):
                for x in range(cx * grid, min(cx * grid + grid, width)):
                    t = transmit[top + y, left + x]
                    keep = held[y, x] if scaled else _ONE
                    a = layer[y, x, 3]
                    for c in range(4):
                        seen = t * layer[y, x, c] + tmx * lx[cy, cx, c] + tmy * ly[cy, cx, c]
                        out[top + y, left + x, c] += keep * seen
                    transmit[top + y, left + x] = t * (_ONE - a) - (tmx * lx[cy, cx, 3] + tmy * ly[cy, cx, 3])
                    seen_t += t
                    covered += a
                    count += _ONE
                    if scaled:
                        uncovered[top + y, left + x] *= _ONE - a
            inverse = _ONE / count
            t, passing = seen_t * inverse, _ONE - covered * inverse
            tx[gy_, gx_] = passing * tmx - t * lx[cy, cx, 3]
            ty[gy_, gx_] = passing * tmy - t * ly[cy, cx, 3]


def under_moments(
    layer: np.ndarray,
    layer_moments: Moments,
    out: np.ndarray,
    transmit: np.ndarray,
    transmit_moments: Moments,
    region: tuple[slice, slice],
    held: np.ndarray | None = None,
    uncovered: np.ndarray | None = None,
) -> None:
    """Front to back, to first order in the aperture, in place: out += held·E[T·layer], T ← T·(1 − layer.a),
    for ``layer``'s means over ``region`` with their moments on the moment grid (a layer without moments goes by
    the plain pass and :func:`attenuate_moments`) and the frame's transmittance ``T`` so far (H, W) with its
    moments; ``uncovered`` (H, W) ·= 1 − layer.a where a holdout is ``held``."""
    rows, cols = region
    cells = grid_shape(*layer.shape[:2])
    held, uncovered = (_NONE_2D, _NONE_2D) if held is None else (held, uncovered)
    pixels = layer.shape[0] * layer.shape[1]
    by_rows(
        _under,
        cells[0],
        pixels,
        layer,
        *layer_moments,
        out,
        transmit,
        *transmit_moments,
        held,
        uncovered,
        rows.start,
        cols.start,
    )


def attenuate_moments(moments: Moments, alpha: np.ndarray, region: tuple[slice, slice]) -> None:
    """The moments on the grid under ``region`` ·= 1 − ``alpha`` (the region's coverage, averaged over each grid
    cell), in place: what compositing a layer without moments over or in front of them leaves of them."""
    rows, cols = region
    grid = MOMENT_GRID_PX
    # a window ends off the grid only at the frame's bottom and right edges: their edge is repeated there
    coverage = reduce_area(np.ascontiguousarray(alpha, dtype=np.float32), grid, (False, True, False, True))
    cells = (
        slice(rows.start // grid, rows.start // grid + coverage.shape[0]),
        slice(cols.start // grid, cols.start // grid + coverage.shape[1]),
    )
    passing = 1 - coverage
    for m in moments:
        m[cells] *= passing[..., None] if m.ndim == 3 else passing


_NONE_2D = np.zeros((0, 0), np.float32)
