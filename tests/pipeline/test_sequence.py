import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom

from rays_vfx.cli import main
from rays_vfx.errors import InputError
from rays_vfx.io.exr import read_parts
from rays_vfx.io.sequence import frame_path, is_sequence, parse_frames
from rays_vfx.io.synthetic import Card, card_scene
from rays_vfx.io.usd.author import author_camera
from rays_vfx.pipeline.executors import run_frames
from rays_vfx.pipeline.frame import shared_banks
from tests.conftest import camera_stage, lens_graph, rgbaz

NEAR_M, FAR_M = 1.5, 4.0
CARDS = (Card(NEAR_M, (0.3, 0.5), (0.25, 0.5), (0.9, 0.4, 0.2), round=False),
         Card(FAR_M, (0.72, 0.5), (0.25, 0.5), (0.2, 0.5, 0.9), round=False))  # fmt: skip


def test_patterns_and_ranges():
    for pattern in ("out.####.exr", "out.%04d.exr", "out.$F4.exr"):
        assert is_sequence(pattern) and frame_path(pattern, 7).name == "out.0007.exr"
    assert not is_sequence("still.exr") and frame_path("still.exr", 1001).name == "still.exr"
    assert frame_path("renders/scene_50mm_f1.4_3m.exr", 3).name == "scene_50mm_f1.4_3m.exr"
    assert parse_frames("1001-1010x3") == [1001, 1004, 1007, 1010]
    assert parse_frames("1,5,10-12") == [1, 5, 10, 11, 12]
    for bad in ("10-x", "", "a-b"):
        with pytest.raises(InputError, match="bad frame range"):
            parse_frames(bad)


def sharpness(image: np.ndarray, box: tuple[slice, slice]) -> float:
    """Mean gradient magnitude of the luminance inside ``box``: high when in focus."""
    luma = image[..., :3].mean(axis=-1)[box]
    gy, gx = np.gradient(luma)
    return float(np.hypot(gx, gy).mean())


