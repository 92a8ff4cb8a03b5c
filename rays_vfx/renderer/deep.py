"""Layered defocus of deep images: exact occlusion from the samples the flat image hides.

Samples are split into the depth intervals of the bank (a volumetric sample, Z < ZBack, is cut into slices of
equal thickness whose alphas 1 − (1 − a)^(1/K) multiply back to its own, colour scaled by alpha: the OpenEXR
deep-splitting rule, so the in-focus composite is unchanged). Each interval's layer is its own samples composited
front to back per pixel; layers are blurred with the interval's two kernels and composited front to back. Where
an interval has samples the layer is exact; where it has none behind a nearer surface (the deep image recorded
nothing there) the same pull-push fill as the flat renderer extends it, so a deep image with one sample per pixel
renders like the equivalent flat image.
"""

from __future__ import annotations

import functools
import logging
import time
from collections.abc import Callable, Iterator
from typing import NamedTuple

import numpy as np

from rays_vfx.compute.passes import EPS, compiled_pass
from rays_vfx.compute.threads import by_rows, side_by_side
from rays_vfx.dpsf.aperture_rays import ApertureRays, aperture_rays
from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.io.deep import DeepFrame
from rays_vfx.renderer.composite import (
    INTERVALS_AHEAD,
    Blurred,
    IntervalBlur,
    RenderSettings,
    ahead_pixels,
    blur_interval,
    edge_gap_diopters,
    frame_edges,
    interval_margins,
    interval_planes,
    window,
)
from rays_vfx.renderer.convolve import SpectrumCache
from rays_vfx.renderer.highlights import HighlightRays, Occluders, highlight_share
from rays_vfx.renderer.holdout import Holdout, interval_depth_m, normalise_held, transmittance
from rays_vfx.renderer.holes import TextureBudget
from rays_vfx.renderer.layers import normalise_coverage
from rays_vfx.renderer.planes import assign_intervals, interval_count
from rays_vfx.renderer.traced import Surfaces, colourless_groups, trace, traced_region
from rays_vfx.renderer.visibility import attenuate_moments, frame_moments, under_moments

#: A pixel's samples right behind a surface at most this many intervals nearer are taken as hidden by it (that
#: surface goes on into their interval beside the pixel); 0: every recorded sample is shown as it is. One interval
#: (1.5 px of blur): on the truth suite's deep scenes +0.2 to +5 dB, more intervals lose 0.1-0.3 dB again.
CONTINUING_INTERVALS = 1
#: A pixel with no samples in an interval but some farther back is taken as empty there, unless the surface right
#: in front of it has a blur radius at most this much larger or smaller (px), and so may go on into the interval.
#: 3 px (4 intervals at the default 1.5 px step of blur diameter): on the truth suite's deep scenes +0.3 to +1.6
#: dB; 0.75 px leaves dark seams across a tilted floor, 6 px gives back most of the gain.
CONTINUING_EMPTY_PX = 3.0
#: Most slices a volumetric sample is cut into.
MAX_SLICES = 64
_ALPHA_MAX = 1 - 1e-7

log = logging.getLogger(__name__)


