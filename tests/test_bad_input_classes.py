"""Classes of bad input, each handled by one mechanism: non-finite values in any channel, USD layers reached through
symbolic links, frame patterns with nothing on disk, JSON nested without bound, the exit-code table across every
command, and outputs that cannot be written."""

from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pxr import Sdf

from rays_vfx.cli import main
from rays_vfx.errors import InputError
from rays_vfx.io.documents import MAX_JSON_NESTING, parse_json
from rays_vfx.io.exr import read_parts
from rays_vfx.io.paths import temporary_path
from rays_vfx.io.sequence import frames_on_disk
from rays_vfx.io.synthetic import card_scene
from tests.conftest import camera_stage, rgbaz
from tests.test_red_team import LENS, TIME_LIMIT_S, lens_stage, refused, snapshot


@pytest.fixture
def plate(write_exr):
    rgba, depth = card_scene(64, 36)
    return write_exr("plate.exr", rgbaz(rgba, depth))


# --- 1. no non-finite value is ever written ----------------------------------------------------------------------


@pytest.mark.parametrize("aovs", ["defocus", "passthrough"])
def test_non_finite_values_in_any_channel_are_written_finite_with_one_warning(write_exr, tmp_path, capsys, aovs):
    rgba, depth = card_scene(96, 54)
    emit = np.ones_like(depth)
    emit[20, 30], emit[5, 6] = np.nan, np.inf
    object_id = np.full_like(depth, 3.0)
    object_id[40, 50] = np.nan
    depth[0, 0], rgba[0, 0, 3], rgba[0, 0, :3] = np.nan, 0.0, 0.0  # an empty pixel: its NaN depth is allowed
    channels = rgbaz(rgba, depth) | {"ViewLayer.Emit.R": emit, "ViewLayer.Emit.G": emit, "object_id": object_id}
    path = write_exr("aov.exr", channels)
    out = tmp_path / "o.exr"
    assert main(["render", str(path), "-o", str(out), *LENS, "--aovs", aovs]) == 0
    (part,) = read_parts(out)
    names = part.channel_names
    finite = np.isfinite(part.pixels[..., [k for k, n in enumerate(names) if n != "Z"]])
    assert finite.all()
    z = part.pixels[..., names.index("Z")]
    assert z[0, 0] == np.inf and np.isfinite(z[1:, 1:]).all()  # a NaN depth is "nothing there"
    assert part.pixels[40, 50, names.index("object_id")] == 0 and part.pixels[0, 1, names.index("object_id")] == 3
    warnings = capsys.readouterr().err.splitlines()
    emitted = [w for w in warnings if "ViewLayer.Emit.R" in w]
    assert len(emitted) == 1 and str(path) in emitted[0] and "2 (first at x=6 y=5)" in emitted[0], warnings
    assert any("object_id" in w and "x=50 y=40" in w for w in warnings), warnings


def test_a_graph_run_writes_the_same_finite_frame(write_exr, tmp_path):
    rgba, depth = card_scene(64, 36)
    emit = np.ones_like(depth)
    emit[3, 4] = np.nan
    path = write_exr("aov.exr", rgbaz(rgba, depth) | {"emit.R": emit})
    graph = tmp_path / "g.json"
    assert main(["render", str(path), "-o", str(tmp_path / "a.exr"), *LENS, "--save-graph", str(graph)]) == 0
    document = json.loads(graph.read_text())
    document["nodes"]["write"]["params"]["path"] = str(tmp_path / "b.exr")
    graph.write_text(json.dumps(document))
    assert main(["run", str(graph)]) == 0
    a, b = (read_parts(tmp_path / name)[0].pixels for name in ("a.exr", "b.exr"))
    assert np.isfinite(a).all() and np.array_equal(a, b)


# --- 2. USD layers are checked where they really are --------------------------------------------------------------


@pytest.fixture
def linked_stage(tmp_path):
    """A shot folder whose sublayers reach a camera outside it through a linked file and a linked folder."""
    outside, shot = tmp_path / "outside", tmp_path / "shot"
    outside.mkdir()
    shot.mkdir()
    stage = camera_stage(outside / "evil.usda")
    stage.GetRootLayer().Save()
    (shot / "link_evil.usda").symlink_to(outside / "evil.usda")
    (shot / "linked").symlink_to(outside, target_is_directory=True)
    return shot, outside


@pytest.mark.parametrize("sublayer", ["./link_evil.usda", "link_evil.usda", "./linked/evil.usda", "linked/evil.usda"])
def test_a_sublayer_that_links_outside_the_shot_is_refused(plate, linked_stage, tmp_path, capsys, sublayer):
    shot, outside = linked_stage
    layer = Sdf.Layer.CreateNew(str(shot / "shot.usda"))
    layer.subLayerPaths.append(sublayer)
    layer.Save()
    args = ["render", "--usd", str(shot / "shot.usda"), "--camera", "/Cam", str(plate), "-o", str(tmp_path / "o.exr")]
    err = refused(capsys, tmp_path, args, "outside the allowed folders")
    assert sublayer in err and f"really {outside.resolve() / 'evil.usda'}" in err


