import filecmp
import subprocess
import sys

import pytest
from pxr import Sdf, Usd, UsdGeom

from rays_vfx.errors import InputError, MissingFileError
from rays_vfx.io.usd.author import author_camera
from rays_vfx.io.usd.folders import open_stage
from rays_vfx.io.usd.read import camera_sample, eye_at, find_camera, find_shot, shot_settings
from rays_vfx.usd_schemas import PLUGIN_DIR


def camera_stage(path, *, meters_per_unit, focal_mm=50.0, aperture_mm=36.0, f_stop=2.8, focus_m=3.0, keys=None):
    """A stage with one camera authored in the stage's own units, as a DCC would export it."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    author_camera(
        stage,
        "/World/Cam",
        focal_length_mm=focal_mm,
        horizontal_aperture_mm=aperture_mm,
        vertical_aperture_mm=aperture_mm * 9 / 16,
        f_number=f_stop,
        focus_distance_m=keys or focus_m,
    )
    stage.GetRootLayer().Save()
    return stage


def test_centimetre_and_metre_stages_give_the_same_lens(tmp_path):
    cm = camera_stage(tmp_path / "cm.usda", meters_per_unit=0.01)
    m = camera_stage(tmp_path / "m.usda", meters_per_unit=1.0)
    assert m.GetPrimAtPath("/World/Cam").GetAttribute("focalLength").Get() == pytest.approx(0.5)  # Blender's export
    assert cm.GetPrimAtPath("/World/Cam").GetAttribute("focalLength").Get() == pytest.approx(50.0)
    lens_cm = camera_sample(find_camera(cm), 0).lens()
    lens_m = camera_sample(find_camera(m), 0).lens()
    assert lens_cm.focal_length_mm == pytest.approx(50.0) and lens_m.focal_length_mm == pytest.approx(50.0)
    assert lens_cm.focus_distance_m == pytest.approx(3.0) and lens_m.focus_distance_m == pytest.approx(3.0)
    assert lens_cm.coc_diameter_px(1.2, 1920) == pytest.approx(lens_m.coc_diameter_px(1.2, 1920))
    assert camera_sample(find_camera(cm), 0).fov_deg == pytest.approx(39.5978, abs=1e-3)


def test_time_samples_interpolate(tmp_path):
    stage = camera_stage(tmp_path / "keys.usda", meters_per_unit=0.01, keys={1001: 1.0, 1011: 3.0})
    camera = find_camera(stage, "/World/Cam")
    assert camera_sample(camera, 1006).focus_distance_m == pytest.approx(2.0)
    assert camera_sample(camera, 990).focus_distance_m == pytest.approx(1.0)  # held before the first key


def test_no_depth_of_field_and_bad_cameras(tmp_path):
    stage = camera_stage(tmp_path / "pinhole.usda", meters_per_unit=1.0, f_stop=0.0)
    assert camera_sample(find_camera(stage), 0).lens() is None
    with pytest.raises(InputError, match="no camera at /World/Nope"):
        find_camera(stage, "/World/Nope")
    empty = Usd.Stage.CreateNew(str(tmp_path / "empty.usda"))
    with pytest.raises(InputError, match="contains no UsdGeom.Camera"):
        find_camera(empty)
    negative = camera_stage(tmp_path / "neg.usda", meters_per_unit=1.0, focus_m=-2.0)
    with pytest.raises(InputError, match=r"/World/Cam.focusDistance = -2.0 at time 0"):
        camera_sample(find_camera(negative), 0)
    with pytest.raises(MissingFileError):
        open_stage(tmp_path / "missing.usda")


def test_eye_and_lens_schemas_apply_and_read(tmp_path):
    stage = camera_stage(tmp_path / "eye.usda", meters_per_unit=0.01)
    camera = stage.GetPrimAtPath("/World/Cam")
    assert camera.CanApplyAPI("RaysLensAPI") and camera.ApplyAPI("RaysLensAPI")
    camera.GetAttribute("rays:lens:apertureBlades").Set(6)
    camera.GetAttribute("rays:lens:bladeRotationDeg").Set(15.0)
    eye = stage.DefinePrim("/Patients/GG", "Scope")
    eye.ApplyAPI("RaysEyeAPI")
    eye.GetAttribute("rays:eye:zernikeIndices").Set([4, 5, 7])
    eye.GetAttribute("rays:eye:zernikeCoefficientsUm").Set([0.3, -0.2, 0.05])
    eye.GetAttribute("rays:eye:measuredPupilDiameterMm").Set(6.0)
    eye.GetAttribute("rays:eye:pupilDiameterMm").Set(5.7)
    accommodation = eye.GetAttribute("rays:eye:accommodationDiopters")
    accommodation.Set(0.5, 1001)
    accommodation.Set(2.5, 1011)
    stage.GetRootLayer().Save()

    reopened = open_stage(tmp_path / "eye.usda")
    lens = camera_sample(find_camera(reopened), 0).lens()
    assert (lens.blades, lens.blade_rotation_deg) == (6, 15.0)
    seen, wavelengths, method, _ = eye_at(reopened.GetPrimAtPath("/Patients/GG"), 1006)
    assert dict(seen.wavefront.coefficients_um) == pytest.approx({(2, 0): 0.3, (2, 2): -0.2, (3, -1): 0.05})
    assert seen.pupil_diameter_mm == pytest.approx(5.7) and seen.accommodation_diopters == pytest.approx(1.5)
    assert wavelengths == (450.0, 550.0, 610.0) and method == "ray"
    assert seen.stiles_crawford_rho_per_mm2 == pytest.approx(0.041)


def test_an_unregistered_schema_fails_loudly(tmp_path):
    path = tmp_path / "bogus.usda"
    path.write_text(
        '#usda 1.0\n( metersPerUnit = 1 )\ndef Camera "Cam" ( prepend apiSchemas = ["RaysEyeApiTypo"] )\n'
        "{\n    float focalLength = 0.5\n}\n"
    )
    with pytest.raises(InputError, match="applies unregistered schema 'RaysEyeApiTypo'"):
        find_camera(open_stage(path))


def test_shot_prim_settings_resolve_relative_paths(tmp_path):
    stage = camera_stage(tmp_path / "shot.usda", meters_per_unit=0.01)
    shot = stage.DefinePrim("/Shot", "Scope")
    shot.ApplyAPI("RaysShotAPI")
    shot.GetAttribute("rays:shot:input").Set("in/scene.exr")
    shot.GetAttribute("rays:shot:output").Set("/abs/out.####.exr")
    shot.GetAttribute("rays:shot:frames").Set("1001-1010x3")
    shot.GetRelationship("rays:shot:camera").SetTargets([Sdf.Path("/World/Cam")])
    stage.GetRootLayer().Save()
    reopened = open_stage(tmp_path / "shot.usda")
    settings = shot_settings(find_shot(reopened))
    assert settings.input == str(tmp_path / "in/scene.exr") and settings.output == "/abs/out.####.exr"
    assert settings.frames == "1001-1010x3" and settings.camera == "/World/Cam" and settings.eye is None


def test_generated_schema_files_match_schema_usda(tmp_path):
    (tmp_path / "plugInfo.json").write_text((PLUGIN_DIR / "plugInfo.json").read_text())
    subprocess.run(
        [sys.executable, "-m", "pxr.Usd.usdGenSchema", str(PLUGIN_DIR / "schema.usda"), str(tmp_path)],
        check=True,
        capture_output=True,
    )
    for name in ("plugInfo.json", "generatedSchema.usda"):
        assert filecmp.cmp(tmp_path / name, PLUGIN_DIR / name, shallow=False), f"{name} drifted from schema.usda"
