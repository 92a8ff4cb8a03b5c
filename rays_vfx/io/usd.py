"""USD stages → optics and shot settings, per time code (``pxr`` from usd-core).

Units (UsdGeom.Camera; ``../shared/reference/optics_conventions.md``): focalLength and horizontal/verticalAperture
are in *tenths of a scene unit*, focusDistance and clippingRange in scene units, and the stage's metersPerUnit
converts scene units to metres. So millimetres = value × metersPerUnit × 100: a centimetre stage stores a 50 mm
lens as 50, a metre stage (Blender's export) as 0.5. fStop = 0 means no depth of field.

The rays schemas (``usd_schemas/``: RaysEyeAPI, RaysLensAPI, RaysShotAPI) are registered when this module is
imported. Registration after USD's schema registry has been built silently does nothing, so importing this
module after a stage was opened is checked and refused.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from pxr import Plug, Sdf, Usd, UsdGeom

from rays_vfx.errors import InputError, MissingFileError
from rays_vfx.io.wavefront_files import load_wavefront
from rays_vfx.optics.eye import Eye
from rays_vfx.optics.lens import ThinLens
from rays_vfx.optics.wavefront import Wavefront
from rays_vfx.optics.zernike import nm_from_ansi, nm_from_noll
from usd_schemas import PLUGIN_DIR

RAYS_SCHEMAS = ("RaysEyeAPI", "RaysLensAPI", "RaysShotAPI")

Plug.Registry().RegisterPlugins(str(PLUGIN_DIR))
if Usd.SchemaRegistry().FindAppliedAPIPrimDefinition("RaysEyeAPI") is None:  # pragma: no cover - import order
    raise ImportError(
        "rays_vfx USD schemas could not be registered: import rays_vfx.io.usd before opening any USD stage, or set "
        f"PXR_PLUGINPATH_NAME={PLUGIN_DIR}"
    )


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
    blades: int = 0
    blade_rotation_deg: float = 0.0
    anamorphic_squeeze: float = 1.0

    @property
    def fov_deg(self) -> float:
        """Horizontal field of view: 2·atan(aperture / (2·focal length))."""
        return math.degrees(2 * math.atan(self.horizontal_aperture_mm / (2 * self.focal_length_mm)))

    def lens(self) -> ThinLens | None:
        """The thin lens, or None when fStop = 0 (no depth of field)."""
        if self.f_number == 0:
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


def allowed_roots(root_layer: Path) -> list[Path]:
    """Folders a stage may read layers from: the root layer's own folder, and those in $RAYS_USD_ALLOWED_ROOTS
    (separated by the OS path separator)."""
    extra = [Path(p).resolve() for p in os.environ.get("RAYS_USD_ALLOWED_ROOTS", "").split(os.pathsep) if p]
    return [root_layer.resolve().parent, *extra]


def check_layer_paths(path: Path) -> None:
    """Refuse, before composing, a stage whose sublayers, references or payloads leave the allowed folders
    (a shot file from elsewhere must not make rays_vfx read arbitrary files)."""
    roots = allowed_roots(path)
    pending, seen = [path.resolve()], set()
    while pending:
        layer_path = pending.pop()
        if layer_path in seen:
            continue
        seen.add(layer_path)
        layer = Sdf.Layer.FindOrOpen(str(layer_path))
        if layer is None:
            raise InputError(f"{path}: cannot open layer {layer_path}")
        for asset in layer.GetCompositionAssetDependencies():
            target = (layer_path.parent / asset).resolve() if not Path(asset).is_absolute() else Path(asset).resolve()
            if not any(target.is_relative_to(root) for root in roots):
                raise InputError(
                    f"{path}: layer {layer_path.name} refers to {asset!r}, outside the allowed folders "
                    f"({', '.join(str(r) for r in roots)}; extend with RAYS_USD_ALLOWED_ROOTS)"
                )
            if target.is_file():
                pending.append(target)


def open_stage(path: Path | str) -> Usd.Stage:
    """Open a USD layer, with a clear error for a missing or unreadable file or one reaching outside the
    allowed folders."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"{path}: no such USD file")
    try:
        check_layer_paths(path)
        stage = Usd.Stage.Open(str(path))
    except InputError:
        raise
    except Exception as error:  # pxr raises Tf.ErrorException with a multi-line message
        raise InputError(f"{path}: cannot be opened as USD: {str(error).strip().splitlines()[-1]}") from None
    if stage is None:
        raise InputError(f"{path}: cannot be opened as USD")
    return stage