@pytest.fixture
def rack_focus_shot(tmp_path, write_exr):
    """A still frame and a centimetre stage pulling focus from the near card to the far card over 5 frames."""
    rgba, depth = card_scene(192, 108, cards=CARDS, focal_length_mm=100.0, sensor_width_mm=37.7, highlights=0)
    rows, cols = np.indices(depth.shape)
    checker = ((rows // 2 + cols // 2) % 2).astype(np.float32)  # fine detail that any blur removes
    on_cards = depth < 10
    rgba[on_cards, :3] *= (0.4 + 0.6 * checker[on_cards])[:, None]
    still = write_exr("scene.exr", rgbaz(rgba, depth))
    stage = Usd.Stage.CreateNew(str(tmp_path / "shot.usda"))
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    keys = {1001 + i: 1 / ((1 - i / 4) / NEAR_M + (i / 4) / FAR_M) for i in range(5)}  # linear in diopters
    author_camera(
        stage,
        "/World/Cam",
        focal_length_mm=100.0,
        horizontal_aperture_mm=37.7,
        vertical_aperture_mm=21.2,
        f_number=2.8,
        focus_distance_m=keys,
    )
    shot = stage.DefinePrim("/Shot", "Scope")
    shot.ApplyAPI("RaysShotAPI")
    shot.GetAttribute("rays:shot:input").Set("scene.exr")
    shot.GetAttribute("rays:shot:output").Set("out/rack.####.exr")
    shot.GetAttribute("rays:shot:frames").Set("1001-1005")
    shot.GetRelationship("rays:shot:camera").SetTargets([Sdf.Path("/World/Cam")])
    stage.GetRootLayer().Save()
    (tmp_path / "out").mkdir()
    return tmp_path / "shot.usda", still


def test_rack_focus_moves_the_focus_plane_as_keyed(rack_focus_shot, capsys):
    shot, _ = rack_focus_shot
    assert main(["render", str(shot)]) == 0
    out = capsys.readouterr().out
    assert "5 frame(s), 5 DPSF bank(s) built" in out
    near_box, far_box = (slice(35, 73), slice(45, 70)), (slice(35, 73), slice(126, 151))
    near, far = [], []
    for frame in range(1001, 1006):
        (part,) = read_parts(shot.parent / f"out/rack.{frame:04d}.exr")
        near.append(sharpness(part.pixels, near_box))
        far.append(sharpness(part.pixels, far_box))
    # the focus travels from near to far: the near card only loses detail, the far card only gains it
    assert np.all(np.diff(near) < 0.01 * near[0]) and np.all(np.diff(far) > -0.01 * far[-1])
    assert int(np.argmax(near)) == 0 and int(np.argmax(far)) == 4
    assert near[0] > 3 * near[-1] and far[-1] > 3 * far[0]
    (first,) = read_parts(shot.parent / "out/rack.1001.exr")
    assert first.spec.getattribute("rays:focusDistanceM") == pytest.approx(NEAR_M)


def test_command_line_overrides_and_bank_reuse(rack_focus_shot, tmp_path, capsys):
    shot, still = rack_focus_shot
    args = ["render", "--usd", str(shot), str(still), "-o", str(tmp_path / "o.%04d.exr"), "--frames", "1003-1003"]
    assert main(args) == 0 and (tmp_path / "o.1003.exr").exists()
    lens = {"focal_length_mm": 100.0, "f_number": 2.8, "focus_distance_m": 2.0, "sensor_width_mm": 37.7}
    graph = lens_graph(still, tmp_path / "same.$F4.exr", **lens)
    builds = shared_banks().builds
    reports = list(run_frames(graph, [1, 2, 3]))
    assert len(reports) == 3 and shared_banks().builds == builds + 1  # the optics did not change: one bank
    capsys.readouterr()


def test_zero_f_stop_passes_frames_through(tmp_path, write_exr, capsys):
    rgba, depth = card_scene(64, 36, cards=CARDS, highlights=0)
    still = write_exr("scene.exr", rgbaz(rgba, depth))
    stage = camera_stage(tmp_path / "pinhole.usda", f_number=0.0, focus_distance_m=3.0)
    stage.GetRootLayer().Save()
    out = tmp_path / "o.exr"
    assert main(["render", "--usd", str(tmp_path / "pinhole.usda"), str(still), "-o", str(out), "--frames", "1"]) == 0
    assert "no depth of field: passed through" in capsys.readouterr().out
    assert np.allclose(read_parts(out)[0].pixels, read_parts(still)[0].pixels)


def test_several_frames_need_an_output_pattern(rack_focus_shot, tmp_path, capsys):
    shot, still = rack_focus_shot
    args = ["render", "--usd", str(shot), str(still), "-o", str(tmp_path / "one.exr"), "--frames", "1001-1002"]
    assert main(args) == 2
    assert "has no frame pattern" in capsys.readouterr().err
    assert main(["render", "--usd", str(shot), str(still), "-o", str(tmp_path / "x.####.exr"), "--frames", "9-x"]) == 2
    assert main(["render", "--usd", str(shot), "--camera", "/Nope", str(still), "-o", "x.exr"]) == 2
    assert "no camera at /Nope" in capsys.readouterr().err


def test_rerun_resumes_skipping_complete_frames_and_redoing_the_rest(tmp_path, write_exr):
    rgba, depth = card_scene(96, 54, cards=CARDS, highlights=0)
    still = write_exr("scene.exr", rgbaz(rgba, depth))
    out = str(tmp_path / "out" / "f.####.exr")

    def job(focus_m: float, overwrite: bool = False) -> list[str]:
        graph = lens_graph(still, out, focal_length_mm=50, f_number=2.0, focus_distance_m=focus_m)
        return [status for _, status, _ in run_frames(graph, [1, 2, 3], overwrite=overwrite)]

    assert job(2.0) == ["rendered"] * 3
    first = (tmp_path / "out" / "f.0002.exr").read_bytes()
    assert job(2.0) == ["up to date"] * 3
    (tmp_path / "out" / "f.0003.exr").write_bytes(first[:100])  # a damaged frame is rendered again
    stale = tmp_path / "out" / ".f.0001.tmp999999999.exr"  # left by a killed writer
    stale.write_bytes(b"partial")
    assert job(2.0) == ["up to date", "up to date", "rendered"]
    assert not stale.exists()
    assert (tmp_path / "out" / "f.0002.exr").read_bytes() == first  # untouched
    assert job(2.5) == ["rendered"] * 3  # the optics changed
    assert job(2.5, overwrite=True) == ["rendered"] * 3
    (part,) = read_parts(tmp_path / "out" / "f.0001.exr")
    assert len(part.spec.getattribute("rays:inputHash")) == 40 and part.spec.getattribute("rays:software")


def test_a_shot_sublayering_its_camera_from_an_asset_folder_renders(tmp_path, write_exr):
    """The usual production layout: shots/sq010/sh0010/shot.usda sublayers ../../../assets/cam.usda."""
    from pxr import Sdf

    assets = tmp_path / "assets"
    assets.mkdir()
    camera_stage = Usd.Stage.CreateNew(str(assets / "cam.usda"))
    author_camera(
        camera_stage,
        "/World/Cam",
        focal_length_mm=50,
        horizontal_aperture_mm=36,
        vertical_aperture_mm=20.25,
        f_number=2,
        focus_distance_m={1: 2.0, 3: 4.0},
    )
    camera_stage.GetRootLayer().Save()
    shot_dir = tmp_path / "shots" / "sq010" / "sh0010"
    shot_dir.mkdir(parents=True)
    rgba, depth = card_scene(64, 36)
    write_exr("plate.exr", rgbaz(rgba, depth))
    layer = Sdf.Layer.CreateNew(str(shot_dir / "shot.usda"))
    layer.subLayerPaths.append("../../../assets/cam.usda")
    layer.Save()
    out = tmp_path / "out" / "f.####.exr"
    assert (
        main(
            [
                "render",
                "--usd",
                str(shot_dir / "shot.usda"),
                str(tmp_path / "plate.exr"),
                "-o",
                str(out),
                "--frames",
                "1-3",
                "--fstop",
                "4",
            ]
        )
        == 0
    )
    (part,) = read_parts(frame_path(str(out), 2))
    assert part.spec.getattribute("rays:usdStage") == str((shot_dir / "shot.usda").resolve())
    assert part.spec.getattribute("rays:usdCamera") == "/World/Cam"
    assert part.spec.getattribute("rays:usdTimeCode") == pytest.approx(2.0)
    assert part.spec.getattribute("rays:focusDistanceM") == pytest.approx(3.0)
    assert part.spec.getattribute("rays:fNumber") == pytest.approx(4.0)  # the flag overrides the stage's 2
    assert part.spec.getattribute("rays:overrides") == "--fstop=4.0"


def test_a_sequence_logged_to_a_file_has_one_plain_line_per_frame(tmp_path, write_exr):
    import subprocess
    import sys

    rgba, depth = card_scene(64, 36)
    plate = write_exr("plate.exr", rgbaz(rgba, depth))
    log = tmp_path / "farm.log"
    with open(log, "wb") as stream:
        code = subprocess.run(
            [
                sys.executable,
                "-m",
                "rays_vfx",
                "render",
                str(plate),
                "-o",
                str(tmp_path / "o.####.exr"),
                "--frames",
                "1-3",
                "--focal-length-mm",
                "50",
                "--fstop",
                "2",
                "--focus-distance-m",
                "3",
            ],
            stdout=stream,
            stderr=stream,
        ).returncode
    text = log.read_bytes()
    assert code == 0 and b"\r" not in text and b"\x1b" not in text
    assert text.decode().count("planes,") == 3
    assert (
        subprocess.run(
            [
                sys.executable,
                "-m",
                "rays_vfx",
                "-q",
                "render",
                str(plate),
                "-o",
                str(tmp_path / "q.####.exr"),
                "--frames",
                "1-3",
                "--focal-length-mm",
                "50",
                "--fstop",
                "2",
                "--focus-distance-m",
                "3",
            ],
            capture_output=True,
        ).stdout
        == b""
    )


def test_help_is_quick_shows_examples_and_exit_codes():
    import subprocess
    import sys
    import time

    start = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", "rays_vfx", "render", "--help"], capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    assert result.returncode == 0 and "examples:" in result.stdout and "exit codes:" in result.stdout
    text = " ".join(result.stdout.split())  # argparse wraps lines
    assert "RAYS_MEMORY_BUDGET_MB" in text and "(default: 1.5)" in text and "--anamorphic-squeeze" in text
    assert elapsed < 1.0  # about 0.1 s here; the interpreter's own start is most of it
