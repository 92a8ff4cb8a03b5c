"""Red-team cases: an input is never written, no non-finite frame is ever written, every bad value is named in one
line with a documented exit code, nothing hangs, and resume checks what it skips."""

from __future__ import annotations

import hashlib
import json
import os
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd, UsdGeom

from rays_vfx.cli import main
from rays_vfx.io.exr import read_parts
from rays_vfx.io.synthetic import card_scene
from rays_vfx.io.usd.author import author_camera
from tests.conftest import camera_stage, rgbaz

LENS = ["--focal-length-mm", "50", "--fstop", "2", "--focus-distance-m", "3"]
TIME_LIMIT_S = 10.0
DOCUMENTED = {2, 3, 4, 75}


def digest(path: Path) -> str:
    return hashlib.sha1(path.read_bytes()).hexdigest()


def snapshot(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): digest(p) for p in sorted(folder.rglob("*")) if p.is_file()}


def refused(capsys, folder: Path, args: list[str], culprit: str, code: int = 2) -> str:
    """Run the CLI; require ``code``, one line naming ``culprit``, no traceback, under the time limit, and the
    folder exactly as it was (no output, no temporary, no input touched)."""
    before = snapshot(folder)
    start = time.perf_counter()
    status = main(args)
    elapsed = time.perf_counter() - start
    err = capsys.readouterr().err.strip()
    assert status == code, (status, err)
    assert len(err.splitlines()) == 1 and "Traceback" not in err and err.startswith("rays-vfx: error:"), err
    assert culprit in err, err
    assert snapshot(folder) == before, "a file was written, left behind or changed"
    assert elapsed < TIME_LIMIT_S
    return err


def float_exr(path: Path, channels: dict[str, np.ndarray]) -> Path:
    """An EXR with every channel float32 (half would turn huge values into inf)."""
    import OpenImageIO as oiio

    from rays_vfx.io.exr import write_parts

    height, width = next(iter(channels.values())).shape
    spec = oiio.ImageSpec(width, height, len(channels), oiio.FLOAT)
    spec.channelnames = tuple(channels)
    write_parts(path, [spec], [np.stack(list(channels.values()), axis=-1)])
    return path


@pytest.fixture
def plate(write_exr):
    rgba, depth = card_scene(64, 36)
    return write_exr("plate.exr", rgbaz(rgba, depth))


# --- inputs are read-only --------------------------------------------------------------------------------------


def test_output_equal_to_the_input_is_refused_in_every_spelling(plate, tmp_path, capsys):
    folder = plate.parent
    for spelling in (str(plate), f"{folder}/./plate.exr", f"{folder}/sub/../plate.exr"):
        refused(capsys, folder, ["render", str(plate), "-o", spelling, *LENS], "never writes over its inputs")
    (folder / "link.exr").symlink_to(plate)
    refused(capsys, folder, ["render", str(plate), "-o", str(folder / "link.exr"), *LENS], "is the input")
    os.link(plate, folder / "hard.exr")
    refused(capsys, folder, ["render", str(plate), "-o", str(folder / "hard.exr"), *LENS], "is the input")


def test_output_pattern_equal_to_the_input_pattern_is_refused(write_exr, tmp_path, capsys):
    rgba, depth = card_scene(32, 18)
    for frame in (1, 2, 3):
        write_exr(f"plate.{frame:04d}.exr", rgbaz(rgba, depth))
    pattern = str(tmp_path / "plate.####.exr")
    refused(
        capsys,
        tmp_path,
        ["render", pattern, "-o", str(tmp_path / "plate.%04d.exr"), "--frames", "1-3", *LENS],
        "never writes over its inputs",
    )
    still = write_exr("still.exr", rgbaz(rgba, depth))  # a still feeding every frame is an input of each
    refused(
        capsys, tmp_path, ["render", str(still), "-o", str(tmp_path / "still.exr"), "--frames", "1-3", *LENS], "output"
    )