def meters_per_unit(stage: Usd.Stage) -> float:
    return float(UsdGeom.GetStageMetersPerUnit(stage))


def _check_applied_schemas(prim: Usd.Prim, stage_path: str) -> None:
    """A prim naming an API schema that is not registered is an error (USD would silently ignore it)."""
    listed = prim.GetMetadata("apiSchemas")
    names = list(listed.GetAddedOrExplicitItems()) if listed else []
    registry = Usd.SchemaRegistry()
    for name in names:
        if registry.FindAppliedAPIPrimDefinition(name.split(":")[0]) is None:
            raise InputError(f"{stage_path}: prim {prim.GetPath()} applies unregistered schema '{name}'")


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
    attribute = prim.GetAttribute(name)
    value = attribute.Get(time) if attribute else None
    if value is None:
        raise InputError(f"{where}: {prim.GetPath()}.{name} has no value")
    return value


def camera_sample(prim: Usd.Prim, time_code: float) -> CameraSample:
    """Read the camera at ``time_code`` (interpolated between samples as USD does), converted to mm and m."""
    stage = prim.GetStage()
    where = stage.GetRootLayer().identifier
    time = Usd.TimeCode(time_code)
    mpu = meters_per_unit(stage)
    tenths_to_mm = mpu * 100.0
    focal = float(_get(prim, "focalLength", time, where)) * tenths_to_mm
    h_aperture = float(_get(prim, "horizontalAperture", time, where)) * tenths_to_mm
    v_aperture = float(_get(prim, "verticalAperture", time, where)) * tenths_to_mm
    f_stop = float(_get(prim, "fStop", time, where))
    focus = float(_get(prim, "focusDistance", time, where)) * mpu
    if f_stop < 0 or not math.isfinite(f_stop):
        raise InputError(f"{where}: {prim.GetPath()}.fStop is {f_stop} at time {time_code}; it must be >= 0")
    if f_stop > 0 and not focus > 0:
        raise InputError(
            f"{where}: {prim.GetPath()}.focusDistance is {focus / mpu} at time {time_code}; it must be > 0"
        )
    extras: dict[str, float] = {}
    if prim.HasAPI("RaysLensAPI"):
        extras = _lens_extras(prim, time, where)
    return CameraSample(str(prim.GetPath()), time_code, focal, h_aperture, v_aperture, f_stop, focus, **extras)


def _lens_extras(prim: Usd.Prim, time: Usd.TimeCode, where: str) -> dict:
    if float(_get(prim, "rays:lens:catEye", time, where)) != 0:
        raise InputError(f"{where}: {prim.GetPath()}.rays:lens:catEye is not supported yet; set it to 0")
    bokeh = prim.GetAttribute("rays:lens:bokehKernel")
    if bokeh and bokeh.Get(time):
        raise InputError(f"{where}: {prim.GetPath()}.rays:lens:bokehKernel is not supported yet")
    return {
        "blades": int(_get(prim, "rays:lens:apertureBlades", time, where)),
        "blade_rotation_deg": float(_get(prim, "rays:lens:bladeRotationDeg", time, where)),
        "anamorphic_squeeze": float(_get(prim, "rays:lens:anamorphicSqueeze", time, where)),
    }


