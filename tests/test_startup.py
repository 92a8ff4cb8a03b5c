"""A command imports only what it uses: a farm task's start-up is paid by every task (benchmarks/bench_startup.py
measures it); here, which libraries each command loads, in a fresh interpreter."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from rays_vfx.io.exr import write_rgba_z
from rays_vfx.io.synthetic import card_scene
from tests.conftest import camera_stage

#: Libraries that cost a tenth of a second or more to import, and what uses them.
HEAVY = ("numpy", "numba", "scipy", "scipy.ndimage", "cv2", "OpenImageIO", "PyOpenColorIO", "pxr", "dask",
         "distributed", "matplotlib", "tqdm")  # fmt: skip
LENS = ["--focal-length-mm", "50", "--fstop", "2", "--focus-distance-m", "3", "--sensor-width-mm", "36"]


def _imported(*argv: str) -> set[str]:
    code = (
        f"import sys, json; from rays_vfx.cli import main; code = main({list(argv)!r}); "
        f"print(json.dumps([code, [m for m in {HEAVY!r} if m in sys.modules]]))"
    )
    env = os.environ | {
        "RAYS_COMPILE_AHEAD": "0",
        "RAYS_NATIVE": "0",
    }  # (numba's JIT: with the native module, no numba)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    code, modules = json.loads(done.stdout.strip().splitlines()[-1])
    assert code == 0, done.stderr
    return set(modules)


@pytest.fixture(scope="module")
def plate(tmp_path_factory):
    folder = tmp_path_factory.mktemp("startup")
    rgba, depth = card_scene(96, 64)
    write_rgba_z(folder / "plate.exr", rgba, depth, {})
    return folder


def test_help_imports_none_of_them():
    assert _imported("--help") == set()
    assert _imported("render", "--help") == set()


def test_info_of_a_flat_frame_reads_and_describes_it_and_no_more(plate):
    assert _imported("info", str(plate / "plate.exr")) == {"numpy", "OpenImageIO", "PyOpenColorIO"}


def test_a_plain_render_loads_the_renderer_but_no_scheduler_stage_reader_plots_or_bars(plate):
    loaded = _imported("render", str(plate / "plate.exr"), "-o", str(plate / "out.exr"), *LENS)
    assert {"numpy", "numba", "OpenImageIO", "PyOpenColorIO"} <= loaded
    assert loaded.isdisjoint({"pxr", "dask", "distributed", "matplotlib", "tqdm", "scipy.ndimage"}), loaded


def test_what_is_used_is_loaded(plate):
    """The check above can fail: a USD camera loads pxr."""
    stage = camera_stage(plate / "cam.usda", vertical_aperture_mm=24)
    stage.GetRootLayer().Save()
    loaded = _imported(
        "render",
        str(plate / "plate.exr"),
        "-o",
        str(plate / "usd.exr"),
        "--usd",
        str(plate / "cam.usda"),
        "--frames",
        "1",
    )
    assert "pxr" in loaded and loaded.isdisjoint({"dask", "matplotlib"})


def test_the_command_line_and_its_commands_import_one_way():
    """No circle: commands never import the command line (the stop state is its own module)."""
    import ast
    from pathlib import Path

    import rays_vfx

    package = Path(rays_vfx.__file__).parent
    for module in ("commands.py", "pipeline/stop.py"):
        tree = ast.parse((package / module).read_text())
        imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)} | {
            a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names
        }
        assert "rays_vfx.cli" not in imported, module
    stop_tree = ast.parse((package / "pipeline" / "stop.py").read_text())
    assert not [
        n for n in ast.walk(stop_tree) if isinstance(n, ast.ImportFrom) and (n.module or "").startswith("rays_vfx")
    ]
