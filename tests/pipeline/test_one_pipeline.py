"""One pipeline: the command line's render is a graph; a saved graph renders the same bytes; every declared
parameter reaches the kernels or pixels and the hash; memory does not grow with a sequence."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pxr import Sdf, Usd

from rays_vfx import params
from rays_vfx.cli import main
from rays_vfx.io.exr import read_parts
from rays_vfx.io.synthetic import card_scene
from tests.conftest import camera_stage, rgbaz

LENS = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "3"]


def _rack_stage(folder: Path, frames: range) -> Path:
    stage = camera_stage(
        folder / "rack.usda",
        prim_path="/World/Cam",
        vertical_aperture_mm=20.25,
        f_number=1.4,
        focus_distance_m={f: 1.5 + 2.0 * (f - frames[0]) / len(frames) for f in frames},
    )
    stage.GetRootLayer().Save()
    return folder / "rack.usda"


def _inputs(kind: str, folder: Path, write_exr) -> tuple[list[str], str]:
    """(render arguments, output name) of each kind of input."""
    rgba, depth = card_scene(96, 54)
    if kind == "multipart":
        channels = rgbaz(rgba, depth)
        path = write_exr("multi.exr", parts={"beauty": {c: channels[c] for c in "RGBA"}, "depth": {"Z": depth}})
        return [str(path), *LENS], "out.exr"
    if kind == "deep":
        from rays_vfx.io.deep import write_deep

        samples = [[(0.3, 0.28, 0.25, 1.0, 12.0, 12.0)] for _ in range(96 * 54)]
        for index, (colour, z) in enumerate(zip(rgba.reshape(-1, 4), depth.ravel(), strict=True)):
            if z < 12:
                samples[index].insert(0, (*colour, z, z))
        path = write_deep(folder / "deep.exr", 54, 96, samples)
        return [str(path), *LENS], "out.exr"
    plate = write_exr("plate.exr", rgbaz(rgba, depth) | {"diffuse.R": rgba[..., 0] * 0.5})
    if kind == "flat":
        return [str(plate), *LENS, "--anamorphic-squeeze", "1.5", "--blades", "6"], "out.exr"
    if kind == "eye":
        return [
            str(plate),
            "--eye",
            "keratoconus",
            "--pupil-mm",
            "4",
            "--fov-deg",
            "46",
            "--focus-distance-m",
            "2",
            "--method",
            "wave",
            "--wavelengths-nm",
            "450,550,610",
        ], "out.exr"
    if kind == "png":
        return [str(plate), *LENS, "--view", "ACES 2.0 - SDR 100 nits (Rec.709)"], "out.png"
    usd = _rack_stage(folder, range(1001, 1004))
    return ["--usd", str(usd), str(plate), "--frames", "1001-1003", "--fstop", "2"], "out.####.exr"


@pytest.mark.parametrize("kind", ["flat", "multipart", "deep", "eye", "usd", "png"])
def test_a_saved_graph_renders_the_command_lines_bytes(kind, tmp_path, write_exr, capsys):
    args, name = _inputs(kind, tmp_path, write_exr)
    out = tmp_path / "cli" / name
    assert main(["render", *args, "-o", str(out), "--save-graph", str(tmp_path / "g.json")]) == 0
    rendered = {p.name: p.read_bytes() for p in (tmp_path / "cli").iterdir()}
    capsys.readouterr()
    assert main(["run", str(tmp_path / "g.json")]) == 0
    assert capsys.readouterr().out.count("up to date") == len(rendered)  # the graph's hash is the render's
    assert main(["run", str(tmp_path / "g.json"), "--overwrite"]) == 0
    assert {p.name: p.read_bytes() for p in (tmp_path / "cli").iterdir()} == rendered  # pixels and header


def test_every_lens_parameter_reaches_the_kernels_and_the_hash():
    from rays_vfx.dpsf.thin_lens import thin_lens_bank
    from rays_vfx.pipeline.node import discover_nodes

    camera = discover_nodes()["Camera"]
    base = dict(
        focal_length_mm=50.0,
        f_number=1.4,
        focus_distance_m=3.0,
        sensor_width_mm=36.0,
        blades=6,
        blade_rotation_deg=0.0,
        anamorphic_squeeze=1.0,
    )
    changed = dict(
        focal_length_mm=85.0,
        f_number=2.0,
        focus_distance_m=2.0,
        sensor_width_mm=24.0,
        blades=5,
        blade_rotation_deg=20.0,
        anamorphic_squeeze=2.0,
    )
    assert set(base) == {p.name for p in params.LENS}  # a new lens parameter must join this test
    from rays_vfx.optics.lens import ThinLens

    planes = np.array([0.0, 0.1, 0.2])
    reference = thin_lens_bank(ThinLens(**base), 1920, planes)
    for name, value in changed.items():
        bank = thin_lens_bank(ThinLens(**(base | {name: value})), 1920, planes)
        assert bank.key != reference.key, f"{name} does not reach the kernels"
        assert camera(**(base | {name: value})).hash(1, {}) != camera(**base).hash(1, {}), f"{name}: hash"


def test_every_eye_parameter_reaches_the_kernels_and_the_hash():
    from rays_vfx.dpsf.sources import source_for
    from rays_vfx.pipeline.node import discover_nodes

    eye = discover_nodes()["Eye"]
    base = dict(
        eye="myope_3d",
        pupil_mm=4.0,
        focus_distance_m=2.0,
        fov_deg=20.0,
        method="ray",
        wavelengths_nm="450,550,610",
        plane_step_d=0.25,
        no_lca=False,
        no_sce=False,
        rx="-1.00 DS",
        vertex_mm=12.0,
    )
    changed = dict(
        eye="astigmatic",
        pupil_mm=3.0,
        focus_distance_m=1.0,
        fov_deg=30.0,
        method="wave",
        wavelengths_nm="500,600",
        plane_step_d=0.5,
        no_lca=True,
        no_sce=True,
        rx="-2.00 -1.00 x 90",
        vertex_mm=0.0,
    )
    assert {p.name for p in params.EYE} <= set(base) | {"fov_deg"}
    planes = np.array([0.0, 0.5, 1.0])

    def kernels(values):
        view = eye(**values).compute({}, 1).optics
        source = source_for(view)
        bank = source.build_bank(view, planes, 320)
        return bank.key, source.plane_step_diopters(view, 320, 1.5)

    reference = kernels(base)
    for name, value in changed.items():
        assert kernels(base | {name: value}) != reference, f"{name} reaches neither the kernels nor the planes"
        assert eye(**(base | {name: value})).hash(1, {}) != eye(**base).hash(1, {}), f"{name}: hash"


@pytest.mark.parametrize(
    ("flag", "value"),
    [
        ("--coc-step-px", "3"),
        ("--max-planes", "3"),
        ("--depth-unit-m", "2"),
        ("--depth-kind", "distance"),
        ("--no-fill", None),
        ("--aovs", "passthrough"),
        ("--input-colorspace", "ACEScg"),
    ],
)
def test_every_render_parameter_reaches_the_pixels_and_the_hash(flag, value, tmp_path, write_exr):
    rgba, depth = card_scene(96, 54)
    plate = write_exr("plate.exr", rgbaz(rgba, depth) | {"diffuse.R": rgba[..., 0] * 0.5})
    assert main(["render", str(plate), "-o", str(tmp_path / "a.exr"), *LENS]) == 0
    extra = [flag] if value is None else [flag, value]
    assert main(["render", str(plate), "-o", str(tmp_path / "b.exr"), *LENS, *extra]) == 0
    (a,), (b,) = read_parts(tmp_path / "a.exr"), read_parts(tmp_path / "b.exr")
    assert a.spec.getattribute("rays:jobHash") != b.spec.getattribute("rays:jobHash")
    if flag != "--input-colorspace":  # ACEScg and linear Rec.709 are both blurred as they are: only the tag
        assert not np.array_equal(a.pixels, b.pixels), f"{flag} does not reach the pixels"
    else:
        assert a.spec.getattribute("oiio:ColorSpace") != b.spec.getattribute("oiio:ColorSpace")


def test_a_changed_input_renders_again(tmp_path, write_exr, capsys):
    rgba, depth = card_scene(64, 36)
    plate = write_exr("plate.exr", rgbaz(rgba, depth))
    args = ["render", str(plate), "-o", str(tmp_path / "o.exr"), *LENS]
    assert main(args) == 0 and main(args) == 0
    assert "up to date" in capsys.readouterr().out
    rgba[10, 10, 0] += 0.5
    write_exr("plate.exr", rgbaz(rgba, depth))
    assert main(args) == 0
    assert "up to date" not in capsys.readouterr().out


def test_an_anamorphic_lens_blurs_a_point_squeeze_times_taller_than_wide(tmp_path, write_exr):
    def extent(squeeze: float) -> tuple[float, float]:
        rgba = np.zeros((200, 200, 4), np.float32)
        depth = np.full((200, 200), np.inf, np.float32)
        rgba[100, 100], depth[100, 100] = (1, 1, 1, 1), 1.5
        path = write_exr("point.exr", rgbaz(rgba, depth))
        out = tmp_path / f"s{squeeze}.exr"
        assert (
            main(
                [
                    "render",
                    str(path),
                    "-o",
                    str(out),
                    *LENS,
                    "--sensor-width-mm",
                    "4",
                    "--anamorphic-squeeze",
                    str(squeeze),
                ]
            )
            == 0
        )
        (part,) = read_parts(out)
        image = part.pixels[..., 0].astype(np.float64)
        y, x = np.indices(image.shape)
        total = image.sum()
        cy, cx = (image * y).sum() / total, (image * x).sum() / total
        # a uniform ellipse's standard deviations are a quarter of its axes: their ratio is the axes' ratio
        return np.sqrt((image * (y - cy) ** 2).sum() / total), np.sqrt((image * (x - cx) ** 2).sum() / total)

    tall, wide = extent(2.0)
    assert tall / wide == pytest.approx(2.0, rel=0.1)
    tall, wide = extent(1.0)
    assert tall / wide == pytest.approx(1.0, abs=0.05)


PEAK = r"""
import resource, sys
from rays_vfx.cli import main
assert main(sys.argv[1:]) == 0
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def test_memory_stays_flat_over_a_40_frame_graph_run(tmp_path, write_exr):
    rgba, depth = card_scene(480, 270)
    plate = write_exr("plate.exr", rgbaz(rgba, depth))
    usd = _rack_stage(tmp_path, range(1, 41))

    def peak_kib(frames: str) -> int:
        args = [
            "-q",
            "render",
            "--usd",
            str(usd),
            str(plate),
            "-o",
            str(tmp_path / frames / "f.####.exr"),
            "--frames",
            frames,
        ]
        result = subprocess.run([sys.executable, "-c", PEAK, *args], capture_output=True, text=True, check=True)
        return int(result.stdout.split()[-1])

    five, forty = peak_kib("1-5"), peak_kib("1-40")
    assert forty <= 1.15 * five, (five, forty)