def slice_volumes(deep: DeepFrame, step_diopters: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pixel, premultiplied rgba, depth) of every sample, volumetric ones cut into slices no thicker than a
    plane step (in diopters); point samples pass through as they are (in two compiled passes: count, fill)."""
    if step_diopters <= 0 or not np.any(deep.zback > deep.z):
        return deep.pixel, deep.rgba, deep.z
    z, zback = deep.z.astype(np.float32, copy=False), deep.zback.astype(np.float32, copy=False)
    counts = np.empty(z.size, np.int64)
    _slice_counts(z, zback, np.float32(step_diopters), MAX_SLICES, counts)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    total = int(offsets[-1])
    pixel, rgba, depth = np.empty(total, np.int64), np.empty((total, 4), np.float32), np.empty(total, np.float32)
    _slice_fill(
        deep.pixel.astype(np.int64, copy=False),
        np.ascontiguousarray(deep.rgba, dtype=np.float32),
        z,
        zback,
        counts,
        offsets,
        pixel,
        rgba,
        depth,
    )
    return pixel, rgba, depth


@compiled_pass("(f4[::1], f4[::1], f4, i8, i8[::1])")
def _slice_counts(z, zback, step, most, counts):  # pragma: no cover - compiled
    for j in range(z.size):
        if zback[j] > z[j]:
            k = int(np.ceil((np.float32(1.0) / z[j] - np.float32(1.0) / zback[j]) / step)) + 1
            counts[j] = min(max(k, 1), most)
        else:
            counts[j] = 1


@compiled_pass("(i8[::1], f4[:, ::1], f4[::1], f4[::1], i8[::1], i8[::1], i8[::1], f4[:, ::1], f4[::1])")
def _slice_fill(pixel, rgba, z, zback, counts, offsets, out_pixel, out_rgba, out_depth):  # pragma: no cover
    for j in range(z.size):
        base, k = offsets[j], counts[j]
        if not zback[j] > z[j]:  # a point sample (a NaN ZBack too, as _slice_counts counts it)
            out_pixel[base] = pixel[j]
            out_depth[base] = z[j]
            for c in range(4):
                out_rgba[base, c] = rgba[j, c]
            continue
        alpha = min(max(rgba[j, 3], np.float32(0.0)), np.float32(_ALPHA_MAX))
        # slices whose alphas multiply back to the sample's own: 1 − (1 − a)^(1/K), colour scaled alike
        slice_alpha = np.float32(1.0) - (np.float32(1.0) - alpha) ** (np.float32(1.0) / np.float32(k))
        scale = slice_alpha / alpha if alpha > 0 else np.float32(1.0) / np.float32(k)
        for s in range(k):
            m = base + s
            out_pixel[m] = pixel[j]
            out_depth[m] = z[j] + (np.float32(s) + np.float32(0.5)) / np.float32(k) * (zback[j] - z[j])
            for c in range(3):
                out_rgba[m, c] = rgba[j, c] * scale
            out_rgba[m, 3] = slice_alpha if alpha > 0 else np.float32(0.0)


#: Intervals whose samples are gathered into their windows ahead of the one being prepared (on the cores the
#: blurs share): gathering, a calling thread's work otherwise, costs a 1080p deep frame about 0.2 s.
GATHERED_AHEAD = 2
#: An interval gathered: its window, premultiplied RGBA, the near plane's share of coverage, which pixels have
#: samples, and its highlight share (None: highlights off).
Gathered = tuple[tuple[slice, slice], np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]


def _window(pixel: np.ndarray, height: int, width: int, margin: int) -> tuple[slice, slice]:
    """Window of the (row-major) ``pixel`` indices: their bounding box grown by ``margin`` (see
    :func:`rays_vfx.renderer.composite.window`)."""
    top, bottom, left, right = _box(pixel, width)
    return window((slice(top, bottom + 1), slice(left, right + 1)), margin, height, width)


@compiled_pass("(i8[::1], i8)")
def _box(pixel, width):  # pragma: no cover - compiled
    top, bottom, left, right = pixel[0] // width, pixel[-1] // width, width, 0  # pixels are in row-major order
    for p in pixel:
        x = p % width
        left, right = min(left, x), max(right, x)
    return top, bottom, left, right


def defocus_deep(
    deep: DeepFrame,
    bank: DpsfBank,
    settings: RenderSettings = RenderSettings(),  # noqa: B008 (frozen dataclass)
    cache: SpectrumCache | None = None,
    holdout: Holdout | None = None,
    rays: ApertureRays | None = None,
) -> np.ndarray:
    """Defocus a deep frame through ``bank``: premultiplied RGBA (H, W, 4); ``holdout`` holds out what lies
    behind it (:mod:`rays_vfx.renderer.holdout`). Traced visibility (``settings.visibility``) follows ``rays``
    (None: those of the thin lens whose kernels the bank holds)."""
    cache = cache if cache is not None else SpectrumCache()
    height, width = deep.height, deep.width
    pixel, rgba, depth = slice_volumes(deep, bank.step_diopters)
    index, fraction = assign_intervals(1.0 / depth, bank.diopters)
    count = interval_count(bank.diopters)
    samples = sort_samples(pixel, depth, index, fraction, rgba, count, height, width)
    bounds, pixel, fraction, contribution = samples.bounds, samples.pixel, samples.fraction, samples.contribution
    planes, margins = interval_planes(bank), interval_margins(bank, settings.fill_occluded)
    whole = (slice(0, height), slice(0, width))
    nearer_transmittance = np.ones((height, width), dtype=np.float32)  # unblurred, of the intervals already done
    seen = np.full((height, width), np.iinfo(np.int32).max, np.int32)  # interval of each pixel's farthest sample so far
    farthest = samples.farthest
    empty_reach = continuing_empty_intervals(bank)
    out = np.zeros((height, width, 4), dtype=np.float32)
    passing = np.ones((height, width), dtype=np.float32)  # blurred transmittance, for front-to-back compositing
    uncovered = np.ones((height, width), np.float32) if holdout is not None else None
    passing_moments = frame_moments(height, width, 1) if settings.aperture_moments else None
    lights = None
    if settings.highlight_rays and settings.highlights and holdout is None:
        lights = HighlightRays(lambda: samples.occluders)
    texture = TextureBudget()

    def gather(i: int) -> Gathered:
        """Interval ``i``'s samples summed into its window (any thread: an interval's own samples only)."""
        first, last = bounds[i], bounds[i + 1]
        where = pixel[first:last]
        rows, cols = _window(where, height, width, margins[i]) if settings.crop else whole
        shape = (rows.stop - rows.start, cols.stop - cols.start)
        layer = np.zeros((*shape, 4), np.float32)
        near_share = np.zeros(shape, np.float32)
        present = np.zeros(shape, np.bool_)
        _accumulate(
            where,
            contribution[first:last],
            fraction[first:last],
            rows.start,
            cols.start,
            width,
            layer,
            near_share,
            present,
        )
        share = highlight_share(layer) if settings.highlights else None
        return (rows, cols), layer, near_share, present, share

    nonempty = [i for i in range(count - 1, -1, -1) if bounds[i] < bounds[i + 1]]
    gathered = side_by_side(((i, functools.partial(gather, i), 1) for i in nonempty), GATHERED_AHEAD, GATHERED_AHEAD)

    def prepared() -> Iterator[tuple[tuple[int, tuple[slice, slice]], Callable[[], Blurred], int]]:
        """Each interval's layer, near to far, gathered ahead on any core and prepared in order (what draws on
        the frame's budgets, and the unblurred transmittance the next one's known share reads)."""
        for i, ((rows, cols), layer, near_share, present, share) in gathered:
            shape = layer.shape[:2]
            known = None
            if settings.fill_occluded:
                known = _known(
                    present,
                    nearer_transmittance,
                    seen,
                    farthest,
                    i,
                    empty_reach,
                    layer,
                    near_share,
                    rows.start,
                    cols.start,
                )
            defer = (
                None
                if lights is None
                else functools.partial(
                    lights.defer, top=rows.start, left=cols.start, interval=i, planes=planes[i], bank=bank
                )
            )
            blur = IntervalBlur(bank, *planes[i], settings, cache, frame_edges((rows, cols), height, width))
            rest = blur_interval(
                layer, near_share, known, blur, share, passing_moments is not None, defer, texture, holes_now=True
            )
            nearer_transmittance[rows, cols] *= 1 - layer[..., 3]  # (the layer as filled, before its blur)
            yield (i, (rows, cols)), rest, shape[0] * shape[1]

    for (i, region), (blurred, moments) in side_by_side(prepared(), INTERVALS_AHEAD, ahead_pixels(height, width)):
        held = None
        if holdout is not None:
            held = transmittance(holdout, interval_depth_m(bank.diopters, *planes[i]), region)
        if moments is not None:
            under_moments(blurred, moments, out, passing, passing_moments, region, held, uncovered)
            continue
        if passing_moments is not None:  # a layer the same for every ray: the transmittance's moments dimmed
            attenuate_moments(passing_moments, blurred[..., 3], region)
        _under(blurred, out, passing, region[0].start, region[1].start, held, uncovered)
    if settings.visibility == "traced":
        traced_rays = rays if rays is not None else aperture_rays(bank, settings.trace_rays)
        traced_near_edges(out, samples, bank, traced_rays, lights.lit if lights is not None else set())
    if lights is not None:
        lights.scatter(out, bank)
    if samples.passed.max() <= 1e-5:  # the in-focus composite is opaque everywhere
        if uncovered is None:
            normalise_coverage(out)
        else:
            normalise_held(out, uncovered)
    return out


def traced_near_edges(
    out: np.ndarray, samples: SortedSamples, bank: DpsfBank, rays: ApertureRays | None, lit: set[int]
) -> None:
    """Replace the per-interval result ``out`` (H, W, 4, highlights traced apart not yet in) by the one traced with
    ``rays`` (:mod:`rays_vfx.renderer.traced`; None: nothing is blurred) where an edge makes visibility uncertain,
    in place; the ``lit`` intervals' highlights are traced apart. Logs the rays a pixel and the share traced."""
    start = time.perf_counter()
    surfaces = Surfaces(samples.occluders, samples.group_rgba, samples.group_diopters)
    planes = np.array(interval_planes(bank))
    middles = 0.5 * (bank.diopters[planes[:, 0]] + bank.diopters[planes[:, 1]])
    gap = max(2, round(edge_gap_diopters(bank) / max(bank.step_diopters, 1e-12)))
    weight = traced_region(surfaces, bank, middles, gap) if rays is not None else None
    pixels = np.flatnonzero(weight) if weight is not None else np.zeros(0, np.int64)
    region_s = time.perf_counter() - start
    if pixels.size:
        traced = trace(surfaces, rays, pixels, colourless_groups(surfaces, lit))
        flat = out.reshape(-1, 4)
        fast = flat[pixels]
        # what the rays found nothing for where the per-interval blur filled an unrecorded surface
        missing = np.maximum(fast[:, 3] - traced[:, 3], 0) / np.maximum(fast[:, 3], EPS)
        traced += fast * missing[:, None]
        w = weight.ravel()[pixels][:, None]
        flat[pixels] = w * traced + (1 - w) * fast
    share = pixels.size / max(out.shape[0] * out.shape[1], 1)
    log.info(
        "traced visibility: %d rays a pixel over %.1f %% of the frame in %.2f s (region %.2f s, tracing %.2f s)",
        rays.count if rays else 0,
        100 * share,
        time.perf_counter() - start,
        region_s,
        time.perf_counter() - start - region_s,
    )


