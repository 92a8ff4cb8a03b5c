"""Layered defocus: split by depth plane, extend each plane under nearer ones, blur, composite far to near.

The occlusion problem. A pinhole frame shows each pixel's nearest surface only. Through a real aperture a
blurred foreground edge is partly transparent, and the lens sees the background *behind* it: content the
sharp frame never recorded. A plain back-to-front "over" of blurred layers then lets black (empty layer) show
through the foreground's soft edge, and a surface split between two planes occludes itself (dark bands).

What this renderer does (in the spirit of Kraus & Strengert 2007, "Depth-of-Field Rendering by Pyramidal Image
Processing"):

1. Each depth interval's layer is the premultiplied RGBA of its pixels, split linearly between its two planes
   (see :mod:`rays_vfx.renderer.planes`).
2. The part of each pixel claimed by *nearer* planes is unknown for plane i. Where a thin occluder (a fence
   bar, a wire) hides it, it is filled with the plane's own repeating texture, or interpolated across the
   occluder where the plane's surface lies on both sides (:func:`~rays_vfx.renderer.holes.fill_thin_holes`); the
   rest is filled by a pull-push pyramid (normalised convolution at every scale) from the pixels where plane i
   is known to be present or absent, so the plane's colour *and coverage* continue under the occluder as far as
   its neighbourhood suggests.
3. The filled layer is convolved with the plane's DPSF and composited over the result so far, far to near, to
   first order across the aperture: a blurred edge hides what lies behind it from one side of the lens only
   (:mod:`rays_vfx.renderer.visibility`).
4. Where the input is opaque everywhere the result is divided by its accumulated coverage: the fill's small
   coverage deficits (where it had little to go on) do not darken the frame.

The cores share a frame's intervals (:func:`rays_vfx.compute.threads.side_by_side`): each interval is taken from the
frame and what draws on the frame's budgets is decided in interval order, its fill, split and blur run on
whichever core is free, and the results are composited in order, so the frame is the same to the bit however
the work falls (1080p at 50 mm: 0.77 s a frame; one interval at a time, its rows shared, takes 0.97 s).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from rays_vfx import params
from rays_vfx.compute.fft import next_smooth_size
from rays_vfx.compute.passes import EPS
from rays_vfx.compute.threads import side_by_side
from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.renderer.convolve import (
    DIRECT_MAX_RADIUS_PX,
    SpectrumCache,
    convolve_direct,
    convolve_fft_sets,
    pad_edges,
    reduced_kernel,
    rgba_kernel,
)
from rays_vfx.renderer.edges import EdgeSplit, add_far_fragments, split_edges
from rays_vfx.renderer.fill import pull_push_fill
from rays_vfx.renderer.highlights import (
    HighlightRays,
    Highlights,
    Occluders,
    add_highlights,
    highlight_share,
    restore_highlights,
    take_highlights,
)
from rays_vfx.renderer.holdout import Holdout, interval_depth_m, normalise_held, over_held, transmittance
from rays_vfx.renderer.holes import BRIDGE_REACH_PX, TextureBudget, TextureFill, fill_thin_holes, plan_texture
from rays_vfx.renderer.layers import extract_interval, interval_boxes, normalise_coverage, over_in_place, split_layer
from rays_vfx.renderer.planes import assign_intervals, interval_count, inverse_depth
from rays_vfx.renderer.resample import enlarge, reduce_area
from rays_vfx.renderer.visibility import (
    MOMENT_GRID_PX,
    MOMENT_MIN_RADIUS_PX,
    Moments,
    attenuate_moments,
    frame_moments,
    layer_moments,
    moment_kernel_sets,
    over_moments,
)

#: Smallest kernel radius kept when a wide kernel is applied at reduced resolution (perf_limits.md §2b: 8 px keeps
#: the reduced path within about 1e-3 relative RMS of full resolution).
REDUCED_MIN_RADIUS_PX = 4
#: Windows start and end on this grid: 2 pull-push levels at the largest reduction (8).
WINDOW_ALIGN_PX = 32


@dataclass(frozen=True)
class RenderSettings:
    """How to render. ``naive`` is the reference path: every plane full-frame through one FFT size."""

    fill_occluded: bool = True
    #: Blur HDR highlights apart (:mod:`rays_vfx.renderer.highlights`).
    highlights: bool = True
    #: Split anti-aliased edge pixels into their two surfaces (:mod:`rays_vfx.renderer.edges`).
    split_edges: bool = True
    crop: bool = True
    direct_max_radius_px: int = DIRECT_MAX_RADIUS_PX
    #: Wide kernels are applied at 1/2, 1/4 or 1/8 resolution, keeping at least this radius there (0: never).
    reduced_min_radius_px: int = REDUCED_MIN_RADIUS_PX
    #: Largest reduction (area-averaging moves a point by up to (factor − 1)/2 pixels).
    max_reduction: int = 8
    #: Composite to first order in the aperture (:mod:`rays_vfx.renderer.visibility`).
    aperture_moments: bool = True
    #: Trace HDR highlights' rays through the nearer layers (:class:`~rays_vfx.renderer.highlights.HighlightRays`;
    #: not with a holdout, whose highlights blur with their layers).
    highlight_rays: bool = True
    #: Visibility through the aperture for deep input: per-interval blur ("fast") or each pixel's rays traced
    #: through the samples near depth edges ("traced", :mod:`rays_vfx.renderer.traced`), with ``trace_rays`` rays.
    visibility: str = params.default("visibility")
    trace_rays: int = params.default("trace_rays")

    @classmethod
    def naive(cls, *, fill_occluded: bool = True) -> RenderSettings:
        return cls(fill_occluded=fill_occluded, crop=False, direct_max_radius_px=-1, reduced_min_radius_px=0)

    def reduction(self, radius_px: int) -> int:
        """Resolution reduction for a kernel of ``radius_px``: the largest power of two up to ``max_reduction``
        leaving at least ``reduced_min_radius_px`` at the reduced resolution."""
        factor = 1
        while (
            self.reduced_min_radius_px
            and factor < self.max_reduction
            and radius_px / (2 * factor) >= self.reduced_min_radius_px
        ):
            factor *= 2
        return factor


def window(box: tuple[slice, slice], margin: int, height: int, width: int) -> tuple[slice, slice]:
    """``box`` grown by ``margin`` and then out to multiples of :data:`WINDOW_ALIGN_PX` (clipped to the frame).

    Aligning every window to one grid makes the pull-push pyramid's 2×2 blocks and the reduced-resolution blocks
    fall where they would over the whole frame, so a window's fill does not depend on where its bounding box
    happens to start (unaligned windows left one-pixel lines at interval boundaries: −1.2 dB against Cycles on
    the deep check scene, tests/truth/deep_check.py)."""
    rows, cols = box
    grid = WINDOW_ALIGN_PX
    return (
        slice(max((rows.start - margin) // grid * grid, 0), min(-(-(rows.stop + margin) // grid) * grid, height)),
        slice(max((cols.start - margin) // grid * grid, 0), min(-(-(cols.stop + margin) // grid) * grid, width)),
    )


#: The compiled passes in the order a frame first calls them ("module:function"; rays_vfx.compute.passes.compiling_ahead
#: compiles them ahead from the last).
FRAME_CALL_ORDER = tuple(
    f"rays_vfx.renderer.{name}"
    for name in (
        "highlights:_share",
        "planes:_assign",
        "layers:_row_extents",
        "layers:_extract",
        "edges:_add",
        "highlights:_count",
        "highlights:_take",
        "fill:_pull_known_rows",
        "fill:_pull_values_rows",
        "fill:_push_rows",
        "layers:_split",
        "convolve:_pad_planar",
        "convolve:_multiply_add",
        "highlights:_scatter",
        "visibility:_over",
        "holes:_bridge_rows",
        "holes:_surround_rows",
        "layers:_over",
        "highlights:_trace",
        "highlights:_scatter_passed",
        "layers:_normalise",
    )
)
#: A blurred interval: the layer and its aperture moments (None: a layer the same for every ray).
Blurred = tuple[np.ndarray, Moments | None]
#: Intervals blurred ahead of the one being composited, one per core at a time (compiled.side_by_side), and the
#: most window pixels they may hold: a frame's worth, and at least :data:`AHEAD_LEAST_PX`. Intervals differ in
#: cost, so a core that finishes a small one takes the next instead of waiting (1080p, 50 mm: 2 ahead 0.81 s a
#: frame, 6 0.72-0.77 s, 12 0.74 s), while a frame's worth of windows in flight keeps a 4K frame's working set
#: within io.limits.WORKING_SET_FACTOR (two: 2.0 GiB, one: 1.7 GiB, one interval at a time 1.5 GiB, at the same
#: speed); a small frame's background interval alone may hold most of a frame's worth, leaving the other core
#: idle until it is done (960×540: 0.19 s a frame with a 1080p frame's worth ahead, 0.21 s with its own).
INTERVALS_AHEAD = 12
FRAMES_AHEAD = 1
AHEAD_LEAST_PX = 1920 * 1080


def ahead_pixels(height: int, width: int) -> int:
    """The most window pixels intervals blurred ahead may hold in a (height, width) frame."""
    return max(FRAMES_AHEAD * height * width, AHEAD_LEAST_PX)


#: Largest depth discontinuity (diopters) left unsplit where a plane step is wider (small frames).
EDGE_GAP_DIOPTERS = 0.03


def edge_gap_diopters(bank: DpsfBank) -> float:
    """The depth discontinuity (diopters) across which edge pixels are split: a plane step (1.5 px of blur by
    default), or :data:`EDGE_GAP_DIOPTERS` where a step is wider. On the truth suite 0.03 D beats a whole step
    of 0.1-0.24 D by up to 0.5 dB, an eighth of a step loses up to 0.8 dB."""
    return min(bank.step_diopters or EDGE_GAP_DIOPTERS, EDGE_GAP_DIOPTERS)


def frame_edge_split(rgba: np.ndarray, depth_m: np.ndarray, bank: DpsfBank) -> EdgeSplit | None:
    """The edge pixels of a frame split for ``bank`` (:mod:`rays_vfx.renderer.edges`)."""
    return split_edges(rgba, depth_m, edge_gap_diopters(bank), bank.focus_diopters)


def interval_planes(bank: DpsfBank) -> list[tuple[int, int]]:
    """(far plane, near plane) of each depth interval (one interval on itself for a single plane)."""
    last = len(bank.diopters) - 1
    return [(i, min(i + 1, last)) for i in range(interval_count(bank.diopters))]


def interval_margins(bank: DpsfBank, fill_occluded: bool) -> list[int]:
    """How far each interval's window reaches past its own pixels (px): twice its blur radius (its blurred
    light and the fill that light comes from) plus, when filling, the widest blur of any nearer interval (how
    far a nearer edge turns see-through)."""
    radii = [max(bank.radius_px(lo), bank.radius_px(hi)) for lo, hi in interval_planes(bank)]
    return [2 * r + (max(radii[i + 1 :], default=0) if fill_occluded else 0) for i, r in enumerate(radii)]


def frame_edges(region: tuple[slice, slice], height: int, width: int) -> tuple[bool, bool, bool, bool]:
    """Which of the (top, bottom, left, right) sides of ``region`` lie on the frame border."""
    rows, cols = region
    return (rows.start == 0, rows.stop == height, cols.start == 0, cols.stop == width)


def _windows(
    boxes: list[tuple[slice, slice] | None], shape: tuple[int, int], margins: list[int], crop: bool
) -> list[tuple[slice, slice] | None]:
    """Per interval: the :func:`window` around its box in a ``shape`` frame, the whole frame if not ``crop``, or
    None if the interval is empty (its box None)."""
    height, width = shape
    whole = (slice(0, height), slice(0, width))
    return [
        None if box is None else window(box, margin, height, width) if crop else whole
        for box, margin in zip(boxes, margins, strict=True)
    ]


def defocus(
    rgba: np.ndarray,
    depth_m: np.ndarray,
    bank: DpsfBank,
    settings: RenderSettings = RenderSettings(),  # noqa: B008 (frozen dataclass)
    cache: SpectrumCache | None = None,
    share: np.ndarray | None = None,
    holdout: Holdout | None = None,
    split: EdgeSplit | None = None,
) -> np.ndarray:
    """Defocus premultiplied ``rgba`` (H, W, 4) with planar ``depth_m`` (H, W; inf = far) through ``bank``.
    ``share`` is each pixel's highlight share and ``split`` its split edge pixels; by default ``rgba``'s own
    (an AOV stack gets the beauty's). ``holdout`` holds out what lies behind it (:mod:`rays_vfx.renderer.holdout`)."""
    cache = cache if cache is not None else SpectrumCache()
    share = (share if share is not None else highlight_share(rgba)) if settings.highlights else None
    opaque = rgba[..., 3].min() >= 1 - EPS
    if settings.split_edges and split is None:
        split = frame_edge_split(rgba, depth_m, bank)
    if not settings.split_edges:
        split = None
    if split is not None and share is not None:
        share = split.with_far_highlights(share)
    if split is not None:  # each edge pixel: its near fragment in place, its far one added to its own interval
        near, far = split.fragments(rgba)
        rgba, depth_m = rgba.copy(), depth_m.copy()
        rgba.reshape(-1, 4)[split.pixels], depth_m.reshape(-1)[split.pixels] = near, split.near_m
        far_index, far_fraction = assign_intervals(inverse_depth(split.far_m), bank.diopters)
    height, width = depth_m.shape
    diopters = inverse_depth(depth_m)
    planes = bank.diopters
    index, fraction = assign_intervals(diopters, planes)
    count = interval_count(planes)
    boxes = interval_boxes(index, count)
    bounds = interval_planes(bank)
    reach = bank.max_radius_px
    shared_shape = (next_smooth_size(height + 2 * reach), next_smooth_size(width + 2 * reach))
    margins = interval_margins(bank, settings.fill_occluded)
    out = np.zeros((height, width, 4), dtype=np.float32)
    uncovered = np.ones((height, width), np.float32) if holdout is not None else None
    out_moments = frame_moments(height, width, 4) if settings.aperture_moments else None
    rays = None
    if settings.highlight_rays and share is not None and holdout is None:
        rays = HighlightRays(functools.partial(Occluders.flat, index, rgba[..., 3], boxes))
    texture = TextureBudget()

    def prepared() -> Iterator[tuple[tuple[int, tuple[slice, slice]], Callable[[], Blurred], int]]:
        """Each interval's layer, taken and prepared in order (what draws on the frame's budgets)."""
        for i, window in enumerate(_windows(boxes, (height, width), margins, settings.crop)):
            if window is None:
                continue
            rows, cols = window
            lo, hi = bounds[i]
            layer, near_share, known = extract_interval(rgba, index, fraction, i, window, settings.fill_occluded)
            if split is not None:
                add_far_fragments(layer, near_share, known, split, far, far_index, far_fraction, i, window)
            window_share = None if share is None else np.ascontiguousarray(share[rows, cols])
            defer = (
                None
                if rays is None
                else functools.partial(
                    rays.defer, top=rows.start, left=cols.start, interval=i, planes=(lo, hi), bank=bank
                )
            )
            blur = IntervalBlur(
                bank,
                lo,
                hi,
                settings,
                cache,
                frame_edges(window, height, width),
                None if settings.crop else shared_shape,
            )
            rest = blur_interval(layer, near_share, known, blur, window_share, out_moments is not None, defer, texture)
            yield (i, window), rest, layer.shape[0] * layer.shape[1]

    empty = True
    for (i, window), (blurred, moments) in side_by_side(prepared(), INTERVALS_AHEAD, ahead_pixels(height, width)):
        rows, cols = window
        lo, hi = bounds[i]
        held = None if holdout is None else transmittance(holdout, interval_depth_m(bank.diopters, lo, hi), window)
        if out_moments is not None and moments is not None:
            over_moments(blurred, moments, out, out_moments, window, held, uncovered)
            empty = False
            continue
        if out_moments is not None:  # a layer the same for every ray: plain "over", the moments behind it dimmed
            attenuate_moments(out_moments, blurred[..., 3], window)
        if held is not None:
            over_held(blurred, held, out, uncovered, window, first=empty)
        elif empty:  # nothing behind yet: the first layer is the result so far
            out[rows, cols] = blurred
        else:
            over_in_place(blurred, out, window)
        empty = False
    if rays is not None:
        rays.scatter(out, bank)
    if opaque:
        if uncovered is None:
            normalise_coverage(out)
        else:
            normalise_held(out, uncovered)
    return out


@dataclass(frozen=True)
class IntervalBlur:
    """What a depth interval's blur works with besides its layer: planes ``lo`` (far) and ``hi`` (near) of
    ``bank``, the frame's settings and spectrum cache, which of its window's (top, bottom, left, right) sides lie
    on the frame border, and the FFT size its transforms are padded to at full resolution (None: their own)."""

    bank: DpsfBank
    lo: int
    hi: int
    settings: RenderSettings
    cache: SpectrumCache
    edges: tuple[bool, bool, bool, bool]
    pad_to: tuple[int, int] | None = None


def blur_interval(
    layer: np.ndarray,
    near_share: np.ndarray,
    known: np.ndarray | None,
    interval: IntervalBlur,
    share: np.ndarray | None = None,
    moments: bool = False,
    defer: Callable[[Highlights], bool] | None = None,
    texture: TextureBudget | None = None,
    holes_now: bool = False,
) -> Callable[[], Blurred]:
    """Fill, split and blur one depth interval's layer (H, W, 4): ``near_share`` is the coverage going to the
    near plane (t·A), ``known`` the share of each pixel known for this interval (None: no fill), ``share`` each
    pixel's highlight share (:mod:`rays_vfx.renderer.highlights`; None: none). Wide kernels run at reduced
    resolution. Highlights of wide kernels go to ``defer`` (it returns whether it takes them) to be traced apart.
    Thin holes in sharp layers get the layer's repeating texture while the frame's ``texture`` budget lasts
    (None: they are only bridged), filled with the rest or, if ``holes_now``, now (for a caller that reads the
    layer as filled before its blur runs). What draws on those budgets is done now (in interval order); returns
    the rest, to run on any thread: it gives the blurred layer at the layer's resolution and, if ``moments`` and
    the kernels are wider than :data:`~rays_vfx.renderer.visibility.MOMENT_MIN_RADIUS_PX`, its aperture moments
    (:mod:`rays_vfx.renderer.visibility`; else None)."""
    bank, lo, hi, settings = interval.bank, interval.lo, interval.hi, interval.settings
    radius = max(bank.radius_px(lo), bank.radius_px(hi))
    # both kernels run at one resolution, so the smaller one decides how far it may drop
    factor = settings.reduction(min(bank.narrow_radius_px(lo), bank.narrow_radius_px(hi)))
    # HDR highlights are never filled under nearer layers, and never blurred at reduced resolution
    fills = factor == 1 and known is not None and bool((known < 1).any())  # (at reduced resolution: below)
    # (traced visibility takes every highlight it can: its rays would sample a light's few pixels noisily)
    traced = defer is not None and (radius > MOMENT_MIN_RADIUS_PX or settings.visibility == "traced")
    highlights = None
    if share is not None and (factor > 1 or fills or traced):
        highlights = take_highlights(layer, near_share, share)
    if highlights is not None and traced and defer(highlights):
        highlights = None
    if highlights is not None and factor == 1 and not fills:  # none taken for a fill: back at once, in place
        restore_highlights(layer, highlights)
        highlights = None
    repeats = plan_texture(known, texture) if fills else None
    if fills and holes_now:
        layer, near_share, known = fill_thin_holes(layer, near_share, known, BRIDGE_REACH_PX, repeats)
    return PreparedLayer(
        layer, near_share, known, interval, moments, highlights, factor, fills, radius, repeats, fills and not holes_now
    ).blur


@dataclass(frozen=True)
class PreparedLayer:
    """A depth interval's layer as :func:`blur_interval` leaves it once what draws on the frame's budgets is
    done: its ``highlights`` taken (None: none, or traced apart), the resolution ``factor`` its kernels (the
    widest ``radius`` px) run at, whether it ``fills`` the unknown share of ``known``, its planned texture fill
    ``repeats``, and whether its thin ``holes`` are still to be filled."""

    layer: np.ndarray
    near_share: np.ndarray
    known: np.ndarray | None
    interval: IntervalBlur
    moments: bool
    highlights: Highlights | None
    factor: int
    fills: bool
    radius: int
    repeats: TextureFill | None
    holes: bool

    @property
    def with_moments(self) -> bool:
        """Whether its aperture moments are wanted (kernels wider than the direct filters' get them)."""
        return self.moments and self.radius > MOMENT_MIN_RADIUS_PX

    def blur(self) -> Blurred:
        """The rest of :func:`blur_interval`, on any thread: fill, split and blur."""
        interval, factor = self.interval, self.factor
        bank, lo, hi, cache = interval.bank, interval.lo, interval.hi, interval.cache
        layer, near_share, highlights = self.filled()
        blurred, at_factor = _convolved(layer, near_share, interval, factor, self.radius, self.with_moments)
        if factor > 1:
            blurred = enlarge(blurred, factor, self.layer.shape[:2])
        if highlights is not None:
            add_highlights(
                blurred,
                highlights,
                [plane_kernel(bank, p, 1, cache) for p in (lo, hi)],
                [(bank.kernel_keys[lo], 1), (bank.kernel_keys[hi], 1)],
                interval.edges,
                cache,
            )
        if not self.with_moments:
            return blurred, None
        return blurred, layer_moments(
            layer,
            near_share,
            bank,
            lo,
            hi,
            factor,
            self.layer.shape[:2],
            interval.edges,
            interval.cache,
            highlights,
            at_factor,
        )

    def filled(self) -> tuple[np.ndarray, np.ndarray, Highlights | None]:
        """(layer, near_share) at 1/``factor`` resolution, their thin holes and the rest of their unknown share
        filled, and the highlights still to blur apart (those taken for a fill at full resolution are back in)."""
        layer, near_share, known, highlights = self.layer, self.near_share, self.known, self.highlights
        edges = self.interval.edges
        if self.holes:  # thin holes in sharp layers bridged first (at full resolution only)
            layer, near_share, known = fill_thin_holes(layer, near_share, known, BRIDGE_REACH_PX, self.repeats)
        fills = self.fills
        if self.factor > 1:  # a wide kernel: fill, split and convolve at 1/factor resolution
            layer, near_share = reduce_area(layer, self.factor, edges), reduce_area(near_share, self.factor, edges)
            known = None if known is None else reduce_area(np.ascontiguousarray(known, np.float32), self.factor, edges)
            fills = known is not None and bool((known < 1).any())
        if fills:  # the rest by the pyramid
            layer, near_share = pull_push_fill([layer, near_share], known)
        if highlights is not None and self.factor == 1:  # filled without them: now they blur with the layer
            restore_highlights(layer, highlights)
            highlights = None
        return layer, near_share, highlights


def plane_kernel(bank: DpsfBank, plane: int, factor: int, cache: SpectrumCache) -> np.ndarray:
    """``bank``'s plane ``plane`` kernel for premultiplied RGBA at 1/``factor`` resolution (kept in ``cache``:
    each interval's planes are met again by its neighbours and the next frames)."""
    return cache.get(
        ("plane kernel", bank.kernel_keys[plane], factor),
        lambda: rgba_kernel(reduced_kernel(bank.kernels[plane], factor)),
    )


def _convolved(
    layer: np.ndarray, near_share: np.ndarray, interval: IntervalBlur, factor: int, radius: int, moments: bool
) -> tuple[np.ndarray, list[np.ndarray] | None]:
    """A filled ``layer`` at 1/``factor`` resolution split between its interval's planes and blurred with their
    kernels (the widest ``radius`` px: direct filtering for small ones, else FFTs), and, where ``moments`` are
    wanted and its transforms can serve them (a reduction of at least the moment grid), its moments'
    convolutions too (None: computed apart)."""
    bank, lo, hi, settings, edges = interval.bank, interval.lo, interval.hi, interval.settings, interval.edges
    keys = [(bank.kernel_keys[lo], factor), (bank.kernel_keys[hi], factor)]
    kernels = [plane_kernel(bank, p, factor, interval.cache) for p in (lo, hi)]
    direct = radius // factor <= settings.direct_max_radius_px
    # direct filtering needs the frame border's edge repeated around the layer: the split writes it there
    margin = max(k.shape[-1] // 2 for k in kernels) if direct else 0
    if lo == hi:
        layers, kernels, keys = [pad_edges(layer, margin, edges)], kernels[:1], keys[:1]
    else:
        layers = list(split_layer(layer, near_share, tuple(margin if side else 0 for side in edges)))
    if direct:
        return convolve_direct(layers, kernels, edges, margin=margin), None
    shared = moments and factor >= MOMENT_GRID_PX
    kernel_sets, key_sets = (
        moment_kernel_sets(bank, (lo, hi)[: len(layers)], factor, interval.cache) if shared else ([], [])
    )
    pad = interval.pad_to if factor == 1 else None
    blurred, *at_factor = convolve_fft_sets(
        layers, [kernels, *kernel_sets], [keys, *key_sets], edges, interval.cache, pad_to=pad
    )
    return blurred, at_factor if shared else None