def test_a_graph_of_a_still_reuses_its_read_and_bank(tmp_path, write_exr):
    from rays_vfx.pipeline.executors import run_frames, shared_results
    from rays_vfx.pipeline.frame import shared_banks
    from tests.conftest import lens_graph

    rgba, depth = card_scene(64, 36)
    plate = write_exr("plate.exr", rgbaz(rgba, depth))
    graph = lens_graph(plate, tmp_path / "o.####.exr", focal_length_mm=50, f_number=2.0, focus_distance_m=2.5)
    builds, misses = shared_banks().builds, shared_results().misses
    assert [s for _, s, _ in run_frames(graph, [1, 2, 3, 4])] == ["rendered"] * 4
    assert shared_banks().builds == builds + 1
    assert shared_results().misses - misses == 5  # read, colour, optics, bank, defocus: computed once for 4 frames


def test_importing_rays_vfx_io_usd_after_a_stage_is_open_still_reads_the_schemas():
    stage = Usd.Stage.CreateInMemory()
    prim = stage.DefinePrim("/Cam", "Camera")
    prim.SetMetadata("apiSchemas", Sdf.TokenListOp.Create(prependedItems=["RaysLensAPI"]))
    from rays_vfx.io.usd.schemas import _schema_defaults, has_api

    assert has_api(prim, "RaysLensAPI") and _schema_defaults()["rays:lens:anamorphicSqueeze"] == 1