@compiled_pass(
    "(b1[:, ::1], f4[:, ::1], i4[:, ::1], i4[:, ::1], i4, i4, i4, f4[:, :, ::1], f4[:, ::1], i8, i8, "
    "f4[:, ::1], i8, i8)",
)
def _known_kernel(
    present, nearer, seen, farthest, interval, reach, empty_reach, layer, near, top, left, known, row0, row1
):  # noqa: E501  # pragma: no cover
    unknown = 0
    for y in range(row0, row1):
        for x in range(known.shape[1]):
            value = nearer[top + y, left + x]
            ahead = seen[top + y, left + x] - interval  # intervals to the surface right in front (> 0)
            if present[y, x]:
                if 0 < ahead <= reach:  # hidden by a surface that goes on in here: seen as much as a flat image
                    for c in range(4):
                        layer[y, x, c] *= value
                    near[y, x] *= value
                else:
                    value = np.float32(1.0)
                seen[top + y, left + x] = interval
            elif farthest[top + y, left + x] < interval and not 0 < ahead <= empty_reach:
                value = np.float32(1.0)  # recorded farther back and no surface going on into here: empty
            known[y, x] = value
            if value < np.float32(1.0):
                unknown += 1
    return unknown


def _known(present, nearer, seen, farthest, interval: int, empty_reach: int, layer, near, top: int, left: int):
    """Per pixel of a window at (top, left): how much of this interval's layer a view of the pixel shows; None
    where that is 1 throughout. It is 1 where the pixel has samples here, and where it has none here but some
    farther back (``farthest``: the interval of each pixel's farthest sample), as the image then recorded
    what lies behind its nearer surfaces; elsewhere it is the unblurred transmittance ``nearer`` of the nearer
    intervals, the share a flat image could have shown, and the fill supplies the rest.

    A surface right in front (``seen``: the interval of each pixel's farthest sample so far, int32 max: none;
    updated) that goes on into this interval beside the pixel changes both: samples right behind it
    (:data:`CONTINUING_INTERVALS`) are weighted like a flat image's (in place, in ``layer`` and ``near``), so
    what it hides stays hidden and the fill continues the surface instead of showing them through its blurred
    edge as a bright seam; and a pixel with nothing here behind a surface at most ``empty_reach`` intervals
    nearer (:func:`continuing_empty_intervals`) is filled, so a tilted surface's parts in neighbouring
    intervals meet without a dark seam. Farther in front, nothing recorded is nothing there: a sharp subject
    is not extended past its silhouette behind a blurred fence."""
    known = np.empty(present.shape, np.float32)
    unknown = sum(
        by_rows(
            _known_kernel,
            known.shape[0],
            known.size,
            present,
            nearer,
            seen,
            farthest,
            np.int32(interval),
            np.int32(CONTINUING_INTERVALS),
            np.int32(empty_reach),
            layer,
            near,
            top,
            left,
            known,
        )
    )
    return known if unknown else None


