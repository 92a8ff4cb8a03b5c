"""USD stages → optics and shot settings, per time code (``pxr`` from usd-core).

Units (UsdGeom.Camera, as the USD documentation states them): focalLength and horizontal/verticalAperture
are in *tenths of a scene unit*, focusDistance and clippingRange in scene units, and the stage's metersPerUnit
converts scene units to metres. So millimetres = value × metersPerUnit × 100: a centimetre stage stores a 50 mm
lens as 50, a metre stage (Blender's export) as 0.5. fStop = 0 means no depth of field.

Every value read is checked against its declaration (:mod:`rays_vfx.params`), and an error names the stage, the
prim, the attribute and the time code.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from pxr import Sdf, Usd, UsdGeom

from rays_vfx import params
from rays_vfx.errors import InputError
from rays_vfx.io.usd.folders import _RULES, FolderRule, _is_url, meters_per_unit
from rays_vfx.io.usd.schemas import _check_applied_schemas, _schema_defaults, has_api
from rays_vfx.io.wavefront_files import load_wavefront
from rays_vfx.optics.eye import Eye
from rays_vfx.optics.lens import ThinLens
from rays_vfx.optics.prescription import Prescription, parse_rx
from rays_vfx.optics.wavefront import Wavefront
from rays_vfx.optics.zernike import nm_from_ansi, nm_from_noll


@dataclass(frozen=True)
class CameraSample:
    """A UsdGeom.Camera at one time code, in millimetres and metres."""

    prim_path: str
    time_code: float
    focal_length_mm: float
    horizontal_aperture_mm: float
    vertical_aperture_mm: float
    f_number: float
    focus_distance_m: float
    blades: int = params.default("blades")
    blade_rotation_deg: float = params.default("blade_rotation_deg")
    anamorphic_squeeze: float = params.default("anamorphic_squeeze")
    #: What a real lens adds (rays_vfx.optics.real_lens): cat-eye amount, aperture image and wavefront files.
    cat_eye: float = params.default("cat_eye")
    aperture_image: str | None = None
    lens_wavefront: str | None = None

    lens_lca_d: float = params.default("lens_lca_d")
    lateral_ca: float = params.default("lateral_ca")
    lens_design: str | None = None

    @property
    def real_lens_extras(self) -> dict[str, str | float | None]:
        return {
            "lens_design": self.lens_design,
            "cat_eye": self.cat_eye,
            "aperture_image": self.aperture_image,
            "lens_wavefront": self.lens_wavefront,
            "lens_lca_d": self.lens_lca_d,
            "lateral_ca": self.lateral_ca,
        }

    @property
    def fov_deg(self) -> float:
        """Horizontal field of view: 2·atan(aperture / (2·focal length))."""
        return math.degrees(2 * math.atan(self.horizontal_aperture_mm / (2 * self.focal_length_mm)))

    def lens(self) -> ThinLens | None:
        """The thin lens, or None for a pinhole camera (:data:`rays_vfx.params.PINHOLE_F_STOP`)."""
        if self.f_number == params.PINHOLE_F_STOP:
            return None
        return ThinLens(
            focal_length_mm=self.focal_length_mm,
            f_number=self.f_number,
            focus_distance_m=self.focus_distance_m,
            sensor_width_mm=self.horizontal_aperture_mm,
            blades=self.blades,
            blade_rotation_deg=self.blade_rotation_deg,
            anamorphic_squeeze=self.anamorphic_squeeze,
        )


@dataclass(frozen=True)
class ShotSettings:
    """A shot prim's job settings (empty strings / None where the shot does not say)."""

    input: str
    output: str
    frames: str
    camera: str | None
    eye: str | None
    time_code_offset: float
    input_colorspace: str
    output_colorspace: str
    #: How the input's depth is written (rays:shot:depthKind, rays:shot:depthUnitM).
    depth_kind: str = params.default("depth_kind")
    depth_unit_m: float = params.default("depth_unit_m")
    #: Visibility through the aperture for deep input (rays:shot:visibility, rays:shot:traceRays).
    visibility: str = params.default("visibility")
    trace_rays: int = params.default("trace_rays")
    #: Every eye the shot names: one, or one per eye of a stereo pair (:func:`view_of_eye` says which view).
    eyes: tuple[str, ...] = ()
    #: Every camera the shot names: one, or a stereo rig's two, each carrying its eye (RaysEyeAPI).
    cameras: tuple[str, ...] = ()


