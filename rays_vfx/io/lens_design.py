"""Lens prescriptions (CODE V ``.seq``, Zemax ``.zmx``, ray-optics ``.roa``) traced with the maintained
optical-design library ``rayoptics`` (optional: ``pip install rayoptics``) into a :class:`LensDesign`.

Each field angle (0, ¼, ½, ¾ and all of the design's largest field) and channel wavelength (the design's three,
longest to shortest as R, G, B, else 610/550/465 nm) is traced as a square grid of real rays through every
aperture; rayoptics evaluates each ray's optical path difference against the reference sphere about the chief
ray's image point. The OPD is fitted by least squares with OSA/ANSI Zernikes up to :data:`FIT_ORDER` over the
full entrance pupil; the rays that did not pass make the vignetting mask.
"""

from __future__ import annotations

import functools
import hashlib
import logging
from pathlib import Path

import numpy as np

from rays_vfx.errors import InputError, MissingFileError
from rays_vfx.optics.lens_design import LensDesign
from rays_vfx.optics.wavefront import Wavefront
from rays_vfx.optics.zernike import zernike

FIT_ORDER = 10
GRID_RAYS = 33
FIELD_FRACTIONS = (0.0, 0.25, 0.5, 0.75, 1.0)
_SUFFIXES = (".seq", ".zmx", ".roa")


def read_lens_design(path: Path | str) -> LensDesign:
    """Trace the prescription at ``path`` (cached while the file is unchanged)."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"{path}: no such lens prescription")
    if path.suffix.lower() not in _SUFFIXES:
        raise InputError(f"{path}: a lens prescription must be {', '.join(_SUFFIXES)}")
    stat = path.stat()
    return _trace(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=2)
def _trace(path: str, _mtime: int, _size: int) -> LensDesign:
    try:
        from rayoptics.environment import open_model
        from rayoptics.raytr.analyses import RayGrid
        from rayoptics.raytr.opticalspec import Field
    except ImportError:
        raise InputError(f"{path}: tracing a lens prescription needs rayoptics (pip install rayoptics)") from None
    _quiet_codev_reader()
    try:
        model = open_model(path)
        spec = model["optical_spec"]
        efl = float(model["analysis_results"]["parax_data"].fod.efl)
        epd = float(model["analysis_results"]["parax_data"].fod.enp_radius * 2)
        largest = max(max(abs(f.x), abs(f.y)) for f in spec.field_of_view.fields)
        if spec.field_of_view.key[1] != "angle" or largest <= 0:
            raise InputError(f"{path}: the prescription's field must be given as angles, with one off axis")
        wavelengths = sorted(spec.spectral_region.wavelengths, reverse=True)
        channels = tuple(wavelengths) if len(wavelengths) == 3 else (610.0, 550.0, 465.0)
        central_um = float(spec.spectral_region.central_wvl) * 1e-3
        fields, masks, extent = [], [], 1.0
        for fraction in FIELD_FRACTIONS:
            row = []
            for wavelength in channels:
                grid = RayGrid(model, f=Field(y=fraction * largest), wl=wavelength, foc=0.0, num_rays=GRID_RAYS)
                px, py, opd_waves = grid.grid
                row.append(_fit(px, py, opd_waves * central_um, epd, f"{Path(path).name} @ {wavelength:g} nm"))
                mask = np.isfinite(opd_waves)
            extent = float(np.nanmax(np.abs(px)))
            fields.append(row)
            masks.append(mask)
    except InputError:
        raise
    except Exception as error:  # rayoptics raises many kinds for a prescription it cannot use
        raise InputError(f"{path}: rayoptics cannot trace this prescription: {type(error).__name__}: {error}") from None
    green = [row[1].coefficients_um.get((2, 0), 0.0) for row in fields]
    focused = tuple(tuple(_without_defocus(w, g) for w in row) for row, g in zip(fields, green, strict=True))
    digest = hashlib.sha1(Path(path).read_bytes()).hexdigest()[:12]
    return LensDesign(
        f"{Path(path).name} (sha1 {digest})",
        efl,
        epd,
        tuple(f * largest for f in FIELD_FRACTIONS),
        channels,
        focused,
        tuple(masks),
        extent,
    )  # type: ignore[arg-type]


def _quiet_codev_reader() -> None:
    """rayoptics' CODE V reader logs to ``cv_cmd_proc.log`` in the working directory; drop that file handler so a
    render leaves the user's directory as it was (the reader's messages still reach ``logging``)."""
    from rayoptics.codev import cmdproc

    for handler in [h for h in cmdproc.logger.handlers if isinstance(h, logging.FileHandler)]:
        cmdproc.logger.removeHandler(handler)


def _fit(px: np.ndarray, py: np.ndarray, opd_um: np.ndarray, epd_mm: float, source: str) -> Wavefront:
    """Least-squares OSA/ANSI Zernike fit (orders 1 … FIT_ORDER, no piston) of an OPD sampled at normalised
    pupil points; NaN marks rays that did not pass."""
    valid = np.isfinite(opd_um) & (px * px + py * py <= 1.0)
    if valid.sum() < 3 * FIT_ORDER:
        raise InputError(f"{source}: too few rays pass the design to fit its wavefront ({int(valid.sum())})")
    terms = [(n, m) for n in range(1, FIT_ORDER + 1) for m in range(-n, n + 1, 2)]
    x, y, w = px[valid], py[valid], opd_um[valid] - np.mean(opd_um[valid])
    design = np.stack([zernike(n, m, x, y) for n, m in terms], axis=1)
    solution, *_ = np.linalg.lstsq(design, w, rcond=None)
    # OPD (path length gained) and the wavefront error W of the OSA convention have opposite signs
    return Wavefront({t: -float(c) for t, c in zip(terms, solution, strict=True)}, epd_mm, source=source)


def _without_defocus(wavefront: Wavefront, green_defocus_um: float) -> Wavefront:
    coefficients = dict(wavefront.coefficients_um)
    coefficients[(2, 0)] = coefficients.get((2, 0), 0.0) - green_defocus_um
    return Wavefront(coefficients, wavefront.pupil_diameter_mm, wavefront.wavelength_nm, wavefront.source)
