"""Bad input matrix: every case ends in exit ≠ 0, one line on stderr naming the culprit, no traceback, no output
file, within 10 s (reliability_anchors.md §0)."""

import json
import time

import numpy as np
import pytest
from pxr import Usd

from rays_vfx.cli import main
from rays_vfx.io.synthetic import card_scene
from rays_vfx.io.usd.author import author_camera
from tests.conftest import rgbaz

LENS = ["--focal-length-mm", "50", "--fstop", "2", "--focus-distance-m", "3"]
TIME_LIMIT_S = 10.0


@pytest.fixture
def good_exr(write_exr):
    rgba, depth = card_scene(64, 36)
    return write_exr("good.exr", rgbaz(rgba, depth))


def check_refused(capsys, tmp_path, args, culprit: str, code: int | None = None) -> None:
    out = tmp_path / "out.exr"
    start = time.perf_counter()
    status = main([*args, "-o", str(out)] if "-o" not in args else args)
    elapsed = time.perf_counter() - start
    err = capsys.readouterr().err.strip()
    assert status != 0 and (code is None or status == code), (status, err)
    assert len(err.splitlines()) == 1 and "Traceback" not in err and err.startswith("rays-vfx: error:"), err
    assert culprit in err, err
    assert not out.exists() and not list(tmp_path.glob(".out*")), "partial output left behind"
    assert elapsed < TIME_LIMIT_S


@pytest.mark.parametrize("fraction", [0.01, 0.05, 0.1, 0.2, 0.35, 0.5, 0.65, 0.8, 0.9, 0.97, 0.995])
def test_truncated_exr(good_exr, tmp_path, capsys, fraction):
    data = good_exr.read_bytes()
    cut = tmp_path / "cut.exr"
    cut.write_bytes(data[: max(1, int(len(data) * fraction))])
    check_refused(capsys, tmp_path, ["render", str(cut), *LENS], "cut.exr")


@pytest.mark.parametrize("position", [0, 4, 40, 200, 400, 1000, 3000, -2000, -200])
def test_byte_damaged_exr(good_exr, tmp_path, capsys, position):
    data = bytearray(good_exr.read_bytes())
    for k in range(16):
        data[(position + k) % len(data)] ^= 0xA5
    damaged = tmp_path / "damaged.exr"
    damaged.write_bytes(bytes(data))
    out = tmp_path / "out.exr"
    status = main(["render", str(damaged), *LENS, "-o", str(out)])
    err = capsys.readouterr().err.strip()
    if status == 0:  # damage inside compressed pixel data can decode to other, valid pixels
        assert out.exists() and not err
        return
    assert len(err.splitlines()) == 1 and "Traceback" not in err and "damaged.exr" in err, err
    assert not out.exists()


def test_header_bomb_is_refused_before_allocating(good_exr, tmp_path, capsys):
    data = bytearray(good_exr.read_bytes())
    at = data.index(b"dataWindow\x00box2i\x00") + len(b"dataWindow\x00box2i\x00") + 4
    data[at + 8 : at + 16] = np.array([200_000, 200_000], dtype="<i4").tobytes()  # xMax, yMax
    bomb = tmp_path / "bomb.exr"
    bomb.write_bytes(bytes(data))
    check_refused(capsys, tmp_path, ["render", str(bomb), *LENS], "bomb.exr")


@pytest.mark.parametrize(
    ("mutate", "culprit"),
    [
        (lambda depth: depth.__setitem__((3, 4), np.nan), "depth is NaN in 1 pixel"),
        (lambda depth: depth.__setitem__((slice(0, 2), 5), -1.0), "negative or zero in 2 pixel"),
    ],
)
def test_bad_depth_values(write_exr, tmp_path, capsys, mutate, culprit):
    rgba, depth = card_scene(64, 36)
    mutate(depth)
    path = write_exr("bad_depth.exr", rgbaz(rgba, depth))
    check_refused(capsys, tmp_path, ["render", str(path), *LENS], culprit, code=2)


def test_missing_depth_and_missing_file(write_exr, tmp_path, capsys):
    rgba, _ = card_scene(32, 18)
    path = write_exr("flat.exr", {c: rgba[..., i] for i, c in enumerate("RGBA")})
    check_refused(capsys, tmp_path, ["render", str(path), *LENS], "missing a depth channel", code=2)
    check_refused(capsys, tmp_path, ["render", str(tmp_path / "gone.exr"), *LENS], "gone.exr", code=3)


@pytest.mark.parametrize(
    ("content", "culprit"),
    [
        ({"ordering": "Fringe", "pupil_diameter_mm": 6, "coefficients": {}}, "'ordering'"),
        ({"ordering": "OSA/ANSI", "pupil_diameter_mm": 6, "units": "mm", "coefficients": {}}, "micrometres"),
        ({"ordering": "OSA/ANSI", "coefficients": {"4": 0.1}}, "pupil_diameter_mm"),
        ({"ordering": "OSA/ANSI", "pupil_diameter_mm": 6, "coefficients": {"4": "NaN"}}, "is nan"),
        (
            {
                "kind": "shack_hartmann",
                "pupil_diameter_mm": 6,
                "lenslet_focal_length_mm": 7,
                "lenslets": [[0, 0, 1, 1]],
            },
            "lenslets give",
        ),
    ],
)
def test_bad_wavefront_files(good_exr, tmp_path, capsys, content, culprit):
    eye = tmp_path / "eye.json"
    eye.write_text(json.dumps(content))
    args = ["render", str(good_exr), "--eye", str(eye), "--fov-deg", "46", "--focus-distance-m", "2"]
    check_refused(capsys, tmp_path, args, culprit, code=2)