def test_graph_writing_its_own_read_is_refused(plate, tmp_path, capsys):
    graph = {
        "schema": "rays_vfx.Graph.2",
        "nodes": {
            "read": {"type": "Read", "params": {"path": "plate.exr"}},
            "lens": {"type": "Camera"},
            "bank": {"type": "DPSFBank", "inputs": {"optics": "lens", "plate": "read"}},
            "defocus": {"type": "Defocus", "inputs": {"plate": "read", "bank": "bank", "optics": "lens"}},
            "write": {
                "type": "Write",
                "params": {"path": "plate.exr"},
                "inputs": {"image": "defocus", "plate": "read", "optics": "lens", "bank": "bank"},
            },
        },
        "outputs": ["write"],
    }
    (tmp_path / "g.json").write_text(json.dumps(graph))
    refused(capsys, tmp_path, ["run", str(tmp_path / "g.json")], "never writes over its inputs")


def test_usd_shot_writing_over_its_input_is_refused(plate, tmp_path, capsys):
    stage = camera_stage(tmp_path / "shot.usda")
    shot = stage.DefinePrim("/Shot", "Scope")
    shot.ApplyAPI("RaysShotAPI")
    shot.GetAttribute("rays:shot:input").Set("plate.exr")
    shot.GetAttribute("rays:shot:output").Set("plate.exr")
    shot.GetAttribute("rays:shot:frames").Set("1")
    stage.GetRootLayer().Save()
    refused(capsys, tmp_path, ["render", str(tmp_path / "shot.usda")], "never writes over its inputs")
    refused(
        capsys,
        tmp_path,
        [
            "render",
            "--usd",
            str(tmp_path / "shot.usda"),
            str(plate),
            "-o",
            str(tmp_path / "shot.usda"),
            "--frames",
            "1",
        ],
        "is the input",
    )


# --- no non-finite frame ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("flags", "culprit"),
    [
        (["--blades", "6", "--blade-rotation-deg", "nan"], "--blade-rotation-deg: must be a finite number"),
        (["--depth-unit-m", "-1"], "--depth-unit-m: must be in"),
        (["--depth-unit-m", "0"], "--depth-unit-m"),
        (["--depth-unit-m", "nan"], "--depth-unit-m"),
        (["--fstop", "1e-6"], "--fstop"),
        (["--coc-step-px", "1e-310"], "--coc-step-px"),
        (["--coc-step-px", "inf"], "--coc-step-px"),
        (["--coc-step-px", "1e-6", "--max-planes", "100000000"], "--coc-step-px"),
        (["--max-planes", "100000000"], "--max-planes"),
        (["--blades", "2"], "--blades: must be in [0, 64] but not 1, 2"),
        (["--anamorphic-squeeze", "0.5"], "--anamorphic-squeeze"),
        (["--focal-length-mm", "1e300"], "--focal-length-mm"),
        (["--sensor-width-mm", "abc"], "--sensor-width-mm: expected a number"),
        (["--frames", "1001 1002"], "bad frame range"),
        (["--frames", "1001-1010:2"], "1001-1010x2"),
        (["--workers", "0"], "--workers"),
        (["--display", "nope"], "OCIO display 'nope'"),  # checked even where an EXR output needs no display
        (["--view", "nope"], "OCIO view 'nope'"),
    ],
)
def test_bad_flags_are_named(plate, tmp_path, capsys, flags, culprit):
    args = ["render", str(plate), "-o", str(tmp_path / "out.####.exr" if "--frames" in flags else "out.exr")]
    refused(capsys, plate.parent, [*args, *LENS, *flags], culprit)


def test_an_unknown_output_format_is_refused_before_any_frame(plate, tmp_path, capsys):
    refused(
        capsys,
        plate.parent,
        ["render", str(plate), "-o", str(tmp_path / "out.xyz"), *LENS],
        "unsupported output format '.xyz'",
    )