def test_parameters_are_declared_once():
    """Every lens and eye field of the optics dataclasses is a declared parameter, and each node plug of one is
    derived from its declaration (same default and documentation)."""
    from rays_vfx.optics.lens import ThinLens
    from rays_vfx.pipeline.node import discover_nodes

    assert {f.name for f in dataclasses.fields(ThinLens)} == {p.name for p in params.LENS}
    camera = discover_nodes()["Camera"]
    for declared in params.LENS:
        plug = camera.plugs[declared.name]
        assert (plug.type, plug.default, plug.doc) == (declared.kind, declared.default, declared.help_text())


def test_no_declared_default_is_restated_in_code():
    """A dataclass field or keyword named as a declared parameter takes its default from the declaration
    (``params.default``), never a literal of its own (None, "not given", excepted); the USD schema's defaults
    for the declared USD attributes agree with the declarations."""
    import ast
    from pathlib import Path

    from rays_vfx.io.usd.schemas import _schema_defaults

    package = Path(params.__file__).parent
    restated = []
    for path in sorted(package.rglob("*.py")):
        if path.name == "params.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            pairs = []
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                pairs = [(node.target.id, node.value)]
            elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                args = node.args
                named = [a.arg for a in args.args[len(args.args) - len(args.defaults) :]]
                pairs = list(zip(named, args.defaults, strict=True))
                pairs += [(a.arg, d) for a, d in zip(args.kwonlyargs, args.kw_defaults, strict=True) if d is not None]
            for name, value in pairs:
                if name in params.BY_NAME and isinstance(value, ast.Constant) and value.value is not None:
                    restated.append(f"{path.relative_to(package)}:{value.lineno} {name} = {value.value!r}")
    assert restated == []
    schema = _schema_defaults()
    for declared in params.ALL:
        if declared.usd and declared.usd in schema and declared.default is not None:
            authored = schema[declared.usd]
            expected = declared.default if declared.kind is not str or "," not in str(declared.default) else None
            if expected is not None:
                assert authored == pytest.approx(expected) if declared.kind is float else authored == expected, (
                    declared.usd,
                    authored,
                    expected,
                )


