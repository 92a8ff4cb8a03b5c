"""HDR highlights, blurred apart: the colour of each bright pixel is kept out of the hidden-surface fill (which
would spread it under nearer layers: a glow the truth does not have) and out of the reduced-resolution path
(which softens a bokeh's edge), and blurred on its own at full resolution with the same kernels. Its coverage
stays in its layer, so it still hides what lies behind it. All of its colour is taken, not only what exceeds
the threshold: the rest, blurred softer, showed as a faint ring around each bokeh (0.3 % of a light's energy
beyond its disc).

The share taken is one number per pixel (1 for a highlight, else 0), decided by the beauty: the same fraction of
every channel is taken, so AOVs blurred with the beauty's share stay the beauty's linear companions (a diffuse
pass half the beauty stays half).

Where a light's kernel is wide, its taps are traced instead (:class:`HighlightRays`): each is the ray from the
light through one point of the aperture, and it reaches its pixel through whatever nearer surfaces it meets, so
an occluder cuts a crisp shadow into the bokeh where first-order visibility would dim the whole bokeh a little.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from rays_vfx.compute.passes import _ONE, _ZERO, EPS, compiled_pass
from rays_vfx.compute.threads import by_rows
from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.renderer.convolve import Edges, SpectrumCache, convolve_fft, rgba_kernel

#: A pixel is a highlight where its brightest premultiplied channel exceeds this (scene-linear) × (its coverage
#: + 1).
HIGHLIGHT_LEVEL = 1.0
#: Highlights are scattered kernel by kernel while (pixels × kernel area) is below this many times the window's
#: pixels (a few lights); past it, one full-resolution FFT is cheaper.
SCATTER_MAX_WORK = 64


def highlight_share(rgba: np.ndarray) -> np.ndarray | None:
    """Per pixel of premultiplied ``rgba`` (H, W, 4), the fraction of its colour blurred apart as highlight: 1
    where its brightest channel exceeds :data:`HIGHLIGHT_LEVEL` × (alpha + 1), else 0; None where nothing is that
    bright."""
    share = np.empty(rgba.shape[:2], np.float32)
    count = _share(np.ascontiguousarray(rgba, dtype=np.float32), np.float32(HIGHLIGHT_LEVEL), share)
    return share if count else None


@dataclass(frozen=True)
class Highlights:
    """A layer's highlights (colour only, no coverage of their own), split between the interval's far and near
    planes like their pixels: row-major ``pixels`` of a ``shape`` window and their ``far`` and ``near`` parts
    (N, 4)."""

    pixels: np.ndarray
    far: np.ndarray
    near: np.ndarray
    shape: tuple[int, int]


def take_highlights(layer: np.ndarray, near_share: np.ndarray, share: np.ndarray) -> Highlights | None:
    """Take ``share`` (h, w) of each pixel's colour out of ``layer`` (h, w, 4), in place; None if that is
    nothing."""
    count = _count(layer, share)
    if count == 0:
        return None
    pixels = np.empty(count, np.int64)
    far = np.empty((count, 4), np.float32)
    near = np.empty((count, 4), np.float32)
    _take(layer, near_share, share, pixels, far, near)
    return Highlights(pixels, far, near, layer.shape[:2])


def restore_highlights(layer: np.ndarray, highlights: Highlights) -> None:
    """Put the highlights back into ``layer`` (h, w, 4), in place."""
    layer.reshape(-1, 4)[highlights.pixels] += highlights.far + highlights.near


def add_highlights(
    out: np.ndarray, highlights: Highlights, kernels: list[np.ndarray], keys: list, edges: Edges, cache: SpectrumCache
) -> None:
    """Add the highlights blurred at full resolution by the (far, near) ``kernels`` into ``out`` (h, w, 4): the
    same linear convolution as :func:`convolve_fft`, scattered kernel by kernel for a few lights, else by FFT."""
    height, width = highlights.shape
    work = highlights.pixels.size * sum(k.shape[-1] ** 2 for k in kernels)
    if work <= SCATTER_MAX_WORK * height * width:
        rows, cols = highlights.pixels // width, highlights.pixels % width
        for values, kernel in zip((highlights.far, highlights.near), kernels, strict=True):
            planar = np.ascontiguousarray(np.broadcast_to(kernel, (4, *kernel.shape[-2:])), dtype=np.float32)
            _scatter(out, rows, cols, values, planar)
        return
    dense = [np.zeros((height, width, 4), np.float32) for _ in range(2)]
    for image, values in zip(dense, (highlights.far, highlights.near), strict=True):
        np.add.at(image.reshape(-1, 4), highlights.pixels, values)  # (pixels may repeat)
    out += convolve_fft(dense, kernels, keys, edges, cache)


@compiled_pass("(f4[:, :, ::1], f4, f4[:, ::1])")
def _share(rgba, level, share):  # pragma: no cover - compiled
    count = 0
    for y in range(rgba.shape[0]):
        for x in range(rgba.shape[1]):
            brightest = max(rgba[y, x, 0], rgba[y, x, 1], rgba[y, x, 2])
            keep = level * rgba[y, x, 3]
            if brightest > keep + level:
                share[y, x] = np.float32(1)
                count += 1
            else:
                share[y, x] = 0
    return count


@compiled_pass("(f4[:, :, ::1], f4[:, ::1])")
def _count(layer, share):  # pragma: no cover - compiled
    count = 0
    for y in range(layer.shape[0]):
        for x in range(layer.shape[1]):
            if share[y, x] > 0 and (layer[y, x, 0] != 0 or layer[y, x, 1] != 0 or layer[y, x, 2] != 0):
                count += 1
    return count


@compiled_pass("(f4[:, :, ::1], f4[:, ::1], f4[:, ::1], i8[::1], f4[:, ::1], f4[:, ::1])")
def _take(layer, near_share, share, pixels, far, near):  # pragma: no cover - compiled
    n = 0
    width = layer.shape[1]
    for y in range(layer.shape[0]):
        for x in range(width):
            if not (share[y, x] > 0 and (layer[y, x, 0] != 0 or layer[y, x, 1] != 0 or layer[y, x, 2] != 0)):
                continue
            t = near_share[y, x] / max(layer[y, x, 3], EPS)
            pixels[n] = y * width + x
            for c in range(3):
                excess = layer[y, x, c] * share[y, x]
                layer[y, x, c] -= excess
                near[n, c] = excess * t
                far[n, c] = excess - near[n, c]
            far[n, 3] = 0
            near[n, 3] = 0
            n += 1


@compiled_pass("(f4[:, :, ::1], i8[::1], i8[::1], f4[:, ::1], f4[:, :, ::1])")
def _scatter(out, rows, cols, values, kernel):  # pragma: no cover - compiled
    every_tap = np.ones(kernel.shape[-2:], np.float32)
    for n in range(rows.size):
        scatter_weighted(out, rows[n], cols[n], values[n], kernel, every_tap)


@compiled_pass()
def scatter_weighted(out, row, col, value, kernel, weight):  # pragma: no cover - compiled
    """out += kernel · weight · value around (row, col), for a planar (4, k, k) kernel and (k, k) tap weights."""
    height, width = out.shape[:2]
    size = kernel.shape[-1]
    half = size // 2
    for ky in range(size):
        y = row + ky - half
        if y < 0 or y >= height:
            continue
        for kx in range(size):
            x = col + kx - half
            if 0 <= x < width and weight[ky, kx] > 0:
                for c in range(4):
                    out[y, x, c] += kernel[c, ky, kx] * weight[ky, kx] * value[c]


#: Most ray steps (highlight pixels × kernel taps × nearer intervals) a frame spends tracing its highlights (at
#: about 1.5 ns a step here); the rest are blurred with their layers.
HIGHLIGHT_RAY_STEPS = 80_000_000


class Occluders(NamedTuple):
    """What a traced ray can meet: for each pixel p of an (H, W) frame (row-major), its surfaces' intervals
    ``interval[starts[p]:starts[p + 1]]`` with their coverage ``alpha`` (one per pixel for a flat frame), and each
    interval's bounding box ``boxes[i]`` = (top, bottom, left, right), bottom exclusive (empty: top = bottom)."""

    shape: tuple[int, int]
    starts: np.ndarray
    interval: np.ndarray
    alpha: np.ndarray
    boxes: np.ndarray

    @classmethod
    def flat(cls, index: np.ndarray, alpha: np.ndarray, boxes: list[tuple[slice, slice] | None]) -> Occluders:
        """A flat frame's: each pixel's own interval and coverage, and the intervals' ``boxes`` (None: empty)."""
        table = np.zeros((len(boxes), 4), np.int64)
        for k, box in enumerate(boxes):
            if box is not None:
                table[k] = box[0].start, box[0].stop, box[1].start, box[1].stop
        starts = np.arange(index.size + 1, dtype=np.int64)
        flat_alpha = np.ascontiguousarray(alpha.ravel(), dtype=np.float32)
        return cls(index.shape, starts, np.ascontiguousarray(index.ravel(), dtype=np.int32), flat_alpha, table)

    def nonempty(self, first: int) -> np.ndarray:
        """The intervals from ``first`` on (nearer) that hold any surface."""
        candidates = np.arange(first, len(self.boxes))
        return candidates[self.boxes[first:, 1] > self.boxes[first:, 0]]