#: The view of a stereo EXR each eye sees, by its rays:eye:side (Nuke's and OpenEXR's usual view names).
VIEW_OF_SIDE = {"OD": "right", "OS": "left"}


def view_of_eye(prim: Usd.Prim) -> str:
    """The view an eye prim sees in a stereo pair: "right" for rays:eye:side OD, "left" for OS."""
    where = prim.GetStage().GetRootLayer().identifier
    side = str(_get(prim, "rays:eye:side", Usd.TimeCode.Default(), where))
    if side not in VIEW_OF_SIDE:
        raise InputError(f"{where}: {prim.GetPath()}.rays:eye:side = {side!r}: expected OD or OS")
    return VIEW_OF_SIDE[side]


def find_camera(stage: Usd.Stage, prim_path: str | None = None) -> Usd.Prim:
    """The camera at ``prim_path``, or the stage's only camera."""
    where = stage.GetRootLayer().identifier
    if prim_path:
        prim = stage.GetPrimAtPath(prim_path) if Sdf.Path.IsValidPathString(prim_path) else None
        if not prim or not prim.IsA(UsdGeom.Camera):
            raise InputError(f"{where}: no camera at {prim_path}")
        _check_applied_schemas(prim, where)
        return prim
    cameras = [p for p in stage.Traverse() if p.IsA(UsdGeom.Camera)]
    if not cameras:
        raise InputError(f"{where}: contains no UsdGeom.Camera")
    if len(cameras) > 1:
        raise InputError(
            f"{where}: has {len(cameras)} cameras; pick one with --camera: {[str(c.GetPath()) for c in cameras]}"
        )
    _check_applied_schemas(cameras[0], where)
    return cameras[0]


def _get(prim: Usd.Prim, name: str, time: Usd.TimeCode, where: str):
    """The attribute's value at ``time``, else the rays schema's default for it."""
    attribute = prim.GetAttribute(name)
    value = attribute.Get(time) if attribute else None
    if value is None:
        value = _schema_defaults().get(name)
    if value is None:
        raise InputError(f"{where}: {prim.GetPath()}.{name} has no value")
    return value


def _checked(
    prim: Usd.Prim, declared: str, time: Usd.TimeCode, where: str, scale: float = 1.0, attribute: str | None = None
):
    """The number the USD attribute of parameter ``declared`` holds (``attribute`` if it is another one), scaled to
    the declaration's unit and checked against it; an error names the stage, prim, attribute, authored value and
    time code."""
    declaration = params.param(declared)
    name = attribute or declaration.usd
    raw = _get(prim, name, time, where)
    try:
        value = float(raw) * scale
    except (TypeError, ValueError):
        raise InputError(f"{where}: {prim.GetPath()}.{name} = {raw!r}: expected a number") from None
    at = "default" if time.IsDefault() else f"time {time.GetValue():g}"
    return declaration.check(
        value if declaration.kind is float else raw,
        f"{where}: {prim.GetPath()}.{name} = {raw!r} at {at}, i.e. {declared}",
    )


def _token(prim: Usd.Prim, declared: str, time: Usd.TimeCode, where: str) -> str:
    """The text the USD attribute of parameter ``declared`` holds, checked against its declaration."""
    name = params.param(declared).usd
    return params.check(declared, str(_get(prim, name, time, where)), f"{where}: {prim.GetPath()}.{name}")


