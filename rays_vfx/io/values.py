"""Pixel values as they enter: colour and alpha checked (refused or clamped as documented), depth checked and
scaled to metres."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rays_vfx.errors import InputError

#: Depth at or beyond this value (in the file's units) means "nothing there": infinitely far.
FAR_DEPTH_THRESHOLD = 1e9

#: Nearest depth accepted, metres (nothing is in front of a lens by less).
MIN_DEPTH_M = 1e-4

#: Largest colour magnitude accepted (scene-linear; the sun in a Cycles render is about 1e5). Beyond it float32
#: sums over a kernel lose every digit of the rest of the frame, and near float32's maximum they overflow.
COLOR_LIMIT = 1e8

#: Alpha may stray this far outside [0, 1] (filtering overshoot) and is clamped; further is an error.
ALPHA_TOLERANCE = 1e-3


def check_rgba(rgba: np.ndarray, path: Path | str) -> None:
    """Refuse non-finite or absurd premultiplied RGBA (N…, 4), naming the file and pixel count; clamp alpha that
    strays at most :data:`ALPHA_TOLERANCE` outside [0, 1], in place."""
    alpha = rgba[..., 3]
    # colour's range from the whole array's (alpha within its tolerance lies inside colour's limits): 7 ms
    # against 29 ms for the colour channels' own (strided) reductions at 1080p
    low, high = rgba.min(initial=0.0), rgba.max(initial=0.0)  # NaN propagates; an empty array passes
    alpha_low, alpha_high = alpha.min(initial=0.0), alpha.max(initial=0.0)
    if (
        np.isfinite([low, high, alpha_low, alpha_high]).all()
        and -COLOR_LIMIT <= low <= high <= COLOR_LIMIT
        and -ALPHA_TOLERANCE <= alpha_low <= alpha_high <= 1 + ALPHA_TOLERANCE
    ):  # the common case, in four reductions; the counts below are for the error messages
        if alpha_low < 0 or alpha_high > 1:
            np.clip(alpha, 0.0, 1.0, out=alpha)
        return
    finite = np.isfinite(rgba).all(axis=-1)
    if not finite.all():
        raise InputError(f"{path}: {int(np.count_nonzero(~finite))} pixel(s) have NaN or infinite colour/alpha")
    huge = np.abs(rgba[..., :3]).max(axis=-1) > COLOR_LIMIT
    if huge.any():
        raise InputError(f"{path}: {int(np.count_nonzero(huge))} pixel(s) have colour beyond ±{COLOR_LIMIT:g}")
    alpha = rgba[..., 3]
    outside = (alpha < -ALPHA_TOLERANCE) | (alpha > 1 + ALPHA_TOLERANCE)
    if outside.any():
        raise InputError(
            f"{path}: alpha outside [0, 1] in {int(np.count_nonzero(outside))} pixel(s) "
            f"({float(alpha.min()):.6g} .. {float(alpha.max()):.6g})"
        )
    np.clip(alpha, 0.0, 1.0, out=alpha)


def depth_from_inverse(inverse: np.ndarray) -> np.ndarray:
    """Planar depth from an inverse-depth pass (1/Z, as Nuke's ScanlineRender and many game engines write it):
    0 is infinitely far; a negative value stays negative and NaN stays NaN, so :func:`depth_to_metres` refuses
    them where something is visible."""
    values = np.asarray(inverse, dtype=np.float32)
    with np.errstate(divide="ignore"):
        return np.where(values == 0, np.float32(np.inf), np.float32(1.0) / values)


def depth_to_metres(depth_raw: np.ndarray, alpha: np.ndarray, *, unit_m: float, path: Path) -> np.ndarray:
    """Validate a depth pass and scale it to metres; ≥ 1e9, +inf or zero alpha become +inf (infinitely far).

    NaN, negative or zero depth where something is visible is an error naming the file and the pixel count.
    """
    depth = np.asarray(depth_raw, dtype=np.float32)
    far = (depth >= FAR_DEPTH_THRESHOLD) | (alpha <= 0.0)
    metres = depth * np.float32(unit_m)
    metres[far] = np.inf
    if metres.min(initial=np.inf) >= MIN_DEPTH_M:  # the common case (NaN fails it): no count to report
        return metres
    nan = np.isnan(depth) & ~(alpha <= 0.0)
    if nan.any():
        raise InputError(f"{path}: depth is NaN in {int(nan.sum())} pixel(s)")
    non_positive = (depth <= 0.0) & ~far
    if non_positive.any():
        raise InputError(f"{path}: depth is negative or zero in {int(non_positive.sum())} pixel(s)")
    too_near = metres < MIN_DEPTH_M
    raise InputError(
        f"{path}: depth under {MIN_DEPTH_M * 1e3:g} mm in {int(too_near.sum())} pixel(s) "
        f"(nearest {float(metres.min()):.3g} m; check --depth-unit-m)"
    )