def test_huge_blur_is_refused_with_the_value_to_change(plate, tmp_path, capsys):
    flags = ["--focal-length-mm", "5000", "--fstop", "0.5", "--focus-distance-m", "100"]
    refused(capsys, plate.parent, ["render", str(plate), "-o", str(tmp_path / "o.exr"), *flags], "change")


@pytest.mark.parametrize(
    ("mutate", "culprit"),
    [
        (lambda rgba, depth: rgba.__setitem__((slice(4, 10), slice(4, 10), 3), 1e30), "alpha outside [0, 1]"),
        (lambda rgba, depth: rgba.__setitem__((5, 5, slice(0, 3)), 3e38), "colour beyond"),
        (lambda rgba, depth: depth.__setitem__((2, 2), 1e-30), "depth under 0.1 mm"),
        (lambda rgba, depth: rgba.__setitem__((..., 3), 0.0), "every pixel is transparent"),
    ],
)
def test_absurd_pixels_are_refused(write_exr, tmp_path, capsys, mutate, culprit):
    rgba, depth = card_scene(48, 27)
    mutate(rgba, depth)
    path = float_exr(tmp_path / "bad.exr", rgbaz(rgba, depth))
    err = refused(capsys, tmp_path, ["render", str(path), "-o", str(tmp_path / "o.exr"), *LENS], culprit)
    assert "bad.exr" in err


# --- bad files -------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("entry", "culprit"),
    [
        (
            {"ordering": "OSA/ANSI", "pupil_diameter_mm": 6, "coefficients": {str(j): 0.01 for j in range(1000)}},
            "Zernike terms",
        ),
        ({"ordering": "OSA/ANSI", "pupil_diameter_mm": 6, "coefficients": {"200,0": 0.1}}, "order 200"),
        ({"ordering": "OSA/ANSI", "pupil_diameter_mm": "abc", "coefficients": {}}, "pupil_diameter_mm"),
        ({"ordering": "OSA/ANSI", "pupil_diameter_mm": 6, "coefficients": {"4": "x"}}, "not a number"),
        (
            {
                "kind": "shack_hartmann",
                "pupil_diameter_mm": 6,
                "lenslet_focal_length_mm": 7,
                "max_order": "abc",
                "lenslets": [[0, 0, 1, 1]],
            },
            "max_order",
        ),
        (
            {
                "kind": "shack_hartmann",
                "pupil_diameter_mm": 6,
                "lenslet_focal_length_mm": 7,
                "max_order": 0,
                "lenslets": [[0, 0, 1, 1]],
            },
            "max_order",
        ),
        (
            {
                "kind": "shack_hartmann",
                "pupil_diameter_mm": 6,
                "lenslet_focal_length_mm": 7,
                "max_order": 2,
                "lenslets": [["a", 0, 1, 1]] * 10,
            },
            "rows of four numbers",
        ),
        (
            {
                "kind": "shack_hartmann",
                "pupil_diameter_mm": 6,
                "lenslet_focal_length_mm": 7,
                "max_order": 4,
                "lenslets": [[0.5, 0.5, 1, 1]] * 40,
            },
            "do not span the pupil",
        ),
    ],
)
def test_bad_eye_files_are_named(plate, tmp_path, capsys, entry, culprit):
    eye = tmp_path / "eye.json"
    eye.write_text(json.dumps(entry))
    args = [
        "render",
        str(plate),
        "-o",
        str(tmp_path / "o.exr"),
        "--eye",
        str(eye),
        "--fov-deg",
        "46",
        "--focus-distance-m",
        "2",
    ]
    refused(capsys, tmp_path, args, culprit)


def test_dpsf_span_and_view_are_checked(tmp_path, capsys):
    base = ["dpsf", "--eye", "myope_3d", "--width-px", "640", "--focus-distance-m", "2", "-o", str(tmp_path / "b.exr")]
    refused(capsys, tmp_path, [*base, "--fov-deg", "46", "--near-d", "1e6"], "--near-d")
    refused(capsys, tmp_path, [*base, "--fov-deg", "0.001"], "--fov-deg")


