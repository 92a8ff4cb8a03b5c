"""The example shots' generator makes stages that say what the README promises."""

import importlib.util
from pathlib import Path

import pytest

from rays_vfx.io.usd.folders import open_stage
from rays_vfx.io.usd.read import camera_sample, eye_at, find_camera, find_shot, shot_settings

GENERATOR = Path(__file__).parents[1] / "example_shots" / "make_example.py"


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    spec = importlib.util.spec_from_file_location("make_example", GENERATOR)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = tmp_path_factory.mktemp("shots")
    module.main(out)
    return out


def test_tin_toy_pulls_focus_from_the_toy_to_the_figure(shots):
    stage = open_stage(shots / "tin_toy" / "shot.usda")
    settings = shot_settings(find_shot(stage))
    assert settings.frames == "1001-1048" and settings.input.endswith("tin_toy/scene.exr")
    camera = find_camera(stage, settings.camera)
    first, middle, last = (camera_sample(camera, t) for t in (1001, 1024.5, 1048))
    assert first.fov_deg == pytest.approx(21 + 1 / 3, abs=1e-3) and first.f_number == pytest.approx(2.8)
    assert first.focal_length_mm == pytest.approx(100.0)  # a centimetre stage stores 100 tenths of a cm
    assert first.focus_distance_m == pytest.approx(1.2) and last.focus_distance_m == pytest.approx(3.5)
    assert 1 / middle.focus_distance_m == pytest.approx(0.5 * (1 / 1.2 + 1 / 3.5), abs=0.02)  # eased midpoint


def test_room_and_chart_have_one_eye_per_patient(shots):
    for name, fov, accommodation in (("room/room.usda", 46.0, 0.5), ("snellen/snellen.usda", 10.0, 1 / 6)):
        stage = open_stage(shots / name)
        assert camera_sample(find_camera(stage), 1).fov_deg == pytest.approx(fov)
        patients = [p.GetName() for p in stage.GetPrimAtPath("/Patients").GetChildren()]
        assert patients == ["AberrationFree", "Astigmatic", "PreLASIK", "PostLASIK", "Keratoconus"]
        for patient in patients:
            eye, _, _, _ = eye_at(stage.GetPrimAtPath(f"/Patients/{patient}"), 1)
            assert eye.accommodation_diopters == pytest.approx(accommodation)
            assert eye.pupil_diameter_mm == pytest.approx(5.0 if patient == "Keratoconus" else 5.7)
        pre, _, _, _ = eye_at(stage.GetPrimAtPath("/Patients/PreLASIK"), 1)
        assert pre.wavefront.power_vector().M == pytest.approx(-6.0)


@pytest.mark.parametrize("name", ["tin_toy/shot.usda", "room/room.usda", "snellen/snellen.usda"])
def test_example_shots_pass_usds_own_validators(shots, name):
    from pxr import Usd, UsdValidation

    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    errors = UsdValidation.ValidationContext(validators).Validate(Usd.Stage.Open(str(shots / name)))
    assert [e.GetMessage() for e in errors] == []


@pytest.mark.parametrize("name", ["tin_toy/shot.usda", "room/room.usda", "snellen/snellen.usda"])
def test_the_committed_shots_render_into_this_checkouts_renders_folder(name):
    """The stages name their outputs relative to themselves, so a checkout anywhere renders into its own renders/."""
    root = Path(__file__).parents[1]
    stage = open_stage(root / "example_shots" / name)
    shot = find_shot(stage)
    assert not Path(shot.GetAttribute("rays:shot:output").Get()).is_absolute()
    assert Path(shot_settings(shot).output).resolve().is_relative_to((root / "renders").resolve())
