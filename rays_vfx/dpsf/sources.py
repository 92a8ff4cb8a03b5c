"""Optics sources: what a kind of optics tells the pipeline, and how it fills a DPSF bank.

Each source says where its optics are focused, how far apart its depth planes are, the pinhole camera a
ray-distance depth pass is converted with, how to build its bank, what its render records in the EXR header, and
its identity for caches and hashes. The renderer cannot tell which source filled a bank. A new kind of optics is
one module plus one :data:`SOURCES` entry; :func:`source_for` finds the entry for an optics object.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from rays_vfx import params
from rays_vfx.dpsf import eye_bank
from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.dpsf.real_lens import real_lens_bank
from rays_vfx.dpsf.thin_lens import plane_step_diopters, thin_lens_bank
from rays_vfx.errors import InputError
from rays_vfx.optics.eye import EyeView, pixel_pitch_rad, refraction_text
from rays_vfx.optics.lens import ThinLens
from rays_vfx.optics.real_lens import RealLens

Header = dict[str, str | float | int]
#: Field positions per axis for kernels that vary across the frame (5 × 5 banks; rays_vfx.renderer.field).
FIELD_GRID = 5


@dataclass(frozen=True)
class OpticsSource:
    """One kind of optics (``kind``, a frozen dataclass) and what the pipeline asks of it."""

    name: str
    kind: type
    #: Diopters (1/m) at which the optics are focused: the anchor of the plane grid.
    focus_diopters: Callable[[Any], float]
    #: (optics, frame width px, largest blur step px) → plane spacing in diopters.
    plane_step_diopters: Callable[[Any, int, float], float]
    #: (focal length, film width) in mm of the pinhole camera that made the frame.
    pinhole_camera_mm: Callable[[Any], tuple[float, float]]
    #: (optics, plane diopters, frame width px, field position) → the bank for points at that position
    #: (x right, y up, from the frame's centre in units of its half-diagonal).
    build_bank: Callable[[Any, np.ndarray, int, tuple[float, float]], DpsfBank]
    #: EXR header attributes recording the optics.
    header: Callable[[Any], Header]
    #: Field positions per axis the kernels are sampled at (1: the same kernels across the frame).
    field_grid: Callable[[Any], int] = lambda _optics: 1

    def identity(self, optics: Any) -> str:
        """What the optics are, for caches and hashes: every field, by value."""
        return f"{self.name}:{optics!r}"


def _lens_header(lens: ThinLens) -> Header:
    return {p.header: getattr(lens, p.name) for p in params.LENS if p.header}  # type: ignore[misc]


def _key(name: str) -> str:
    """The header key declared for parameter ``name``."""
    return params.param(name).header  # type: ignore[return-value]


def _eye_header(view: EyeView) -> Header:
    eye = view.eye
    header: Header = {
        "rays:eye": view.description or eye.wavefront.source,
        _key("pupil_mm"): float(eye.pupil_diameter_mm),
        _key("focus_distance_m"): float(eye.focus_distance_m),
        _key("fov_deg"): float(view.fov_deg),
        _key("wavelengths_nm"): ",".join(f"{w:g}" for w in view.wavelengths_nm),
    }
    if view.prescription is not None:
        worn = view.prescription
        header |= {
            _key("rx"): str(worn),
            _key("vertex_mm"): float(worn.vertex_mm),
            "rays:refraction": f"eye + lens {refraction_text(eye.wavefront)}",
        }  # type: ignore[dict-item]
    return header


def _eye_bank(view: EyeView, diopters: np.ndarray, width_px: int, _at=(0.0, 0.0)) -> DpsfBank:
    pitch = pixel_pitch_rad(view.fov_deg, width_px)
    return eye_bank(view.eye, diopters, pitch, view.wavelengths_nm, method=view.method)


SOURCES: dict[str, OpticsSource] = {
    "thin_lens": OpticsSource(
        "thin_lens",
        ThinLens,
        focus_diopters=lambda lens: lens.focus_diopters,
        plane_step_diopters=plane_step_diopters,
        pinhole_camera_mm=lambda lens: (lens.focal_length_mm, lens.sensor_width_mm),
        build_bank=lambda lens, diopters, width, _at=(0.0, 0.0): thin_lens_bank(lens, width, diopters),
        header=_lens_header,
    ),
    "real_lens": OpticsSource(
        "real_lens",
        RealLens,
        focus_diopters=lambda real: real.lens.focus_diopters,
        plane_step_diopters=lambda real, width, step: plane_step_diopters(real.lens, width, step),
        pinhole_camera_mm=lambda real: (real.lens.focal_length_mm, real.lens.sensor_width_mm),
        build_bank=real_lens_bank,
        header=lambda real: (
            _lens_header(real.lens)
            | {
                _key("lens_wavefront"): real.wavefront.source if real.wavefront else "",
                _key("aperture_image"): real.aperture_name,
                _key("cat_eye"): float(real.cat_eye),
                _key("lens_lca_d"): float(real.lca_diopters),
                _key("lateral_ca"): float(real.lateral_ca),
                _key("lens_design"): real.design_name,
            }
        ),
        field_grid=lambda real: FIELD_GRID if real.field_dependent else 1,
    ),
    "eye": OpticsSource(
        "eye",
        EyeView,
        focus_diopters=lambda view: view.eye.accommodation_diopters,
        plane_step_diopters=lambda view, _width, _step: view.plane_step_diopters,
        pinhole_camera_mm=lambda view: view.pinhole_camera_mm,
        build_bank=_eye_bank,
        header=_eye_header,
    ),
}


def source_for(optics: Any) -> OpticsSource:
    """The registered source of ``optics``; an error names the type when none is."""
    for source in SOURCES.values():
        if isinstance(optics, source.kind):
            return source
    raise InputError(f"optics of type {type(optics).__name__} have no registered source ({', '.join(SOURCES)})")