@pytest.mark.parametrize(
    ("graph", "culprit"),
    [
        ({"schema": "rays_vfx.Graph.2", "nodes": []}, "'nodes' must be an object"),
        ({"schema": "rays_vfx.Graph.2", "nodes": {"a": "Read"}}, "node 'a' must be an object"),
        (
            {
                "schema": "rays_vfx.Graph.2",
                "nodes": {
                    "w": {"type": "Write", "inputs": {"image": "r", "plate": "r", "optics": "r", "bank": "r"}},
                    "r": {"type": "Read", "params": {"path": "plate.exr"}},
                },
                "outputs": ["w"],
            },
            "'path' is empty",
        ),
        (
            {"schema": "rays_vfx.Graph.2", "nodes": {"r": {"type": "Read", "params": {"depth_unit_m": "x"}}}},
            "depth_unit_m",
        ),
    ],
)
def test_bad_graphs_are_named(plate, tmp_path, capsys, graph, culprit):
    (tmp_path / "g.json").write_text(json.dumps(graph))
    refused(capsys, tmp_path, ["run", str(tmp_path / "g.json")], culprit)


def test_a_3000_node_chain_is_a_clear_error_not_a_crash(tmp_path, capsys):
    nodes = {f"n{i}": {"type": "ColorTransform", "inputs": {"plate": f"n{i + 1}"}} for i in range(3000)}
    nodes["n3000"] = {"type": "ColorTransform", "inputs": {"plate": "n0"}}  # and a cycle at its end
    (tmp_path / "g.json").write_text(json.dumps({"schema": "rays_vfx.Graph.2", "nodes": nodes, "outputs": ["n0"]}))
    refused(capsys, tmp_path, ["run", str(tmp_path / "g.json")], "cycle")


def test_a_colourspace_whose_lut_is_missing_is_named(plate, tmp_path, capsys):
    config = tmp_path / "config.ocio"
    config.write_text("""ocio_profile_version: 2
roles: {default: raw, scene_linear: raw}
displays: {sRGB: [!<View> {name: Raw, colorspace: raw}]}
colorspaces:
  - !<ColorSpace> {name: raw, isdata: false, encoding: scene-linear}
  - !<ColorSpace> {name: lut_space, from_scene_reference: !<FileTransform> {src: missing.cube}}
""")
    refused(
        capsys,
        tmp_path,
        [
            "render",
            str(plate),
            "-o",
            str(tmp_path / "o.exr"),
            *LENS,
            "--ocio",
            str(config),
            "--input-colorspace",
            "lut_space",
        ],
        "missing.cube",
    )


def test_contact_sheet_columns_and_long_output_names(plate, tmp_path, capsys):
    refused(
        capsys,
        tmp_path,
        ["contact-sheet", str(plate), "--frames", "1", "--columns", "0", "-o", str(tmp_path / "s.png")],
        "--columns",
    )
    long_name = tmp_path / ("x" * 250 + ".exr")  # its temporary name would be over the 255-byte limit
    assert main(["render", str(plate), "-o", str(long_name), *LENS]) == 0
    assert long_name.is_file() and not [p for p in tmp_path.iterdir() if ".tmp" in p.name]


@pytest.mark.parametrize(
    ("variable", "value"),
    [
        ("RAYS_MEMORY_BUDGET_MB", "abc"),
        ("RAYS_MEMORY_BUDGET_MB", "1e40"),
        ("RAYS_MEMORY_BUDGET_MB", "12.5"),
        ("RAYS_MAX_DEEP_SAMPLES", "abc"),
        ("RAYS_MAX_DEEP_SAMPLES", "-3"),
    ],
)
def test_bad_environment_variables_are_named(plate, tmp_path, capsys, monkeypatch, variable, value):
    monkeypatch.setenv(variable, value)
    refused(capsys, tmp_path, ["render", str(plate), "-o", str(tmp_path / "o.exr"), *LENS], variable)