def test_a_linked_layer_renders_where_the_studio_allows_its_target(plate, linked_stage, tmp_path, monkeypatch):
    shot, outside = linked_stage
    layer = Sdf.Layer.CreateNew(str(shot / "shot.usda"))
    layer.subLayerPaths.append("./link_evil.usda")
    layer.Save()
    monkeypatch.setenv("RAYS_USD_ALLOWED_ROOTS", str(outside))
    args = ["render", "--usd", str(shot / "shot.usda"), "--camera", "/Cam", str(plate), "-o", str(tmp_path / "o.exr")]
    assert main(args) == 0


def test_an_explicit_relative_path_still_reaches_its_assets_folder(plate, tmp_path):
    assets, shot = tmp_path / "assets", tmp_path / "seq" / "shot"
    assets.mkdir()
    shot.mkdir(parents=True)
    stage = camera_stage(assets / "cam.usda")
    stage.GetRootLayer().Save()
    layer = Sdf.Layer.CreateNew(str(shot / "shot.usda"))
    layer.subLayerPaths.append("../../assets/cam.usda")
    layer.Save()
    args = ["render", "--usd", str(shot / "shot.usda"), "--camera", "/Cam", str(plate), "-o", str(tmp_path / "o.exr")]
    assert main(args) == 0


def test_an_asset_attribute_that_links_outside_the_shot_is_refused(plate, tmp_path, capsys):
    import OpenImageIO as oiio

    outside, shot = tmp_path / "outside", tmp_path / "shot"
    outside.mkdir()
    shot.mkdir()
    oiio.ImageBuf(np.ones((8, 8, 1), np.float32)).write(str(outside / "iris.exr"))
    (shot / "iris.exr").symlink_to(outside / "iris.exr")
    args = [
        "render",
        "--usd",
        str(lens_stage(shot, "./iris.exr")),
        str(plate),
        "-o",
        str(tmp_path / "o.exr"),
        "--frames",
        "1",
    ]
    err = refused(capsys, tmp_path, args, "outside the allowed folders")
    assert "rays:lens:bokehKernel" in err and "through a symbolic link" in err


# --- 3. a frame pattern with nothing on disk ---------------------------------------------------------------------


def test_a_missing_pattern_with_a_huge_range_is_refused_at_once(tmp_path, capsys):
    args = [
        "render",
        str(tmp_path / "nothere.####.exr"),
        "-o",
        str(tmp_path / "o.####.exr"),
        "--frames",
        "1-1000000",
        *LENS,
    ]
    err = refused(capsys, tmp_path, args, "nothere.####.exr", code=3)
    assert "1000000" in err


def test_a_huge_range_over_a_few_frames_renders_them_then_names_the_first_missing(plate, tmp_path, capsys):
    for frame in (1, 2):
        os.link(plate, tmp_path / f"in.{frame:04d}.exr")
    start = time.perf_counter()
    status = main(
        ["render", str(tmp_path / "in.####.exr"), "-o", str(tmp_path / "o.####.exr"), "--frames", "1-1000000", *LENS]
    )
    assert time.perf_counter() - start < 3 * TIME_LIMIT_S
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 3 and "in.0003.exr" in err[-1], err
    assert sorted(p.name for p in tmp_path.glob("o.*")) == ["o.0001.exr", "o.0002.exr"]


def test_frames_on_disk_match_the_pattern_as_padded(tmp_path):
    for name in ("s.0001.exr", "s.0002.exr", "s.10000.exr", "s.002.exr", "s.0003.exr.tmp", "t.0004.exr", "s.-001.exr"):
        (tmp_path / name).touch()
    assert frames_on_disk(str(tmp_path / "s.####.exr")) == {1, 2, 10000, -1}
    assert frames_on_disk(str(tmp_path / "s.%03d.exr")) == {2, 10000}
    assert frames_on_disk(str(tmp_path / "nowhere" / "s.####.exr")) == set()


# --- 4. JSON nested without bound --------------------------------------------------------------------------------

DEEP = "[" * 200_000 + "]" * 200_000


def _deep_object(depth: int) -> str:
    return '{"a":' * depth + "1" + "}" * depth


@pytest.mark.parametrize("text", [DEEP, _deep_object(100_000), _deep_object(MAX_JSON_NESTING + 1)])
def test_deeply_nested_json_is_bad_input(text):
    with pytest.raises(InputError, match="nested more than"):
        parse_json(text, "doc.json")