#: Traced highlight pixels are handled in chunks of at most this many kernel taps (their transmittances held).
_TRACE_CHUNK_TAPS = 1 << 22


@dataclass
class HighlightRays:
    """HDR highlights traced exactly through the nearer layers: each of a highlight's kernel taps is the ray
    from the light through one point of the aperture, and it reaches its pixel through whatever nearer surfaces
    (``occluders``) that ray meets, unblurred, so an occluder cuts a crisp shadow into the bokeh (a fence bar's
    across a string light's) where blurring and compositing would dim the whole bokeh a little. A thin-lens ray
    from a light at pixel q and inverse depth D_h reaching pixel q + o meets inverse depth D at
    q + o·(1 − (D − D_f)/(D_h − D_f)); the surface there blocks it if it lies at that depth (in that interval).
    ``steps`` is what is left of :data:`HIGHLIGHT_RAY_STEPS`; ``find_occluders`` is called once, when the first
    highlight is deferred (a frame without highlights never builds them)."""

    find_occluders: Callable[[], Occluders]
    steps: int = HIGHLIGHT_RAY_STEPS
    items: list = field(default_factory=list)
    #: The intervals whose highlights were taken.
    lit: set[int] = field(default_factory=set)

    @functools.cached_property
    def occluders(self) -> Occluders:
        return self.find_occluders()

    def defer(
        self, highlights: Highlights, top: int, left: int, interval: int, planes: tuple[int, int], bank: DpsfBank
    ) -> bool:
        """Take an interval's ``highlights`` (window at (top, left)) to trace, if the budget allows."""
        taps = sum(bank.kernels[p].shape[-1] ** 2 for p in planes)
        nearer = self.occluders.nonempty(interval + 1)
        work = highlights.pixels.size * taps * max(nearer.size, 1)
        if work > self.steps:
            return False
        self.steps -= work
        self.items.append((highlights, top, left, nearer, planes))
        self.lit.add(interval)
        return True

    def scatter(self, out: np.ndarray, bank: DpsfBank) -> None:
        """Add the deferred highlights into ``out`` (H, W, 4), each tap times the transmittance of the nearer
        surfaces its ray meets."""
        count = len(self.occluders.boxes)
        lo_planes, hi_planes = np.arange(count), np.minimum(np.arange(count) + 1, len(bank.diopters) - 1)
        middles = 0.5 * (bank.diopters[lo_planes] + bank.diopters[hi_planes])
        for highlights, top, left, nearer, planes in self.items:
            width = highlights.shape[1]
            rows = (highlights.pixels // width + top).astype(np.int64)
            cols = (highlights.pixels % width + left).astype(np.int64)
            for plane, values in zip(planes, (highlights.far, highlights.near), strict=True):
                defocus = float(bank.diopters[plane] - bank.focus_diopters)
                taps = rgba_kernel(bank.kernels[plane])
                kernel = np.ascontiguousarray(np.broadcast_to(taps, (4, *taps.shape[-2:])), np.float32)
                ahead = middles[nearer] - bank.focus_diopters
                ratios = (ahead / defocus if defocus else np.zeros_like(ahead)).astype(np.float32)
                chunk = max(_TRACE_CHUNK_TAPS // kernel[0].size, 1)
                for start in range(0, rows.size, chunk):
                    part = slice(start, start + chunk)
                    passed = np.empty((rows[part].size, *kernel.shape[-2:]), np.float32)
                    by_rows(
                        _trace,
                        passed.shape[0],
                        passed.size,
                        rows[part],
                        cols[part],
                        kernel,
                        ratios,
                        nearer.astype(np.int32),
                        *self.occluders,
                        passed,
                    )
                    _scatter_passed(out, rows[part], cols[part], np.ascontiguousarray(values[part]), kernel, passed)


@compiled_pass(
    "(i8[::1], i8[::1], f4[:, :, ::1], f4[::1], i4[::1], UniTuple(i8, 2), i8[::1], i4[::1], f4[::1], "
    "i8[:, ::1], f4[:, :, ::1], i8, i8)",
)
def _trace(rows, cols, kernel, ratios, nearer, shape, starts, interval, alpha, boxes, passed, row0, row1):  # noqa: E501  # pragma: no cover - compiled
    height, width = shape
    size = kernel.shape[-1]
    half = size // 2
    for n in range(row0, row1):
        for ky in range(size):
            for kx in range(size):
                passed[n, ky, kx] = _ZERO
                if kernel[3, ky, kx] <= _ZERO:
                    continue
                oy, ox = np.float32(ky - half), np.float32(kx - half)
                through = _ONE
                for j in range(ratios.size):
                    f = _ONE - ratios[j]
                    y = int(np.floor(np.float32(rows[n]) + oy * f + np.float32(0.5)))
                    x = int(np.floor(np.float32(cols[n]) + ox * f + np.float32(0.5)))
                    k = nearer[j]
                    if boxes[k, 0] <= y < boxes[k, 1] and boxes[k, 2] <= x < boxes[k, 3]:
                        p = y * width + x
                        for g in range(starts[p], starts[p + 1]):
                            if interval[g] == k:
                                through *= _ONE - alpha[g]
                        if through < np.float32(1e-4):
                            break
                passed[n, ky, kx] = through if through >= np.float32(1e-4) else _ZERO


@compiled_pass("(f4[:, :, ::1], i8[::1], i8[::1], f4[:, ::1], f4[:, :, ::1], f4[:, :, ::1])")
def _scatter_passed(out, rows, cols, values, kernel, passed):  # pragma: no cover - compiled
    for n in range(rows.size):
        scatter_weighted(out, rows[n], cols[n], values[n], kernel, passed[n])