def test_budget_in_exponent_notation_is_a_number(plate, tmp_path, monkeypatch):
    monkeypatch.setenv("RAYS_MEMORY_BUDGET_MB", "1e4")
    assert main(["render", str(plate), "-o", str(tmp_path / "o.exr"), *LENS]) == 0


# --- USD values are named by stage, prim, attribute and time ---------------------------------------------------


@pytest.mark.parametrize(
    ("attribute", "value", "type_name"),
    [
        ("focalLength", -5.0, Sdf.ValueTypeNames.Float),
        ("horizontalAperture", 0.0, Sdf.ValueTypeNames.Float),
        ("rays:lens:apertureBlades", 2, Sdf.ValueTypeNames.Int),
        ("rays:lens:anamorphicSqueeze", 0.5, Sdf.ValueTypeNames.Float),
        ("rays:lens:bladeRotationDeg", float("nan"), Sdf.ValueTypeNames.Float),
    ],
)
def test_usd_camera_values_are_named(plate, tmp_path, capsys, attribute, value, type_name):
    stage = Usd.Stage.CreateNew(str(tmp_path / "cam.usda"))
    UsdGeom.SetStageMetersPerUnit(stage, 0.01)
    camera = author_camera(
        stage,
        "/Cam",
        focal_length_mm=50,
        horizontal_aperture_mm=36,
        vertical_aperture_mm=20,
        f_number=2,
        focus_distance_m=3,
    )
    camera.ApplyAPI("RaysLensAPI")
    camera.CreateAttribute(attribute, type_name).Set(value, 1001)
    stage.GetRootLayer().Save()
    args = [
        "render",
        "--usd",
        str(tmp_path / "cam.usda"),
        str(plate),
        "-o",
        str(tmp_path / "o.exr"),
        "--frames",
        "1001",
    ]
    err = refused(capsys, tmp_path, args, f"/Cam.{attribute} = ")
    assert "cam.usda" in err and "at time 1001" in err


@pytest.mark.parametrize(
    ("attribute", "value", "type_name"),
    [
        ("rays:eye:accommodationDiopters", -1.0, Sdf.ValueTypeNames.Float),
        ("rays:eye:pupilDiameterMm", 0.0, Sdf.ValueTypeNames.Float),
        ("rays:eye:wavelengthsNm", [100.0], Sdf.ValueTypeNames.FloatArray),
    ],
)
def test_usd_eye_values_are_named(plate, tmp_path, capsys, attribute, value, type_name):
    stage = Usd.Stage.CreateNew(str(tmp_path / "eye.usda"))
    camera = author_camera(
        stage,
        "/Cam",
        focal_length_mm=50,
        horizontal_aperture_mm=36,
        vertical_aperture_mm=20,
        f_number=0,
        focus_distance_m=3,
    )
    camera.ApplyAPI("RaysEyeAPI")
    camera.GetAttribute("rays:eye:preset").Set("aberration_free")
    camera.CreateAttribute(attribute, type_name).Set(value)
    stage.GetRootLayer().Save()
    args = ["render", "--usd", str(tmp_path / "eye.usda"), str(plate), "-o", str(tmp_path / "o.exr"), "--frames", "1"]
    refused(capsys, tmp_path, args, f"/Cam.{attribute}")


@pytest.mark.parametrize("meters_per_unit", [0.0, -1.0])
def test_bad_meters_per_unit_is_named(plate, tmp_path, capsys, meters_per_unit):
    (tmp_path / "m.usda").write_text(f'#usda 1.0\n(\n    metersPerUnit = {meters_per_unit}\n)\ndef Camera "Cam" {{}}\n')
    args = ["render", "--usd", str(tmp_path / "m.usda"), str(plate), "-o", str(tmp_path / "o.exr"), "--frames", "1"]
    refused(capsys, tmp_path, args, "metersPerUnit")