def test_json_nested_to_the_limit_parses():
    assert parse_json(_deep_object(MAX_JSON_NESTING - 1), "doc.json")


def _nested_reader_cases(tmp_path: Path, plate: Path) -> dict[str, list[str]]:
    eye = tmp_path / "eye.json"
    eye.write_text(DEEP)
    sh = tmp_path / "sh.json"
    sh.write_text('{"kind": "shack_hartmann", "pupil_diameter_mm": 6, "lenslets": ' + DEEP + "}")
    graph = tmp_path / "graph.json"
    graph.write_text('{"schema": "rays_vfx.Graph.2", "nodes": ' + _deep_object(100_000) + "}")
    eye_flags = ["--fov-deg", "46", "--focus-distance-m", "2"]
    return {
        "eye.json": ["render", str(plate), "-o", str(tmp_path / "o.exr"), "--eye", str(eye), *eye_flags],
        "sh.json": [
            "dpsf",
            "--eye",
            str(sh),
            "--pupil-mm",
            "5",
            "--width-px",
            "64",
            "-o",
            str(tmp_path / "b.exr"),
            *eye_flags,
        ],
        "graph.json": ["run", str(graph)],
        "wavefront": ["render", str(plate), "-o", str(tmp_path / "o.exr"), *LENS, "--lens-wavefront", str(eye)],
    }


@pytest.mark.parametrize("case", ["eye.json", "sh.json", "graph.json", "wavefront"])
def test_every_json_reader_refuses_deep_nesting_in_one_line(plate, tmp_path, capsys, case):
    args = _nested_reader_cases(tmp_path, plate)[case]
    refused(capsys, tmp_path, args, "nested more than")


def test_a_deeply_nested_node_manifest_is_skipped_with_a_warning(plate, tmp_path, monkeypatch, caplog):
    from rays_vfx.pipeline.node import discover_nodes

    manifest = tmp_path / "nodes.json"
    manifest.write_text(_deep_object(100_000))
    monkeypatch.setenv("RAYS_NODE_MANIFESTS", str(manifest))
    with caplog.at_level(logging.WARNING, logger="rays_vfx"):
        found = discover_nodes()
    assert "Read" in found and any("nested more than" in r.getMessage() for r in caplog.records)


# --- 5. one exit-code table for every command --------------------------------------------------------------------


def _missing_cases(tmp_path: Path, plate: Path) -> dict[str, tuple[list[str], int]]:
    gone = str(tmp_path / "gone")
    out = str(tmp_path / "o.exr")
    eye = ["--fov-deg", "46", "--focus-distance-m", "2"]
    return {
        "info": (["info", f"{gone}.exr"], 3),
        "render": (["render", f"{gone}.exr", "-o", out, *LENS], 3),
        "render pattern": (["render", f"{gone}.####.exr", "-o", out, *LENS, "--frames", "1"], 3),
        "render holdout": (["render", str(plate), "-o", out, *LENS, "--holdout", f"{gone}.exr"], 3),
        "render lens wavefront": (["render", str(plate), "-o", out, *LENS, "--lens-wavefront", f"{gone}.json"], 3),
        "render aperture image": (["render", str(plate), "-o", out, *LENS, "--aperture-image", f"{gone}.png"], 3),
        "render ocio": (["render", str(plate), "-o", out, *LENS, "--ocio", f"{gone}.ocio"], 3),
        "render usd": (["render", "--usd", f"{gone}.usda", str(plate), "-o", out], 3),
        "render usd shot": (["render", f"{gone}.usda"], 3),
        "render eye file": (["render", str(plate), "-o", out, "--eye", f"{gone}.json", *eye], 3),
        "run": (["run", f"{gone}.json"], 3),
        "dpsf": (["dpsf", "--eye", f"{gone}.json", "--pupil-mm", "5", "--width-px", "64", "-o", out, *eye], 3),
        "contact-sheet": (["contact-sheet", f"{gone}.####.exr", "--frames", "1", "-o", str(tmp_path / "s.png")], 3),
        "compare-methods": (["compare-methods", "--eye", f"{gone}.json", "-o", str(tmp_path / "c.png")], 3),
        "render bad flag": (["render", str(plate), "-o", out, *LENS, "--fstop", "-1"], 2),
        "run not a graph": (["run", str(plate)], 2),
    }


@pytest.mark.parametrize(
    "case",
    [
        "info",
        "render",
        "render pattern",
        "render holdout",
        "render lens wavefront",
        "render aperture image",
        "render ocio",
        "render usd",
        "render usd shot",
        "render eye file",
        "run",
        "dpsf",
        "contact-sheet",
        "compare-methods",
        "render bad flag",
        "run not a graph",
    ],
)
def test_every_command_follows_the_exit_code_table(plate, tmp_path, capsys, case):
    args, code = _missing_cases(tmp_path, plate)[case]
    refused(capsys, tmp_path, args, "gone" if code == 3 else "", code=code)