def camera_sample(prim: Usd.Prim, time_code: float) -> CameraSample:
    """Read the camera at ``time_code`` (interpolated between samples as USD does), converted to mm and m."""
    stage = prim.GetStage()
    where = stage.GetRootLayer().identifier
    time = Usd.TimeCode(time_code)
    mpu = meters_per_unit(stage)
    tenths_to_mm = mpu * 100.0
    focal = _checked(prim, "focal_length_mm", time, where, tenths_to_mm)
    h_aperture = _checked(prim, "sensor_width_mm", time, where, tenths_to_mm)
    v_aperture = _checked(prim, "sensor_width_mm", time, where, tenths_to_mm, attribute="verticalAperture")
    if float(_get(prim, "fStop", time, where)) == params.PINHOLE_F_STOP:  # the lens's aperture is not used
        return CameraSample(
            str(prim.GetPath()), time_code, focal, h_aperture, v_aperture, params.PINHOLE_F_STOP, math.inf
        )
    f_stop = _checked(prim, "f_number", time, where)
    focus = _checked(prim, "focus_distance_m", time, where, mpu)
    extras: dict[str, float] = {}
    if has_api(prim, "RaysLensAPI"):
        extras = _lens_extras(prim, time, where)
    return CameraSample(str(prim.GetPath()), time_code, focal, h_aperture, v_aperture, f_stop, focus, **extras)


def _lens_extras(prim: Usd.Prim, time: Usd.TimeCode, where: str) -> dict:
    return {
        "blades": _checked(prim, "blades", time, where),
        "blade_rotation_deg": _checked(prim, "blade_rotation_deg", time, where),
        "anamorphic_squeeze": _checked(prim, "anamorphic_squeeze", time, where),
        "cat_eye": _checked(prim, "cat_eye", time, where),
        "lens_lca_d": _checked(prim, "lens_lca_d", time, where),
        "lateral_ca": _checked(prim, "lateral_ca", time, where),
        **{
            name: _asset(prim, params.param(name).usd, time, where)
            for name in ("aperture_image", "lens_wavefront", "lens_design")
        },
    }


def _asset(prim: Usd.Prim, name: str, time: Usd.TimeCode, where: str) -> str | None:
    """An asset attribute's file, resolved as USD resolves it and held to the stage's :class:`FolderRule` (strict
    mode included); None where it is empty."""
    attribute = prim.GetAttribute(name)
    value = attribute.Get(time) if attribute else None
    if not value or not value.path:
        return None
    authored = value.path
    if _is_url(authored):
        raise InputError(f"{where}: {prim.GetPath()}.{name} = @{authored}@: URLs and schemes are not read")
    root = Path(prim.GetStage().GetRootLayer().realPath).resolve()
    rule = _RULES.get(str(root)) or FolderRule.for_stage(root, None)
    lexical = Path(os.path.normpath(os.path.abspath(value.resolvedPath or authored)))
    target = rule.check(authored, lexical, f"{where}: {prim.GetPath()}.{name} = @{authored}@")
    if not target.is_file():
        raise InputError(f"{where}: {prim.GetPath()}.{name} = @{authored}@: no such file ({target})")
    return str(target)


def eye_at(prim: Usd.Prim, time_code: float) -> tuple[Eye, tuple[float, ...], str, str]:
    """The eye authored with RaysEyeAPI on ``prim`` at ``time_code``: (eye, wavelengths, method, description)."""
    where = prim.GetStage().GetRootLayer().identifier
    if not has_api(prim, "RaysEyeAPI"):
        raise InputError(f"{where}: {prim.GetPath()} has no RaysEyeAPI applied")
    time = Usd.TimeCode(time_code)
    preset = str(_get(prim, "rays:eye:preset", time, where))
    if preset:
        wavefront, description = load_wavefront(preset)
    else:
        wavefront = _authored_wavefront(prim, time, where)
        description = f"{where}:{prim.GetPath()}"
    rho = _checked(prim, "stiles_crawford_rho", time, where)
    accommodation = _checked(prim, "accommodation_d", time, where)
    authored = prim.GetAttribute(params.param("pupil_mm").usd)
    eye = Eye(
        wavefront,
        _checked(prim, "pupil_mm", time, where)
        if authored and authored.HasAuthoredValue()
        else wavefront.pupil_diameter_mm,  # (the parameter's default: the measured pupil)
        math.inf if accommodation == 0 else 1.0 / accommodation,
        reference_wavelength_nm=wavefront.wavelength_nm or _checked(prim, "measurement_wavelength_nm", time, where),
        stiles_crawford=rho > 0,
        stiles_crawford_rho_per_mm2=rho if rho > 0 else None,
    )
    raw = _get(prim, "rays:eye:wavelengthsNm", time, where)
    wavelengths = params.wavelengths(list(raw), f"{where}: {prim.GetPath()}.rays:eye:wavelengthsNm = {list(raw)}")
    method = params.check(
        "method", str(_get(prim, "rays:eye:method", time, where)), f"{where}: {prim.GetPath()}.rays:eye:method"
    )
    return eye, wavelengths, method, description