def usd_stage(tmp_path, name, **camera):
    stage = Usd.Stage.CreateNew(str(tmp_path / name))
    if camera:
        author_camera(stage, "/Cam", focal_length_mm=50, horizontal_aperture_mm=36, vertical_aperture_mm=20, **camera)
    stage.GetRootLayer().Save()
    return tmp_path / name


def test_bad_usd(good_exr, tmp_path, capsys):
    empty = usd_stage(tmp_path, "empty.usda")
    check_refused(
        capsys, tmp_path, ["render", "--usd", str(empty), str(good_exr), "--frames", "1"], "no UsdGeom.Camera"
    )
    stage = usd_stage(tmp_path, "cam.usda", f_number=2.0, focus_distance_m=3.0)
    args = ["render", "--usd", str(stage), "--camera", "/Wrong", str(good_exr), "--frames", "1"]
    check_refused(capsys, tmp_path, args, "no camera at /Wrong")
    negative = usd_stage(tmp_path, "neg.usda", f_number=2.0, focus_distance_m=-1.0)
    check_refused(capsys, tmp_path, ["render", "--usd", str(negative), str(good_exr), "--frames", "1"], "focusDistance")
    bogus = tmp_path / "bogus.usda"
    bogus.write_text(
        '#usda 1.0\ndef Camera "Cam" (\n    prepend apiSchemas = ["NotAnAPI"]\n)\n{\n    float focalLength = 50\n}\n'
    )
    check_refused(capsys, tmp_path, ["render", "--usd", str(bogus), str(good_exr), "--frames", "1"], "NotAnAPI")
    not_usd = tmp_path / "broken.usda"
    not_usd.write_text("#usda 1.0\ndef Camera (((\n")
    check_refused(capsys, tmp_path, ["render", "--usd", str(not_usd), str(good_exr), "--frames", "1"], "broken.usda")


def test_bad_colour_and_frames(good_exr, tmp_path, capsys):
    check_refused(capsys, tmp_path, ["render", str(good_exr), *LENS, "--ocio", "/no/config.ocio"], "/no/config.ocio")
    check_refused(capsys, tmp_path, ["render", str(good_exr), *LENS, "--input-colorspace", "Nope"], "'Nope'")
    out = str(tmp_path / "out.####.exr")
    check_refused(capsys, tmp_path, ["render", str(good_exr), *LENS, "--frames", "10-x", "-o", out], "'10-x'")
    check_refused(capsys, tmp_path, ["render", str(good_exr), *LENS, "--frames", "1-3"], "no frame pattern")


def test_usd_layers_outside_the_allowed_folders_are_refused(good_exr, tmp_path, capsys, monkeypatch):
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (outside / "cam.usda").write_text("#usda 1.0\n")
    shot_dir = tmp_path / "shot"
    shot_dir.mkdir()
    absolute = shot_dir / "absolute.usda"
    absolute.write_text(f"#usda 1.0\n(\n    subLayers = [@{outside / 'cam.usda'}@]\n)\n")
    args = ["render", "--usd", str(absolute), str(good_exr), "--frames", "1"]
    check_refused(capsys, tmp_path, args, "outside the allowed folders")
    monkeypatch.setenv("RAYS_USD_ALLOWED_ROOTS", str(outside))
    check_refused(capsys, tmp_path, args, "no UsdGeom.Camera")  # allowed now: fails later, for its own reason
    monkeypatch.delenv("RAYS_USD_ALLOWED_ROOTS")
    relative = shot_dir / "relative.usda"  # how shots reach ../../assets: an explicit relative path is allowed
    relative.write_text("#usda 1.0\n(\n    subLayers = [@../elsewhere/cam.usda@]\n)\n")
    check_refused(
        capsys, tmp_path, ["render", "--usd", str(relative), str(good_exr), "--frames", "1"], "no UsdGeom.Camera"
    )
    strict = ["render", "--usd", str(relative), str(good_exr), "--frames", "1", "--usd-allowed-roots", str(shot_dir)]
    check_refused(capsys, tmp_path, strict, "outside the allowed folders")
    variable = shot_dir / "variable.usda"  # an expression variable is resolved before the check, not after
    variable.write_text(
        f'#usda 1.0\n(\n    expressionVariables = {{ string WHERE = "{outside}" }}\n'
        '    subLayers = [@`"${WHERE}/cam.usda"`@]\n)\n'
    )
    check_refused(
        capsys,
        tmp_path,
        ["render", "--usd", str(variable), str(good_exr), "--frames", "1"],
        "outside the allowed folders",
    )
    (shot_dir / "ref.usda").write_text('#usda 1.0\ndef "X" ( references = @/etc/passwd@ ) {}\n')
    check_refused(
        capsys,
        tmp_path,
        ["render", "--usd", str(shot_dir / "ref.usda"), str(good_exr), "--frames", "1"],
        "'/etc/passwd'",
    )
    (shot_dir / "url.usda").write_text('#usda 1.0\ndef "X" ( references = @https://example.com/a.usda@ ) {}\n')
    check_refused(
        capsys,
        tmp_path,
        ["render", "--usd", str(shot_dir / "url.usda"), str(good_exr), "--frames", "1"],
        "URLs and schemes are not read",
    )
