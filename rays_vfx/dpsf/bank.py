"""The DPSF bank: one depth point spread function per depth plane, whichever optics filled it.

Planes are uniform in diopters (inverse metres), the unit in which defocus blur is linear (Barsky et al.,
RAYS §1; thin lens: Potmesil & Chakravarty 1981). A lens and an eye are two ways to fill the same type.
"""

from __future__ import annotations

import functools
import hashlib
import math
from dataclasses import dataclass

import numpy as np

from rays_vfx.errors import InputError
from rays_vfx.io.limits import memory_budget_mb

#: Bytes per kernel pixel while a kernel is rasterised (4×4 float64 subsamples and about four temporaries).
_RASTER_BYTES_PER_PX = 16 * 8 * 4
#: Widest kernel diameter ever built, px, whatever the budget.
MAX_KERNEL_DIAMETER_PX = 4096


def max_kernel_diameter_px() -> int:
    """The widest kernel (diameter, px) the memory budget allows, at most :data:`MAX_KERNEL_DIAMETER_PX`
    (4096 at the default 8 GiB budget)."""
    return int(min(MAX_KERNEL_DIAMETER_PX, math.sqrt(memory_budget_mb() * 2**20 / _RASTER_BYTES_PER_PX)))


def check_kernel_diameter(diameter_px: float, culprit: str) -> None:
    """Refuse, before anything is allocated, a kernel wider than :func:`max_kernel_diameter_px`, naming what to
    change."""
    limit = max_kernel_diameter_px()
    if not math.isfinite(diameter_px) or diameter_px > limit:
        raise InputError(
            f"a blur {diameter_px:.4g} px wide is over the {limit} px limit (RAYS_MEMORY_BUDGET_MB): change {culprit}"
        )


@dataclass(frozen=True, eq=False)
class DpsfBank:
    """Kernels for planes at ``diopters`` (1/z in 1/m, ascending: far to near); each kernel is (k, k) for every
    colour channel or (3, k, k) per RGB channel, and each channel sums to 1. ``focus_diopters`` is where the optics
    are focused (a lens's focus, an eye's accommodation); the pitch and pupil are recorded when known."""

    diopters: np.ndarray
    kernels: tuple[np.ndarray, ...]
    focus_diopters: float
    method: str
    pixel_pitch_rad: float | None = None
    pupil_diameter_mm: float | None = None

    def __post_init__(self) -> None:
        if len(self.diopters) != len(self.kernels) or len(self.kernels) == 0:
            raise InputError("DPSF bank: needs one kernel per plane and at least one plane")
        if np.any(np.diff(self.diopters) <= 0):
            raise InputError("DPSF bank: plane diopters must be strictly ascending")

    @property
    def step_diopters(self) -> float:
        """Spacing of the (uniform) planes; 0 for a single plane."""
        return float(self.diopters[1] - self.diopters[0]) if len(self.diopters) > 1 else 0.0

    def radius_px(self, plane: int) -> int:
        """Half-size of plane ``plane``'s kernel in pixels (0 for the identity kernel)."""
        return self.kernels[plane].shape[-1] // 2

    def narrow_radius_px(self, plane: int) -> int:
        """Half-size in pixels of the kernel's support along its narrower axis (an anamorphic or a cat-eye
        kernel is narrower one way): how far the kernel may be reduced in resolution without losing its shape."""
        return self._narrow_radii[plane]

    @functools.cached_property
    def _narrow_radii(self) -> tuple[int, ...]:
        radii = []
        for kernel in self.kernels:
            support = (kernel.reshape(-1, *kernel.shape[-2:]).max(axis=0)) > 0
            rows, cols = np.flatnonzero(support.any(axis=1)), np.flatnonzero(support.any(axis=0))
            half = kernel.shape[-1] // 2
            tall, wide = rows[-1] - rows[0] + 1, cols[-1] - cols[0] + 1
            radii.append(int(half * min(tall, wide) / max(tall, wide)))  # a round kernel keeps its radius
        return tuple(radii)

    @functools.cached_property
    def radius_px_per_diopter(self) -> float:
        """Blur radius (px) per diopter of defocus: the widest kernel's radius over its distance from focus (0
        where every plane is at focus)."""
        defocus = np.abs(self.diopters - self.focus_diopters)
        widest = int(np.argmax(defocus))
        return self.radius_px(widest) / float(defocus[widest]) if defocus[widest] > 0 else 0.0

    @property
    def max_radius_px(self) -> int:
        return max(self.radius_px(i) for i in range(len(self.kernels)))

    @functools.cached_property
    def kernel_keys(self) -> tuple[str, ...]:
        """Content hash of each plane's kernel: the cache key of its spectra, so that a kernel met again (the next
        frame of a rack focus, whose planes keep their blurs) reuses them."""
        return tuple(hashlib.sha1(np.ascontiguousarray(k).tobytes()).hexdigest() for k in self.kernels)

    def side(self, plane: int) -> float:
        """+1 for a plane nearer than the focus, −1 farther, 0 at it."""
        return float(np.sign(self.diopters[plane] - self.focus_diopters))

    @functools.cached_property
    def key(self) -> str:
        """Content hash of the bank (planes, kernels, method): two banks with one key render alike."""
        digest = hashlib.sha1(self.method.encode())
        digest.update(np.ascontiguousarray(self.diopters).tobytes())
        for kernel in self.kernels:
            digest.update(np.ascontiguousarray(kernel).tobytes())
        return digest.hexdigest()


def uniform_planes(
    far_diopters: float,
    near_diopters: float,
    step_diopters: float,
    *,
    anchor_diopters: float | None = None,
    max_planes: int,
) -> np.ndarray:
    """Planes D = anchor + k·ΔD covering [far, near] (diopters), ΔD ≤ ``step_diopters`` unless more than
    ``max_planes`` would be needed, in which case ΔD grows until they fit.

    Anchoring the grid on the focus puts in-focus content on exactly one plane, whose kernel is the identity.
    A single depth gets a single plane, exactly there.
    """
    if near_diopters < far_diopters or not step_diopters > 0 or max_planes < 1:
        raise InputError(
            f"planes: bad span [{far_diopters}, {near_diopters}] D, step {step_diopters} D or max {max_planes}"
        )
    if near_diopters == far_diopters:
        return np.array([float(far_diopters)])
    anchor = far_diopters if anchor_diopters is None else anchor_diopters
    step = step_diopters
    while True:
        first = math.floor((far_diopters - anchor) / step + 1e-9)
        last = math.ceil((near_diopters - anchor) / step - 1e-9)
        count = last - first + 1
        if count <= max_planes:
            return anchor + step * np.arange(first, last + 1, dtype=np.float64)
        step *= count / max_planes