def continuing_empty_intervals(bank: DpsfBank) -> int:
    """:data:`CONTINUING_EMPTY_PX` in plane steps of ``bank`` (at least one): the blur radius's change per step
    estimated as the widest kernel's radius over its distance from focus in steps."""
    step_px = bank.radius_px_per_diopter * bank.step_diopters
    return min(max(1, round(CONTINUING_EMPTY_PX / step_px)), len(bank.diopters)) if step_px > 0 else 1


@compiled_pass("(f4[:, :, ::1], f4[:, :, ::1], f4[:, ::1], i8, i8, f4[:, ::1], f4[:, ::1], i8, i8)")
def _under_kernel(blurred, out, transmittance, top, left, held, uncovered, row0, row1):  # pragma: no cover
    scaled = held.shape[0] > 0
    for y in range(row0, row1):
        for x in range(blurred.shape[1]):
            t = transmittance[top + y, left + x]
            if scaled:
                t_held = t * held[y, x]
                uncovered[top + y, left + x] *= np.float32(1.0) - blurred[y, x, 3]
            else:
                t_held = t
            for c in range(4):
                out[top + y, left + x, c] += t_held * blurred[y, x, c]
            transmittance[top + y, left + x] = t * (np.float32(1.0) - blurred[y, x, 3])