def prescription_at(prim: Usd.Prim, time_code: float) -> Prescription | None:
    """The prescription the RaysEyeAPI prim's eye wears (rays:eye:rx at its vertex distance), None: none."""
    where = prim.GetStage().GetRootLayer().identifier
    time = Usd.TimeCode(time_code)
    text = str(_get(prim, params.param("rx").usd, time, where))
    if not text:
        return None
    vertex = _checked(prim, "vertex_mm", time, where)
    return parse_rx(text, vertex_mm=vertex, where=f"{where}: {prim.GetPath()}.{params.param('rx').usd}")


def _authored_wavefront(prim: Usd.Prim, time: Usd.TimeCode, where: str) -> Wavefront:
    indices = list(_get(prim, "rays:eye:zernikeIndices", time, where))
    values = list(_get(prim, "rays:eye:zernikeCoefficientsUm", time, where))
    if len(indices) != len(values):
        raise InputError(
            f"{where}: {prim.GetPath()} has {len(indices)} rays:eye:zernikeIndices but {len(values)} coefficients"
        )
    ordering = str(_get(prim, "rays:eye:ordering", time, where))
    from_j = nm_from_noll if ordering == "Noll" else nm_from_ansi
    coefficients = {}
    for j, c in zip(indices, values, strict=True):
        coefficients[from_j(int(j))] = float(c)
    return Wavefront(
        coefficients,
        _checked(prim, "measured_pupil_mm", time, where),
        _checked(prim, "measurement_wavelength_nm", time, where),
        source=f"{where}:{prim.GetPath()}",
    )


def find_shot(stage: Usd.Stage) -> Usd.Prim | None:
    """The prim with RaysShotAPI (at most one)."""
    where = stage.GetRootLayer().identifier
    for prim in stage.Traverse():
        _check_applied_schemas(prim, where)
    shots = [p for p in stage.Traverse() if has_api(p, "RaysShotAPI")]
    if len(shots) > 1:
        raise InputError(f"{where}: has {len(shots)} prims with RaysShotAPI; expected one")
    return shots[0] if shots else None


def shot_settings(prim: Usd.Prim) -> ShotSettings:
    """Read a RaysShotAPI prim; relative paths are resolved against its layer's folder."""
    where = prim.GetStage().GetRootLayer().identifier
    folder = Path(where).parent
    time = Usd.TimeCode.Default()

    def path(name: str) -> str:
        value = str(_get(prim, name, time, where))
        return str(folder / value) if value and not Path(value).is_absolute() else value

    def targets(name: str) -> tuple[str, ...]:
        relationship = prim.GetRelationship(name)
        return tuple(str(t) for t in relationship.GetTargets()) if relationship else ()

    def target(name: str) -> str | None:
        return next(iter(targets(name)), None)

    return ShotSettings(
        input=path("rays:shot:input"),
        output=path("rays:shot:output"),
        frames=str(_get(prim, "rays:shot:frames", time, where)),
        camera=target("rays:shot:camera"),
        eye=target("rays:shot:eye"),
        time_code_offset=float(_get(prim, "rays:shot:timeCodeOffset", time, where)),
        input_colorspace=str(_get(prim, "rays:shot:inputColorspace", time, where)),
        output_colorspace=str(_get(prim, "rays:shot:outputColorspace", time, where)),
        eyes=targets("rays:shot:eye"),
        cameras=targets("rays:shot:camera"),
        depth_kind=_token(prim, "depth_kind", time, where),
        depth_unit_m=_checked(prim, "depth_unit_m", time, where),
        visibility=_token(prim, "visibility", time, where),
        trace_rays=_checked(prim, "trace_rays", time, where),
    )