def eye_at(prim: Usd.Prim, time_code: float) -> tuple[Eye, tuple[float, ...], str, str]:
    """The eye authored with RaysEyeAPI on ``prim`` at ``time_code``: (eye, wavelengths, method, description)."""
    where = prim.GetStage().GetRootLayer().identifier
    if not prim.HasAPI("RaysEyeAPI"):
        raise InputError(f"{where}: {prim.GetPath()} has no RaysEyeAPI applied")
    time = Usd.TimeCode(time_code)
    preset = str(_get(prim, "rays:eye:preset", time, where))
    if preset:
        wavefront, description = load_wavefront(preset)
    else:
        wavefront = _authored_wavefront(prim, time, where)
        description = f"{where}:{prim.GetPath()}"
    rho = float(_get(prim, "rays:eye:stilesCrawfordRho", time, where))
    accommodation = float(_get(prim, "rays:eye:accommodationDiopters", time, where))
    eye = Eye(
        wavefront,
        float(_get(prim, "rays:eye:pupilDiameterMm", time, where)),
        math.inf if accommodation == 0 else 1.0 / accommodation,
        reference_wavelength_nm=wavefront.wavelength_nm
        or float(_get(prim, "rays:eye:measurementWavelengthNm", time, where)),
        stiles_crawford=rho > 0,
        stiles_crawford_rho_per_mm2=rho if rho > 0 else None,
    )
    wavelengths = tuple(float(w) for w in _get(prim, "rays:eye:wavelengthsNm", time, where))
    return eye, wavelengths, str(_get(prim, "rays:eye:method", time, where)), description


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
        float(_get(prim, "rays:eye:measuredPupilDiameterMm", time, where)),
        float(_get(prim, "rays:eye:measurementWavelengthNm", time, where)),
        source=f"{where}:{prim.GetPath()}",
    )


def find_shot(stage: Usd.Stage) -> Usd.Prim | None:
    """The prim with RaysShotAPI (at most one)."""
    where = stage.GetRootLayer().identifier
    for prim in stage.Traverse():
        _check_applied_schemas(prim, where)
    shots = [p for p in stage.Traverse() if p.HasAPI("RaysShotAPI")]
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

    def target(name: str) -> str | None:
        relationship = prim.GetRelationship(name)
        targets = relationship.GetTargets() if relationship else []
        return str(targets[0]) if targets else None

    return ShotSettings(
        input=path("rays:shot:input"),
        output=path("rays:shot:output"),
        frames=str(_get(prim, "rays:shot:frames", time, where)),
        camera=target("rays:shot:camera"),
        eye=target("rays:shot:eye"),
        time_code_offset=float(_get(prim, "rays:shot:timeCodeOffset", time, where)),
        input_colorspace=str(_get(prim, "rays:shot:inputColorspace", time, where)),
        output_colorspace=str(_get(prim, "rays:shot:outputColorspace", time, where)),
    )


def author_camera(
    stage: Usd.Stage,
    prim_path: str,
    *,
    focal_length_mm: float,
    horizontal_aperture_mm: float,
    vertical_aperture_mm: float,
    f_number: float,
    focus_distance_m: dict[float, float] | float,
) -> Usd.Prim:
    """Define a UsdGeom.Camera in the stage's own units (the inverse of :func:`camera_sample`); a dict of
    ``focus_distance_m`` is authored as time samples (time code → metres)."""
    mpu = meters_per_unit(stage)
    tenths_per_mm = 1.0 / (mpu * 100.0)
    camera = UsdGeom.Camera.Define(stage, prim_path)
    camera.CreateFocalLengthAttr(focal_length_mm * tenths_per_mm)
    camera.CreateHorizontalApertureAttr(horizontal_aperture_mm * tenths_per_mm)
    camera.CreateVerticalApertureAttr(vertical_aperture_mm * tenths_per_mm)
    camera.CreateFStopAttr(f_number)
    focus = camera.CreateFocusDistanceAttr()
    samples = focus_distance_m if isinstance(focus_distance_m, dict) else {Usd.TimeCode.Default(): focus_distance_m}
    for time, metres in samples.items():
        focus.Set(metres / mpu, time)
    return camera.GetPrim()