def _under(blurred, out, transmittance, top: int, left: int, held=None, uncovered=None) -> None:
    """Front to back, in place over a window at (top, left): out += T·held·blurred (``held``: a holdout's
    transmittance over the window, None: 1), then T ·= 1 − blurred.a (the blurred transmittance so far; and
    ``uncovered``, the coverage left without the holdout, alike)."""
    none = np.ones((0, 0), np.float32)
    held, uncovered = (none if held is None else held), (none if uncovered is None else uncovered)
    rows = blurred.shape[0]
    by_rows(_under_kernel, rows, rows * blurred.shape[1], blurred, out, transmittance, top, left, held, uncovered)


class SortedSamples(NamedTuple):
    """A frame's samples by interval, then pixel, then depth (front to back): interval i's are
    [bounds[i], bounds[i + 1]), with their ``pixel`` and ``fraction`` toward the interval's near plane, and their
    ``contribution``, the sample's premultiplied RGBA times the transmittance of the samples in front of it in its
    own (interval, pixel) group; each pixel's transmittance through all its samples (``passed``, float64) and the
    interval of its farthest sample (``farthest``, (H, W), int32 max where it has none); the ``occluders``
    that traced rays meet, and each of their (interval, pixel) groups' premultiplied ``group_rgba`` and
    coverage-weighted mean inverse depth ``group_diopters``."""

    bounds: np.ndarray
    pixel: np.ndarray
    fraction: np.ndarray
    contribution: np.ndarray
    passed: np.ndarray
    farthest: np.ndarray
    occluders: Occluders
    group_rgba: np.ndarray
    group_diopters: np.ndarray


