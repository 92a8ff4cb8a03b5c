"""A layer's own repeating texture carried into its thin holes (statistics of patch offsets: He & Sun 2012,
"Statistics of Patch Offsets for Image Completion"): the layer's masked self-difference over shifts, its deepest
repeats, and each hole pixel filled from the repeat that best predicts the known pixels around it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rays_vfx.compute.threads import threads
from rays_vfx.renderer.opencv import cv2

#: Hole half-widths (px) filled with a repeating texture, in turn: holes up to 10, 24 and 48 px wide (a fence bar
#: at 480 px across to one at 1920).
TEXTURE_REACHES_PX = (5, 12, 24)


#: Repeats of a texture searched for, in px each way (at least 4 × the hole's half-width): a checker of squares up
#: to 32 px, a weave, a brick course.
REPEAT_REACH_PX = 64


#: How far repeats are searched for (px): at least 4 × the widest hole's half-width.
_REPEAT_SEARCH_PX = max(REPEAT_REACH_PX, 4 * max(TEXTURE_REACHES_PX))


#: How far past its holes a layer's repeats are read (px): the search's reach and a fit window's.
REPEAT_MARGIN_PX = _REPEAT_SEARCH_PX + 2 * max(TEXTURE_REACHES_PX)


#: Candidate repeats tried per hole pixel (the deepest minima of the layer's masked self-difference).
REPEAT_CANDIDATES = 8


#: A repeat is used where its mean squared prediction error in the window is at most this share of what two
#: unrelated pixels of the window differ by (2 × the window's variance).
REPEAT_FIT = 0.05


def continue_texture(
    layer: np.ndarray,
    near_share: np.ndarray,
    known: np.ndarray,
    coverage: np.ndarray,
    reach_px: int,
    repeats: LayerRepeats,
) -> None:
    """Fill the unknown share of pixels of thin holes (at most 2·``reach_px`` wide) with the layer's own
    texture one repeat away, at the ``coverage`` expected of the layer there (1 inside it, a ramp where its
    silhouette lies under the hole, 0: not filled), where the layer repeats (statistics of patch offsets: He &
    Sun 2012, "Statistics of Patch Offsets for Image Completion"): the candidates are the layer's
    :data:`REPEAT_CANDIDATES` deepest repeats at least 2·``reach_px`` + 2 long (``repeats``); each hole pixel
    takes the candidate that best predicts the known pixels within 2·``reach_px`` of it, if it predicts them
    within :data:`REPEAT_FIT` over at least half of them and its source is fully known and present. A check
    edge hidden under a fence bar comes back where the checker puts it, not as a ramp. ``layer``,
    ``near_share`` and ``known`` are written in place (filled pixels become known)."""
    offsets = repeats.difference.repeats(2 * reach_px + 2, REPEAT_CANDIDATES)  # it must carry a pixel out
    targets = coverage > 0
    if not offsets or not targets.any():
        return
    window = 2 * reach_px  # half-width: past the widest thin hole (2·reach_px) on both sides
    rows, cols = window_around(targets, window)
    value, source = repeats.view(rows, cols)
    size = (2 * window + 1,) * 2
    box = lambda a: cv2.boxFilter(a, -1, size, normalize=False, borderType=cv2.BORDER_CONSTANT)  # noqa: E731
    count = np.maximum(box(source), 1)
    mean = box(source * value) / count
    spread = 2 * np.maximum(box(source * value * value) / count - mean * mean, 0)
    best = np.full(value.shape, np.inf, np.float32)
    choice = np.full(value.shape, -1, np.int64)
    targets = targets[rows, cols]
    for k, (dy, dx) in enumerate(offsets):
        other, other_source = repeats.view(rows, cols, dy, dx)
        both = source * other_source
        overlap = box(both)
        error = box(both * (value - other) ** 2) / np.maximum(overlap, 1)
        fits = (error <= REPEAT_FIT * spread) & (overlap >= 0.5 * count)
        usable = targets & (other_source > 0) & (error < best) & fits
        best[usable], choice[usable] = error[usable], k
    ys, xs = np.nonzero(choice >= 0)
    if ys.size == 0:
        return
    dy, dx = np.asarray(offsets)[choice[ys, xs]].T
    ys, xs = ys + rows.start, xs + cols.start
    unknown = ((1 - known[ys, xs]) * coverage[ys, xs])[:, None]
    layer[ys, xs] += unknown * layer[ys + dy, xs + dx]
    near_share[ys, xs] += unknown[:, 0] * near_share[ys + dy, xs + dx]
    known[ys, xs] = 1


@dataclass(frozen=True)
class SelfDifference:
    """A masked image's mean squared difference from itself shifted by every (dy, dx) up to ``reach`` each way
    (``error``, indexed [dy % (2·reach + 1), dx % (2·reach + 1)]; inf where the overlap holds under a quarter of
    the masked pixels), and what two unrelated pixels differ by (``unrelated``: 2 × the variance)."""

    error: np.ndarray
    unrelated: float
    reach: int

    def repeats(self, shortest: int, count: int) -> list[tuple[int, int]]:
        """The ``count`` shifts, ``shortest`` ≤ max(|dy|, |dx|), at which the image best matches itself: local
        minima (5×5) of ``error`` below half of ``unrelated``, the shorter first among exact ties."""
        taps = np.r_[0 : self.reach + 1, -self.reach : 0]
        dy, dx = np.meshgrid(taps, taps, indexing="ij")
        valid = (np.maximum(np.abs(dy), np.abs(dx)) >= shortest) & (self.error < 0.5 * self.unrelated)
        scored = np.where(valid, self.error, np.inf).astype(np.float32)
        minima = valid & (scored <= cv2.erode(scored, np.ones((5, 5), np.uint8)))
        tie = 1e-4 * self.unrelated * np.hypot(dy, dx)[minima] / self.reach
        order = np.argsort(scored[minima] + tie)[:count]
        return [(int(a), int(b)) for a, b in zip(dy[minima][order], dx[minima][order], strict=True)]


def self_difference(value: np.ndarray, mask: np.ndarray, reach: int) -> SelfDifference:
    """:class:`SelfDifference` of ``value`` weighted by ``mask``, for every shift at once from FFT correlations:
    Σ m·m′(v − v′)² = C(mv², m) + C(m, mv²) − 2 C(mv, mv), where C(f, g)(s) = Σ f(x) g(x + s)."""
    import scipy.fft  # (imported when a frame first needs an FFT: 0.17 s)

    height, width = value.shape
    shape = (scipy.fft.next_fast_len(height + reach), scipy.fft.next_fast_len(width + reach, real=True))
    spectra = [scipy.fft.rfft2(a, s=shape, workers=threads()) for a in (mask, mask * value, mask * value * value)]
    correlate = lambda f, g: scipy.fft.irfft2(np.conj(f) * g, s=shape, workers=threads())  # noqa: E731
    taps = np.r_[0 : reach + 1, -reach:0]  # shifts 0…reach then −reach…−1, as the correlation lays them out
    pick = np.ix_(taps % shape[0], taps % shape[1])
    overlap = correlate(spectra[0], spectra[0])[pick]
    squares = correlate(spectra[2], spectra[0])[pick]  # Σ m v² m′
    cross = correlate(spectra[1], spectra[1])[pick]
    squares_shifted = np.roll(squares[::-1, ::-1], 1, axis=(0, 1))  # the same sum at −s: Σ m m′ v′²
    total = max(float(overlap[0, 0]), 1.0)
    error = (squares + squares_shifted - 2 * cross) / np.maximum(overlap, 1)
    mean = float(spectra[1][0, 0].real) / total
    unrelated = 2 * max(float(squares[0, 0]) / total - mean * mean, 0.0)
    return SelfDifference(np.where(overlap >= 0.25 * total, error, np.inf), unrelated, reach)


@dataclass(frozen=True)
class LayerRepeats:
    """A layer's compressed luminance L/(1 + L) (so an HDR highlight neither dominates the search nor is copied
    by it unless it repeats) and its fully known, present pixels, zero-padded so that any shift up to the
    search's reach reads a view, and their :class:`SelfDifference`."""

    value: np.ndarray
    source: np.ndarray
    difference: SelfDifference

    @classmethod
    def of(cls, layer: np.ndarray, known: np.ndarray) -> LayerRepeats:
        """Of ``layer`` (a window reaching :data:`REPEAT_MARGIN_PX` past its holes, or to the frame's edge)."""
        luminance = layer[..., :3].mean(axis=-1)
        value = luminance / (1 + np.maximum(luminance, 0))
        source = ((known >= 1) & (layer[..., 3] > 0)).astype(np.float32)
        difference = self_difference(value, source, _REPEAT_SEARCH_PX)
        margin = REPEAT_MARGIN_PX
        pad = ((margin, margin), (margin, margin))
        return cls(np.pad(value, pad), np.pad(source, pad), difference)

    def view(self, rows: slice, cols: slice, dy: int = 0, dx: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(value, source) at layer ``rows``, ``cols`` shifted by (dy, dx) (within the margin)."""
        y, x = rows.start + dy + REPEAT_MARGIN_PX, cols.start + dx + REPEAT_MARGIN_PX
        height, width = rows.stop - rows.start, cols.stop - cols.start
        return self.value[y : y + height, x : x + width], self.source[y : y + height, x : x + width]


def window_around(mask: np.ndarray, margin: int) -> tuple[slice, slice]:
    """The rows and columns of ``mask``'s nonzero pixels, widened by ``margin`` within the array."""
    ys, xs = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
    height, width = mask.shape
    return (
        slice(max(ys[0] - margin, 0), min(ys[-1] + margin + 1, height)),
        slice(max(xs[0] - margin, 0), min(xs[-1] + margin + 1, width)),
    )
