"""A shot from USD: the camera's time-sampled lens (and an eye's accommodation) give each frame's optics.

Settings come from the stage's RaysShotAPI prim where it has one; every one can be overridden by the caller
(the command line). A lens or eye parameter given by the caller overrides the stage's value on every frame, and
the output header lists the overrides (``rays:overrides``) beside the stage, camera and time code
(``rays:usdStage``, ``rays:usdCamera``, ``rays:usdTimeCode``). USD time code = frame + the shot's
``timeCodeOffset`` (0: frames and time codes match).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rays_vfx import params
from rays_vfx.errors import InputError
from rays_vfx.io.aperture import read_aperture
from rays_vfx.io.documents import parse_json
from rays_vfx.io.lens_design import read_lens_design
from rays_vfx.io.wavefront_files import load_wavefront
from rays_vfx.optics.eye import Eye, EyeView, wearing
from rays_vfx.optics.lens import ThinLens
from rays_vfx.optics.prescription import parse_rx
from rays_vfx.optics.real_lens import RealLens
from rays_vfx.pipeline.frame import FrameOptics

_LENS_FIELDS = {p.name for p in params.LENS}
_REAL_FIELDS = {p.name for p in params.REAL_LENS}


def stage_at(path: Path | str, allowed_roots: str | None = None):
    """The stage at ``path``, opened (and folder-checked) once while the file is unchanged."""
    resolved = Path(path).resolve()
    stamp = resolved.stat() if resolved.is_file() else None
    return _open(
        (str(resolved) if stamp else str(path)),
        allowed_roots or "",
        (stamp.st_mtime_ns, stamp.st_size) if stamp else None,
    )


@functools.lru_cache(maxsize=8)
def _open(path: str, allowed_roots: str, _stamp):
    from rays_vfx.io.usd.folders import open_stage  # pxr: imported by USD shots only

    return open_stage(path, allowed_roots or None)


@dataclass(frozen=True)
class ShotDefaults:
    """What a stage says about its job: patterns (absolute), frames, camera and eye prims, time-code offset."""

    input: str
    output: str
    frames: str
    camera: str
    eye: str
    time_code_offset: float
    #: A stereo pair's eyes, view → eye prim (the shot names one eye per view; empty: one eye or none).
    view_eyes: dict[str, str] = dataclasses.field(default_factory=dict)
    #: A stereo rig's cameras, view → camera prim (each carrying its eye; empty: one camera for every view).
    view_cameras: dict[str, str] = dataclasses.field(default_factory=dict)
    #: How the input is read, where the shot says (None: it does not).
    input_colorspace: str | None = None
    depth_kind: str | None = None
    depth_unit_m: float | None = None
    visibility: str | None = None
    trace_rays: int | None = None


def shot_defaults(
    usd_path: Path | str, *, camera: str | None = None, eye: str | None = None, allowed_roots: str | None = None
) -> ShotDefaults:
    """The shot's settings (``camera`` and ``eye`` override the shot prim's), with the camera and eye prims
    resolved and checked."""
    from rays_vfx.io.usd.read import find_camera, find_shot, shot_settings, view_of_eye
    from rays_vfx.io.usd.schemas import has_api

    stage = stage_at(usd_path, allowed_roots)
    shot = find_shot(stage)
    settings = shot_settings(shot) if shot else None
    camera_prim = find_camera(stage, camera or (settings.camera if settings else None))
    eye_path = eye or (settings.eye if settings else None)
    if eye_path is None and has_api(camera_prim, "RaysEyeAPI"):
        eye_path = str(camera_prim.GetPath())
    if eye_path and not stage.GetPrimAtPath(eye_path):
        raise InputError(f"{usd_path}: no eye prim at {eye_path}")
    offset = settings.time_code_offset if settings else 0.0
    frames = settings.frames if settings else ""
    if not frames:
        frames = f"{int(stage.GetStartTimeCode() - offset)}-{int(stage.GetEndTimeCode() - offset)}"
    view_eyes: dict[str, str] = {}
    rig = camera is None and eye is None and settings is not None and len(settings.cameras) > 1
    if rig or (eye is None and settings and len(settings.eyes) > 1):  # a stereo pair: an eye per view
        for path in settings.cameras if rig else settings.eyes:
            prim = stage.GetPrimAtPath(path)
            if not prim or not has_api(prim, "RaysEyeAPI"):
                raise InputError(f"{usd_path}: the shot names {path} as an eye, but it has no RaysEyeAPI")
            view = view_of_eye(prim)
            if view in view_eyes:
                raise InputError(
                    f"{usd_path}: rays:shot:eye names two eyes for the {view} view ({view_eyes[view]}, "
                    f"{path}): give each its rays:eye:side, OD or OS"
                )
            view_eyes[view] = path
    view_cameras = dict(view_eyes) if rig else {}  # each camera of a rig sees through its own eye
    reading = (
        {
            "input_colorspace": settings.input_colorspace or None,
            "depth_kind": settings.depth_kind,
            "depth_unit_m": settings.depth_unit_m,
            "visibility": settings.visibility,
            "trace_rays": settings.trace_rays,
        }
        if settings
        else {}
    )
    return ShotDefaults(
        settings.input if settings else "",
        settings.output if settings else "",
        frames,
        str(camera_prim.GetPath()),
        eye_path or "",
        offset,
        view_eyes,
        view_cameras,
        **reading,
    )


def usd_optics(
    usd_path: Path | str,
    *,
    camera: str,
    eye: str = "",
    time_code: float,
    overrides: Mapping[str, Any] | None = None,
    allowed_roots: str | None = None,
) -> FrameOptics:
    """The optics at ``time_code``: the camera's lens (None for fStop = 0), or the eye prim's eye seeing through
    the camera's field of view; the caller's ``overrides`` applied; the header says where they came from."""
    from rays_vfx.io.usd.read import camera_sample, eye_at, find_camera, prescription_at

    stage = stage_at(usd_path, allowed_roots)
    sample = camera_sample(find_camera(stage, camera), time_code)
    optics: Any
    if eye:
        prim = stage.GetPrimAtPath(eye)
        if not prim:
            raise InputError(f"{usd_path}: no eye prim at {eye}")
        seen_by, wavelengths, method, description = eye_at(prim, time_code)
        step = params.param("plane_step_d").default
        optics = wearing(
            EyeView(seen_by, sample.fov_deg, method, wavelengths, step, description), prescription_at(prim, time_code)
        )
    else:
        optics = real_lens(sample.lens(), **sample.real_lens_extras)
    overrides = dict(overrides or {})
    header: dict[str, str | float | int] = {
        "rays:usdStage": str(Path(usd_path).resolve()),
        "rays:usdCamera": camera,
        "rays:usdTimeCode": float(time_code),
    }
    header |= {"rays:usdEye": eye} if eye else {}
    if overrides:
        header["rays:overrides"] = ", ".join(
            f"{params.param(k).flag if k in params.BY_NAME else '--' + k.replace('_', '-')}={v}"
            for k, v in sorted(overrides.items())
        )
    return FrameOptics(apply_overrides(optics, overrides), header)


def parse_overrides(text: str, where: str) -> dict[str, Any]:
    """A JSON object of parameter name → value (a node's ``overrides`` plug), each checked."""
    if not text:
        return {}
    values = parse_json(text, where, "JSON object")
    if not isinstance(values, dict):
        raise InputError(f"{where}: expected a JSON object of parameter → value")
    checked = {}
    for key, value in values.items():
        if key == "eye":
            checked[key] = str(value)
        elif key in params.BY_NAME:
            checked[key] = params.check(key, value, f"{where}: {key}")
        else:
            raise InputError(f"{where}: unknown parameter {key!r}")
    return checked


def apply_overrides(optics: Any, overrides: Mapping[str, Any]) -> Any:
    """``optics`` with the caller's parameter values in place of the stage's (names as in
    :mod:`rays_vfx.params`; ``eye`` a preset or file)."""
    if optics is None or not overrides:
        return optics
    if isinstance(optics, ThinLens):
        lens = dataclasses.replace(optics, **{k: v for k, v in overrides.items() if k in _LENS_FIELDS})
        return real_lens(lens, **{k: overrides[k] for k in _REAL_FIELDS if k in overrides})
    if isinstance(optics, RealLens):
        lens = dataclasses.replace(optics.lens, **{k: v for k, v in overrides.items() if k in _LENS_FIELDS})
        extras = {
            "lens_wavefront": optics.wavefront.source if optics.wavefront else None,
            "cat_eye": optics.cat_eye,
            "lens_lca_d": optics.lca_diopters,
            "lateral_ca": optics.lateral_ca,
        }
        extras |= {k: overrides[k] for k in _REAL_FIELDS if k in overrides}
        if "aperture_image" in overrides:
            return real_lens(lens, **extras)
        updated = real_lens(lens, **(extras | {"aperture_image": None}))
        kept = {
            "aperture": optics.aperture,
            "aperture_name": optics.aperture_name,
            "design": optics.design,
            "design_name": optics.design_name,
        }  # the stage's aperture image and design stay
        if optics.aperture is not None or optics.design is not None:
            base = updated if isinstance(updated, RealLens) else RealLens(lens)
            updated = dataclasses.replace(base, **kept)
        return updated
    eye = optics.eye
    if "eye" in overrides:  # another eye, wearing the stage's lens
        naked = load_wavefront(overrides["eye"])[0]
        eye = dataclasses.replace(eye, wavefront=optics.prescription.worn_by(naked) if optics.prescription else naked)
    eye_changes = {"pupil_mm": "pupil_diameter_mm", "focus_distance_m": "focus_distance_m"}
    eye = dataclasses.replace(eye, **{field: overrides[k] for k, field in eye_changes.items() if k in overrides})
    if overrides.get("no_lca"):
        eye = dataclasses.replace(eye, chromatic_aberration=False)
    if overrides.get("no_sce"):
        eye = dataclasses.replace(eye, stiles_crawford=False)
    view = {"fov_deg": "fov_deg", "method": "method", "plane_step_d": "plane_step_diopters"}
    changes: dict[str, Any] = {field: overrides[k] for k, field in view.items() if k in overrides}
    if "wavelengths_nm" in overrides:
        changes["wavelengths_nm"] = params.wavelengths(overrides["wavelengths_nm"])
    view = dataclasses.replace(optics, eye=eye, **changes)
    worn = view.prescription
    vertex = overrides.get("vertex_mm", worn.vertex_mm if worn else params.param("vertex_mm").default)
    if overrides.get("rx"):  # another lens
        return wearing(view, parse_rx(overrides["rx"], vertex_mm=vertex))
    if "vertex_mm" in overrides and worn is not None:  # the stage's lens, worn elsewhere
        return wearing(view, dataclasses.replace(worn, vertex_mm=vertex))
    return view


def real_lens(
    lens: ThinLens | None,
    *,
    lens_wavefront: str | None = None,
    aperture_image: str | None = None,
    cat_eye: float = params.default("cat_eye"),
    lens_lca_d: float = params.default("lens_lca_d"),
    lateral_ca: float = params.default("lateral_ca"),
    lens_design: str | None = None,
) -> ThinLens | RealLens | None:
    """``lens`` as a :class:`RealLens` when it has a wavefront file, a lens design, an aperture image, cat-eye
    vignetting or chromatic aberration; else the thin lens itself (None stays None: no depth of field)."""
    if lens is None or not (lens_wavefront or aperture_image or cat_eye or lens_lca_d or lateral_ca or lens_design):
        return lens
    wavefront = load_wavefront(lens_wavefront)[0] if lens_wavefront else None
    aperture, name = read_aperture(aperture_image) if aperture_image else (None, "")
    design = read_lens_design(lens_design) if lens_design else None
    return RealLens(
        lens, wavefront, aperture, name, cat_eye, lens_lca_d, lateral_ca, design, design.name if design else ""
    )


def eye_view(
    eye: str,
    *,
    fov_deg: float,
    focus_distance_m: float,
    pupil_mm: float | None = None,
    method: str = params.default("method"),
    wavelengths_nm: str = params.default("wavelengths_nm"),
    plane_step_d: float | None = None,
    no_lca: bool = params.default("no_lca"),
    no_sce: bool = params.default("no_sce"),
    rx: str | None = None,
    vertex_mm: float = params.param("vertex_mm").default,
) -> EyeView:
    """An eye (a preset or wavefront file) seeing a frame of ``fov_deg``: the measured pupil unless ``pupil_mm``,
    the measurement's wavelength as the chromatic reference (555 nm where it does not say), wearing the
    prescription ``rx`` (:func:`rays_vfx.optics.prescription.parse_rx`) ``vertex_mm`` in front of the cornea."""
    wavefront, description = load_wavefront(eye)
    pupil = params.check("pupil_mm", pupil_mm, "eye: pupil_mm") if pupil_mm is not None else wavefront.pupil_diameter_mm
    seen = Eye(wavefront, pupil, focus_distance_m, wavefront.wavelength_nm or 555.0, not no_lca, not no_sce)
    step = params.param("plane_step_d").default if plane_step_d is None else plane_step_d
    view = EyeView(seen, fov_deg, method, params.wavelengths(wavelengths_nm), step, description)
    return wearing(view, parse_rx(rx, vertex_mm=vertex_mm) if rx else None)