def sort_samples(pixel, depth, index, fraction, rgba, count: int, height: int, width: int) -> SortedSamples:
    """:class:`SortedSamples` of samples at row-major ``pixel`` of an (height, width) frame, in ``depth``, in
    interval ``index`` with ``fraction``, premultiplied ``rgba`` (N, 4), in one compiled pass over them in pixel
    order (and a sort by pixel first where they do not come in that order, as a frame is read)."""
    n, pixels = pixel.size, height * width
    bounds, pixel_out = np.empty(count + 1, np.int64), np.empty(n, np.int64)
    fraction_out, contribution = np.empty(n, np.float32), np.empty((n, 4), np.float32)
    passed, farthest = np.ones(pixels, np.float64), np.full(pixels, np.iinfo(np.int32).max, np.int32)
    groups_before = np.zeros(pixels + 1, np.int64)
    group_interval, group_alpha = np.empty(n, np.int32), np.empty(n, np.float32)
    boxes = np.zeros((count, 4), np.int64)
    group_rgba, group_diopters = np.zeros((n, 4), np.float32), np.zeros(n, np.float32)
    arrays = (
        pixel.astype(np.int64, copy=False),
        depth.astype(np.float32, copy=False),
        index.astype(np.int32, copy=False),
        fraction.astype(np.float32, copy=False),
        np.ascontiguousarray(rgba, dtype=np.float32),
    )
    groups = _sort_kernel(
        *arrays,
        width,
        bounds,
        pixel_out,
        fraction_out,
        contribution,
        passed,
        farthest,
        groups_before,
        group_interval,
        group_alpha,
        group_rgba,
        group_diopters,
        boxes,
    )
    occluders = Occluders((height, width), groups_before, group_interval[:groups], group_alpha[:groups], boxes)
    return SortedSamples(
        bounds,
        pixel_out,
        fraction_out,
        contribution,
        passed,
        farthest.reshape(height, width),
        occluders,
        group_rgba[:groups],
        group_diopters[:groups],
    )