def test_every_usd_attribute_of_a_declared_parameter_is_documented_by_its_declaration():
    """The schema's documentation of a declared attribute is the declaration's (``Param.usd_doc``, written by
    tools/schema_docs.py; the generated files follow schema.usda, tests/io/test_usd.py checks): every declared
    parameter a schema carries, eye, lens and shot alike."""
    from pxr import Sdf

    from rays_vfx.usd_schemas import PLUGIN_DIR

    declared = {p.usd: p for p in params.ALL if p.usd}
    for name in ("schema.usda",):
        layer = Sdf.Layer.FindOrOpen(str(PLUGIN_DIR / name))
        found = {a.name: a.documentation for prim in layer.rootPrims for a in prim.attributes if a.name in declared}
        assert len(found) >= 20, sorted(found)
        for attribute, documentation in found.items():
            assert documentation == declared[attribute].usd_doc(), (name, attribute)


def test_every_node_plug_of_a_declared_parameter_is_the_declaration():
    """No node gives a declared parameter a default or documentation of its own (the Eye node's focus and field
    of view included)."""
    from rays_vfx.pipeline.node import discover_nodes

    own = []
    for name, node_type in discover_nodes().items():
        for plug_name, plug in node_type.plugs.items():
            declared = params.BY_NAME.get(plug_name)
            if declared is not None and (plug.default, plug.doc) != (declared.default, declared.help_text()):
                own.append(f"{name}.{plug_name}: {plug.default!r}")
    assert own == []
