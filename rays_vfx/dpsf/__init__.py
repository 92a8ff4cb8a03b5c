"""Optics → DPSF banks. A lens fills a bank with aperture kernels (:mod:`.thin_lens`); an eye with ray-optics
(:mod:`.ray`, the paper's method) or wave-optics (:mod:`.wave`) kernels, chosen by name through :data:`METHODS`."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from rays_vfx import params
from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.dpsf.ray import ray_kernels
from rays_vfx.dpsf.wave import wave_kernels
from rays_vfx.errors import InputError
from rays_vfx.optics.eye import Eye

#: Eye DPSF methods by name: each maps (eye, planes (D), pixel pitch (rad), wavelengths (nm)) to kernels.
METHODS: dict[str, Callable[[Eye, Sequence[float], float, Sequence[float]], list[np.ndarray]]] = {
    "ray": ray_kernels,
    "wave": wave_kernels,
}


def eye_bank(
    eye: Eye,
    plane_diopters: np.ndarray,
    pixel_pitch_rad: float,
    wavelengths_nm: Sequence[float],
    *,
    method: str = params.default("method"),
) -> DpsfBank:
    """A DPSF bank for ``eye`` over ``plane_diopters`` (object inverse depths) at ``pixel_pitch_rad``."""
    if method not in METHODS:
        raise InputError(f"DPSF method must be one of {sorted(METHODS)}, got {method!r}")
    kernels = METHODS[method](eye, list(plane_diopters), pixel_pitch_rad, list(wavelengths_nm))
    return DpsfBank(
        diopters=np.asarray(plane_diopters, dtype=np.float64),
        kernels=tuple(kernels),
        focus_diopters=eye.accommodation_diopters,
        method=method,
        pixel_pitch_rad=pixel_pitch_rad,
        pupil_diameter_mm=eye.pupil_diameter_mm,
    )