@compiled_pass(
    "(i8[::1], f4[::1], i4[::1], f4[::1], f4[:, ::1], i8, i8[::1], i8[::1], f4[::1], f4[:, ::1], f8[::1], i4[::1], "
    "i8[::1], i4[::1], f4[::1], f4[:, ::1], f4[::1], i8[:, ::1])"
)
def _sort_kernel(
    pixel,
    depth,
    index,
    fraction,
    rgba,
    width,
    bounds,
    pixel_out,
    fraction_out,
    contribution,
    passed,
    farthest,
    groups_before,
    group_interval,
    group_alpha,
    group_rgba,
    group_diopters,
    boxes,
):  # pragma: no cover
    n = pixel.size
    by_pixel = np.arange(n)
    group_weight = np.zeros(n, np.float32)
    in_order = True  # a frame as read: its samples in row-major pixel order already
    for j in range(1, n):
        if pixel[j] < pixel[j - 1]:
            in_order = False
            break
    if not in_order:  # counting sort by pixel
        start = np.zeros(passed.size + 1, np.int64)
        for j in range(n):
            start[pixel[j] + 1] += 1
        for p in range(passed.size):
            start[p + 1] += start[p]
        for j in range(n):
            by_pixel[start[pixel[j]]] = j
            start[pixel[j]] += 1
    # front to back within each pixel (insertion sort: a pixel holds a few samples)
    first = 0
    for a in range(1, n):
        current = by_pixel[a]
        if pixel[current] != pixel[by_pixel[a - 1]]:
            first = a
            continue
        b = a - 1
        while b >= first and depth[by_pixel[b]] > depth[current]:
            by_pixel[b + 1] = by_pixel[b]
            b -= 1
        by_pixel[b + 1] = current
    # where each interval's samples start (a stable counting sort by interval: within an interval, pixels stay
    # in order and each front to back)
    bounds[:] = 0
    for j in range(n):
        bounds[index[j] + 1] += 1
    for k in range(bounds.size - 1):
        bounds[k + 1] += bounds[k]
    slot = bounds[:-1].copy()
    # in pixel order, front to back: an (interval, pixel) group's samples come one after another
    groups, transmit = 0, np.float32(1.0)
    for m in range(n):
        j = by_pixel[m]
        p, k = pixel[j], index[j]
        if m == 0 or p != pixel[by_pixel[m - 1]] or k != index[by_pixel[m - 1]]:  # a new group
            transmit = np.float32(1.0)  # nothing of it in front yet
            group_interval[groups], group_alpha[groups] = k, np.float32(0.0)
            groups_before[p + 1] += 1
            groups += 1
            farthest[p] = min(farthest[p], k)
            y, x, box = p // width, p % width, boxes[k]
            if box[1] <= box[0]:
                box[0], box[1], box[2], box[3] = y, y + 1, x, x + 1
            else:
                box[0], box[1] = min(box[0], y), max(box[1], y + 1)
                box[2], box[3] = min(box[2], x), max(box[3], x + 1)
        to = slot[k]
        slot[k] += 1
        alpha = min(max(rgba[j, 3], np.float32(0.0)), np.float32(_ALPHA_MAX))
        pixel_out[to], fraction_out[to] = p, fraction[j]
        for c in range(4):
            contribution[to, c] = rgba[j, c] * transmit
        group_alpha[groups - 1] += contribution[to, 3]
        for c in range(4):
            group_rgba[groups - 1, c] += contribution[to, c]
        weight = max(contribution[to, 3], np.float32(1e-6))  # (a sample of no coverage still has a depth)
        group_weight[groups - 1] += weight
        group_diopters[groups - 1] += weight / depth[j]
        transmit *= np.float32(1.0) - alpha
        passed[p] *= np.float64(1.0) - np.float64(alpha)
    for g in range(groups):
        group_diopters[g] /= group_weight[g]  # (the coverage-weighted mean)
        group_alpha[g] = min(group_alpha[g], np.float32(1.0))
    for p in range(passed.size):
        groups_before[p + 1] += groups_before[p]
    return groups


@compiled_pass("(i8[::1], f4[:, ::1], f4[::1], i8, i8, i8, f4[:, :, ::1], f4[:, ::1], b1[:, ::1])")
def _accumulate_kernel(where, values, fraction, top, left, width, layer, near, present):  # pragma: no cover
    for m in range(where.size):
        y = where[m] // width - top
        x = where[m] % width - left
        for c in range(4):
            layer[y, x, c] += values[m, c]
        near[y, x] += values[m, 3] * fraction[m]
        present[y, x] = True


def _accumulate(where, values, fraction, top, left, width, layer, near, present) -> None:
    """An interval's samples summed into its window: premultiplied RGBA, the near plane's share of coverage, and
    which pixels have samples."""
    _accumulate_kernel(
        where.astype(np.int64, copy=False),
        values,
        fraction.astype(np.float32, copy=False),
        top,
        left,
        width,
        layer,
        near,
        present,
    )
