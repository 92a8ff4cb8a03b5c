"""Deep holdouts: an element that will be composited later (a CG character, a separately rendered layer) holds
out the defocused plate where it stands, at the depth it stands at, pixel-sharp however wide the blur around it
(as Nuke's DeepHoldout and DeepC's DeepCDefocus do).

What arrives at an output pixel from a depth interval is multiplied by the holdout's transmittance at that
pixel and that interval's depth: the product of (1 − alpha) of the holdout's samples in front of it (a volumetric
sample, Z < ZBack, by the share of it in front, 1 − (1 − a)^share: the OpenEXR deep-splitting rule). Light from
behind the element is removed where the element covers the pixel; light from in front of it, blurred over its
silhouette, stays. The result keeps the hole's coverage, so the element goes over it with a plain "over".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rays_vfx.compute.passes import _ONE, _ZERO, compiled_pass
from rays_vfx.compute.threads import by_rows


@dataclass(frozen=True)
class Holdout:
    """A holdout's samples by pixel (row-major; pixel p's are ``starts[p]:starts[p + 1]``): front and back
    depth (m) and alpha, over a ``height`` × ``width`` frame."""

    height: int
    width: int
    starts: np.ndarray
    front_m: np.ndarray
    back_m: np.ndarray
    alpha: np.ndarray


def holdout_from_samples(
    pixel: np.ndarray, alpha: np.ndarray, front_m: np.ndarray, back_m: np.ndarray, height: int, width: int
) -> Holdout:
    """A :class:`Holdout` from samples at row-major ``pixel`` indices (any order)."""
    order = np.argsort(pixel, kind="stable")
    starts = np.zeros(height * width + 1, np.int64)
    np.cumsum(np.bincount(pixel, minlength=height * width), out=starts[1:])
    return Holdout(
        height,
        width,
        starts,
        np.ascontiguousarray(front_m[order], np.float32),
        np.ascontiguousarray(np.maximum(back_m, front_m)[order], np.float32),
        np.ascontiguousarray(np.clip(alpha[order], 0, 1), np.float32),
    )


@compiled_pass("(i8[::1], f4[::1], f4[::1], f4[::1], f4, i8, i8, i8, f4[:, ::1], i8, i8)")
def _transmittance(
    starts, front, back, alpha, depth_m, top, left, width, out, row0, row1
):  # pragma: no cover - compiled
    for y in range(row0, row1):
        for x in range(out.shape[1]):
            p = (top + y) * width + left + x
            passed = np.float32(1.0)
            for s in range(starts[p], starts[p + 1]):
                if front[s] >= depth_m:
                    continue
                if back[s] > front[s] and back[s] > depth_m:  # a volume the depth cuts: its share in front
                    share = (depth_m - front[s]) / (back[s] - front[s])
                    passed *= (np.float32(1.0) - alpha[s]) ** share
                else:
                    passed *= np.float32(1.0) - alpha[s]
            out[y, x] = passed


def transmittance(holdout: Holdout, depth_m: float, region: tuple[slice, slice]) -> np.ndarray:
    """The holdout's transmittance (h, w) float32 at ``depth_m`` over ``region`` of the frame: what reaches the
    camera from that depth at each pixel."""
    rows, cols = region
    out = np.empty((rows.stop - rows.start, cols.stop - cols.start), np.float32)
    samples = (holdout.starts, holdout.front_m, holdout.back_m, holdout.alpha)
    by_rows(
        _transmittance,
        out.shape[0],
        out.size,
        *samples,
        np.float32(depth_m),
        rows.start,
        cols.start,
        holdout.width,
        out,
    )
    return out


def interval_depth_m(plane_diopters: np.ndarray, lo: int, hi: int) -> float:
    """The depth (m) an interval between planes ``lo`` and ``hi`` is held out at: its middle in diopters."""
    middle = 0.5 * (float(plane_diopters[lo]) + float(plane_diopters[hi]))
    return 1.0 / middle if middle > 0 else float("inf")


@compiled_pass("(f4[:, :, ::1], f4[:, ::1], f4[:, :, ::1], f4[:, ::1], i8, i8, b1, i8, i8)")
def _over_held(front, held, back, uncovered, top, left, first, row0, row1):  # pragma: no cover - compiled
    for y in range(row0, row1):
        for x in range(front.shape[1]):
            coverage = front[y, x, 3]
            keep = _ZERO if first else _ONE - coverage
            for c in range(4):
                back[top + y, left + x, c] = back[top + y, left + x, c] * keep + held[y, x] * front[y, x, c]
            uncovered[top + y, left + x] *= _ONE - coverage


def over_held(
    front: np.ndarray,
    held: np.ndarray,
    back: np.ndarray,
    uncovered: np.ndarray,
    region: tuple[slice, slice],
    first: bool,
) -> None:
    """In place over ``region`` of ``back`` (H, W, 4): back ← back·(1 − front.a) + held·front (``first``: the
    layer is the result so far), and ``uncovered`` (H, W) ·= 1 − front.a. The layers in front of a sample still
    hide it by their own coverage; the holdout only scales what each layer brings."""
    rows, cols = region
    by_rows(_over_held, front.shape[0], held.size, front, held, back, uncovered, rows.start, cols.start, first)


@compiled_pass("(f4[:, :, ::1], f4[:, ::1], i8, i8)")
def _normalise(image, uncovered, row0, row1):  # pragma: no cover - compiled
    for y in range(row0, row1):
        for x in range(image.shape[1]):
            inverse = np.float32(1.0) / max(np.float32(1.0) - uncovered[y, x], np.float32(1e-6))
            for c in range(image.shape[2]):
                image[y, x, c] *= inverse


def normalise_held(image: np.ndarray, uncovered: np.ndarray) -> None:
    """In place, for an opaque input rendered with a holdout: every channel ÷ the coverage it would have had
    without the holdout (the fill's coverage deficits corrected as :func:`normalise_coverage` does, the
    holdout's hole kept)."""
    by_rows(_normalise, image.shape[0], uncovered.size, image, uncovered)