# --- 6. every writer goes through the one output path ------------------------------------------------------------


def _unwritable(target: Path) -> None:
    """Make ``target``'s write fail inside the writer, as a read-only folder does (this test may run as root,
    whom permissions do not stop): its temporary name is taken by a folder."""
    temporary_path(target).mkdir(parents=True)


@pytest.mark.parametrize("command", ["contact-sheet", "dpsf", "compare-methods", "render png", "save-graph"])
def test_an_output_that_cannot_be_written_is_exit_4(plate, tmp_path, capsys, command):
    out = tmp_path / "out"
    out.mkdir()
    eye = ["--fov-deg", "46", "--focus-distance-m", "2"]
    target, args = {
        "contact-sheet": (out / "sheet.png", ["contact-sheet", str(plate), "--frames", "1"]),
        "dpsf": (out / "bank.exr", ["dpsf", "--eye", "normal_mean", "--pupil-mm", "3", "--width-px", "64", *eye]),
        "compare-methods": (out / "c.png", ["compare-methods", "--eye", "normal_mean", "--pupils-mm", "3"]),
        "render png": (out / "o.png", ["render", str(plate), *LENS]),
        "save-graph": (out / "g.json", ["render", str(plate), "-o", str(out / "o.exr"), *LENS]),
    }[command]
    _unwritable(target)
    flag = "--save-graph" if command == "save-graph" else "-o"
    before = snapshot(tmp_path)
    status = main([*args, flag, str(target)])
    err = capsys.readouterr().err.strip()
    assert status == 4, (status, err)
    assert len(err.splitlines()) == 1 and str(target) in err and "Traceback" not in err, err
    assert snapshot(tmp_path) == before and not target.exists()


def test_a_read_only_output_folder_is_exit_4_for_a_user(plate, tmp_path, capsys):
    if os.geteuid() == 0:
        pytest.skip("permissions do not stop root; the writer's failure is tested above")
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    refused(capsys, tmp_path, ["contact-sheet", str(plate), "--frames", "1", "-o", str(folder / "s.png")], "s.png", 4)


# --- property-based: any document to any JSON reader, any flag value ---------------------------------------------

JSON = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=6),
    lambda children: st.lists(children, max_size=3) | st.dictionaries(st.text(max_size=8), children, max_size=3),
    max_leaves=10,
)
PROPERTY = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@PROPERTY
@given(JSON, st.integers(0, 3), st.sampled_from(["eye", "graph", "overrides"]))
def test_any_json_document_to_any_reader_is_a_result_or_one_line(plate, tmp_path_factory, capsys, doc, wrap, reader):
    folder = tmp_path_factory.mktemp("json")
    for _ in range(wrap * 20):  # some documents deeper than any reader takes
        doc = [doc]
    document = folder / "doc.json"
    document.write_text(json.dumps(doc))
    out = folder / "o.exr"
    if reader == "eye":
        args = [
            "render",
            str(plate),
            "-o",
            str(out),
            "--eye",
            str(document),
            "--fov-deg",
            "46",
            "--focus-distance-m",
            "2",
            "--pupil-mm",
            "3",
            "--wavelengths-nm",
            "555",
        ]
    elif reader == "graph":
        args = ["run", str(document)]
    else:
        args = ["run", str(_graph_with_overrides(folder, plate, json.dumps(doc)))]
    before = snapshot(folder)
    start = time.perf_counter()
    status = main(args)
    err = capsys.readouterr().err.strip()
    assert time.perf_counter() - start < TIME_LIMIT_S
    if status == 0:
        assert np.isfinite(read_parts(out)[0].pixels[..., :4]).all()
        return
    assert status in (2, 3), (status, err)
    assert len(err.splitlines()) == 1 and err.startswith("rays-vfx: error:") and "Traceback" not in err, err
    assert snapshot(folder) == before


def _graph_with_overrides(folder: Path, plate: Path, overrides: str) -> Path:
    stage = camera_stage(folder / "cam.usda")
    stage.GetRootLayer().Save()
    graph = folder / "g.json"
    assert (
        main(
            [
                "render",
                "--usd",
                str(folder / "cam.usda"),
                "--camera",
                "/Cam",
                str(plate),
                "-o",
                str(folder / "o.exr"),
                "--fstop",
                "4",
                "--save-graph",
                str(graph),
                "--frames",
                "1",
            ]
        )
        == 0
    )
    (folder / "o.exr").unlink()
    document = json.loads(graph.read_text())
    optics = next(n for n in document["nodes"].values() if n["type"] == "Camera")
    optics["params"]["overrides"] = overrides
    graph.write_text(json.dumps(document))
    return graph