# --- nothing external hangs ------------------------------------------------------------------------------------


def _server(reply: bytes | None) -> tuple[socket.socket, int]:
    """A loopback TCP server that accepts and then says ``reply`` (or nothing, forever)."""
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(4)

    def serve() -> None:
        held = []
        while True:
            try:
                connection, _ = listener.accept()
            except OSError:
                return
            held.append(connection)
            if reply is not None:
                connection.sendall(reply)

    threading.Thread(target=serve, daemon=True).start()
    return listener, listener.getsockname()[1]


@pytest.mark.parametrize("reply", [None, b"\xff" * 64], ids=["silent", "not-dask"])
def test_a_scheduler_that_never_answers_or_is_not_dask_fails_in_time(plate, tmp_path, capsys, reply):
    listener, port = _server(reply)
    try:
        args = ["render", str(plate), "-o", str(tmp_path / "o.exr"), *LENS, "--scheduler", f"tcp://127.0.0.1:{port}"]
        refused(capsys, tmp_path, args, f"tcp://127.0.0.1:{port}", code=75)
    finally:
        listener.close()


def test_refused_and_malformed_scheduler_addresses(plate, tmp_path, capsys):
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # nothing listens there
    args = ["render", str(plate), "-o", str(tmp_path / "o.exr"), *LENS, "--scheduler"]
    refused(capsys, tmp_path, [*args, f"tcp://127.0.0.1:{port}"], "cannot connect", code=75)
    refused(capsys, tmp_path, [*args, "not an address"], "expected an address like tcp://HOST:PORT")


def test_a_bad_frame_on_a_worker_is_our_one_line(write_exr, tmp_path, capsys):
    rgba, depth = card_scene(32, 18)
    depth[3, 3] = np.nan
    path = write_exr("nan.exr", rgbaz(rgba, depth))
    args = ["render", str(path), "-o", str(tmp_path / "o.exr"), *LENS, "--workers", "1"]
    refused(capsys, tmp_path, args, "depth is NaN in 1 pixel")


# --- resume checks what it skips -------------------------------------------------------------------------------


