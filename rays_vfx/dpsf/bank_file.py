"""DPSF banks as inspectable files: a multi-part EXR with one part per plane.

Each part holds the plane's kernel as channels R, G, B (or Y for a monochromatic bank), its data window centred
in a common display window, and float attributes ``rays:planeDiopters`` (object inverse depth),
``rays:defocusDiopters`` (relative to the focus/accommodation), ``rays:pixelPitchArcmin``,
``rays:pupilDiameterMm`` and the string ``rays:method`` ("ray", "wave" or "thin_lens"). Any EXR viewer shows
the kernels; :func:`read_bank` reads them back.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.errors import InputError
from rays_vfx.io.exr import read_parts, write_parts

_ARCMIN_PER_RAD = 180 * 60 / math.pi


def write_bank(bank: DpsfBank, path: Path | str, attributes: dict[str, str | float | int] | None = None) -> None:
    """Write ``bank`` to ``path`` (atomically), with header ``attributes`` on every part (what the optics were:
    an eye's prescription, say)."""
    size = max(k.shape[-1] for k in bank.kernels)
    specs, pixels = [], []
    for i, (plane, kernel) in enumerate(zip(bank.diopters, bank.kernels, strict=True)):
        k = kernel.shape[-1]
        names = ("R", "G", "B") if kernel.ndim == 3 else ("Y",)
        spec = oiio.ImageSpec(k, k, len(names), oiio.FLOAT)
        spec.channelnames = names
        spec.x = spec.y = (size - k) // 2
        spec.full_x = spec.full_y = 0
        spec.full_width = spec.full_height = size
        spec.attribute("name", f"plane{i:02d}")
        spec.attribute("compression", "zip")
        spec.attribute("rays:planeDiopters", float(plane))
        spec.attribute("rays:defocusDiopters", float(plane - bank.focus_diopters))
        spec.attribute("rays:method", bank.method)
        if bank.pixel_pitch_rad is not None:
            spec.attribute("rays:pixelPitchArcmin", float(bank.pixel_pitch_rad * _ARCMIN_PER_RAD))
        if bank.pupil_diameter_mm is not None:
            spec.attribute("rays:pupilDiameterMm", float(bank.pupil_diameter_mm))
        for key, value in (attributes or {}).items():
            spec.attribute(key, value)
        specs.append(spec)
        pixels.append(np.moveaxis(kernel, 0, -1) if kernel.ndim == 3 else kernel[..., None])
    write_parts(Path(path), specs, pixels)


def read_bank(path: Path | str) -> DpsfBank:
    """Read a bank written by :func:`write_bank`."""
    path = Path(path)
    parts = read_parts(path)
    planes, kernels = [], []
    method = pitch = pupil = focus = None
    for part in parts:
        spec = part.spec
        plane = spec.getattribute("rays:planeDiopters")
        if plane is None:
            raise InputError(f"{path}: part '{part.name}' has no rays:planeDiopters: not a DPSF bank")
        planes.append(float(plane))
        focus = float(plane) - float(spec.getattribute("rays:defocusDiopters"))
        method = spec.getattribute("rays:method")
        pitch = spec.getattribute("rays:pixelPitchArcmin")
        pupil = spec.getattribute("rays:pupilDiameterMm")
        data = part.pixels
        kernels.append(np.ascontiguousarray(np.moveaxis(data, -1, 0) if data.shape[-1] == 3 else data[..., 0]))
    return DpsfBank(
        diopters=np.asarray(planes),
        kernels=tuple(kernels),
        focus_diopters=float(focus),
        method=str(method),
        pixel_pitch_rad=None if pitch is None else float(pitch) / _ARCMIN_PER_RAD,
        pupil_diameter_mm=None if pupil is None else float(pupil),
    )