def test_a_truncated_output_is_rendered_again(plate, tmp_path, capsys):
    out = tmp_path / "o.exr"
    assert main(["render", str(plate), "-o", str(out), *LENS]) == 0
    whole = out.read_bytes()
    out.write_bytes(whole[: len(whole) * 2 // 3])  # a copy gone wrong: the header (and its hash) intact
    capsys.readouterr()
    assert main(["render", str(plate), "-o", str(out), *LENS]) == 0
    assert "up to date" not in capsys.readouterr().out
    assert out.read_bytes() == whole


def test_stale_temporaries_of_names_with_glob_characters_are_removed(plate, tmp_path):
    from rays_vfx.io.paths import temporary_path

    out = tmp_path / "take[1].exr"
    stale = temporary_path(out, pid=2**22 + 7)  # no such process
    stale.write_bytes(b"partial")
    other = temporary_path(tmp_path / "take1.exr", pid=2**22 + 7)  # another output's: not ours to remove
    other.write_bytes(b"partial")
    assert main(["render", str(plate), "-o", str(out), *LENS]) == 0
    assert out.is_file() and not stale.exists() and other.exists()


def test_a_changed_ocio_config_or_code_renders_again(plate, tmp_path, capsys, monkeypatch):
    from rays_vfx.io import hashing

    out = tmp_path / "o.exr"
    assert main(["render", str(plate), "-o", str(out), *LENS]) == 0
    capsys.readouterr()
    assert main(["render", str(plate), "-o", str(out), *LENS]) == 0
    assert "up to date" in capsys.readouterr().out
    monkeypatch.setattr(hashing, "code_identity", lambda: "other code")
    assert main(["render", str(plate), "-o", str(out), *LENS]) == 0
    assert "up to date" not in capsys.readouterr().out
    assert main(["render", str(plate), "-o", str(out), *LENS, "--ocio", "ocio://cg-config-latest"]) == 0
    assert "up to date" not in capsys.readouterr().out


# --- fuzz: every numeric flag and every field of the input file formats ---------------------------------------

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from rays_vfx import params  # noqa: E402

FUZZ = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
BAD_TEXT = ["nan", "NaN", "inf", "-inf", "0", "-0", "-1", "1e-310", "5e-324", "1e308", "1e400", "abc", "", " ",
            "0x10", "1,5", "[]", "-1e308"]  # fmt: skip
BAD_JSON = [float("nan"), float("inf"), -float("inf"), 0, -1, 5e-324, 1e308, -1e308, "abc", "", None, [], {}, [1, 2],
            True, 10**30]  # fmt: skip
NUMERIC_FLAGS = [p for p in params.LENS + params.PLANES + params.DEPTH if p.kind in (int, float)]
EYE_FLAGS = [params.param("pupil_mm"), params.param("fov_deg"), params.param("plane_step_d")]


def accepted_or_refused(capsys, folder: Path, args: list[str], out: Path) -> None:
    """Either a complete, finite frame (exit 0) or a documented code, one line, nothing written, in time."""
    before = snapshot(folder)
    start = time.perf_counter()
    status = main(args)
    elapsed = time.perf_counter() - start
    err = capsys.readouterr().err.strip()
    assert elapsed < TIME_LIMIT_S, args
    if status == 0:
        (part,) = read_parts(out)
        assert np.isfinite(part.pixels).all()
        out.unlink()
        assert snapshot(folder) == before
        return
    assert status in DOCUMENTED, (status, err, args)
    assert len(err.splitlines()) == 1 and "Traceback" not in err and err.startswith("rays-vfx: error:"), err
    assert snapshot(folder) == before


@FUZZ
@given(st.sampled_from(NUMERIC_FLAGS + EYE_FLAGS), st.sampled_from(BAD_TEXT) | st.floats().map(repr))
def test_fuzz_numeric_flags(plate, tmp_path_factory, capsys, declared, value):
    out = tmp_path_factory.mktemp("fuzz") / "o.exr"
    base = ["--eye", "myope_3d", "--fov-deg", "46", "--focus-distance-m", "2"] if declared in EYE_FLAGS else LENS
    args = ["render", str(plate), "-o", str(out), *base, f"{declared.flag}={value}"]
    accepted_or_refused(capsys, plate.parent, args, out)


WAVEFRONT = {"ordering": "OSA/ANSI", "pupil_diameter_mm": 6.0, "wavelength_nm": 555, "units": "um",
             "coefficients": {"4": 0.2, "12": 0.05}}  # fmt: skip
SHACK_HARTMANN = {
    "kind": "shack_hartmann",
    "pupil_diameter_mm": 6.0,
    "lenslet_focal_length_mm": 7.0,
    "max_order": 3,
    "wavelength_nm": 840,
    "lenslets": [[x, y, 0.1 * x, 0.1 * y] for x in (-2, -1, 0, 1, 2) for y in (-2, -1, 0, 1, 2)],
}


@FUZZ
@given(
    st.sampled_from(
        [("wavefront", k) for k in WAVEFRONT]
        + [("sh", k) for k in SHACK_HARTMANN]
        + [("wavefront", "coefficients.4"), ("sh", "lenslets.0")]
    ),
    st.sampled_from(BAD_JSON),
)
def test_fuzz_eye_file_fields(plate, tmp_path_factory, capsys, field, value):
    folder = tmp_path_factory.mktemp("fuzz")
    kind, key = field
    entry = json.loads(json.dumps(WAVEFRONT if kind == "wavefront" else SHACK_HARTMANN))
    if key == "coefficients.4":
        entry["coefficients"]["4"] = value
    elif key == "lenslets.0":
        entry["lenslets"][0] = value
    else:
        entry[key] = value
    eye = folder / "eye.json"
    eye.write_text(json.dumps(entry))
    out = folder / "o.exr"
    args = [
        "render",
        str(plate),
        "-o",
        str(out),
        "--eye",
        str(eye),
        "--fov-deg",
        "46",
        "--focus-distance-m",
        "2",
        "--pupil-mm",
        "4",
        "--wavelengths-nm",
        "555",
    ]
    accepted_or_refused(capsys, folder, args, out)


@FUZZ
@given(
    st.sampled_from(
        [
            "depth_unit_m",
            "depth_kind",
            "rgba_layer",
            "coc_step_px",
            "max_planes",
            "fill_occluded",
            "focal_length_mm",
            "f_number",
            "blades",
            "path",
        ]
    ),
    st.sampled_from(BAD_JSON),
)
def test_fuzz_graph_fields(plate, tmp_path_factory, capsys, key, value):
    folder = tmp_path_factory.mktemp("fuzz")
    node_of = {
        "depth_unit_m": "read",
        "depth_kind": "read",
        "rgba_layer": "read",
        "coc_step_px": "bank",
        "max_planes": "bank",
        "fill_occluded": "defocus",
        "focal_length_mm": "lens",
        "f_number": "lens",
        "blades": "lens",
        "path": "read",
    }
    nodes = {
        "read": {"type": "Read", "params": {"path": str(plate)}},
        "lens": {"type": "Camera"},
        "bank": {"type": "DPSFBank", "inputs": {"optics": "lens", "plate": "read"}},
        "defocus": {"type": "Defocus", "inputs": {"plate": "read", "bank": "bank", "optics": "lens"}},
        "write": {
            "type": "Write",
            "params": {"path": str(folder / "o.exr")},
            "inputs": {"image": "defocus", "plate": "read", "optics": "lens", "bank": "bank"},
        },
    }
    nodes[node_of[key]].setdefault("params", {})[key] = value
    graph = folder / "g.json"
    graph.write_text(json.dumps({"schema": "rays_vfx.Graph.2", "nodes": nodes, "outputs": ["write"]}))
    accepted_or_refused(capsys, folder, ["run", str(graph)], folder / "o.exr")


def test_strict_usd_roots_hold_for_asset_attributes_too(plate, tmp_path, capsys):

    outside = tmp_path / "elsewhere"
    outside.mkdir()
    oiio_mask = outside / "iris.exr"
    import OpenImageIO as oiio

    oiio.ImageBuf(np.ones((8, 8, 1), np.float32)).write(str(oiio_mask))
    shot = tmp_path / "shot"
    shot.mkdir()
    args = [
        "render",
        "--usd",
        str(lens_stage(shot, "../elsewhere/iris.exr")),
        str(plate),
        "-o",
        str(tmp_path / "o.exr"),
        "--frames",
        "1",
    ]
    refused(capsys, tmp_path, [*args, "--usd-allowed-roots", str(shot)], "outside the allowed folders")


def lens_stage(shot: Path, aperture_image: str) -> Path:
    """``shot``/lens.usda: a 50 mm f/2 USD camera whose RaysLensAPI aperture image is ``aperture_image``."""
    from pxr import Sdf

    stage = Usd.Stage.CreateNew(str(shot / "lens.usda"))
    camera = author_camera(
        stage,
        "/Cam",
        focal_length_mm=50,
        horizontal_aperture_mm=36,
        vertical_aperture_mm=20,
        f_number=2,
        focus_distance_m=3,
    )
    camera.ApplyAPI("RaysLensAPI")
    camera.GetAttribute("rays:lens:bokehKernel").Set(Sdf.AssetPath(aperture_image))
    stage.GetRootLayer().Save()
    return shot / "lens.usda"
