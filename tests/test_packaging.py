"""The wheel: one top-level import name, embeddable in a host process without changing it."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PROBE = r"""
import os, sys
import OpenImageIO as oiio
from pxr import Usd, UsdGeom
before = ({k: oiio.get_int_attribute(k) for k in ("try_all_readers", "limits:imagesize_MB", "limits:channels")},
          dict(os.environ))
stage = Usd.Stage.CreateInMemory()  # a host that opened a stage before importing rays_vfx
camera = UsdGeom.Camera.Define(stage, "/Cam").GetPrim()
camera.SetMetadata("apiSchemas", __import__("pxr").Sdf.TokenListOp.Create(prependedItems=["RaysLensAPI"]))
camera.CreateAttribute("rays:lens:apertureBlades", __import__("pxr").Sdf.ValueTypeNames.Int).Set(6)
import rays_vfx, rays_vfx.cli, rays_vfx.commands, rays_vfx.pipeline.executors, rays_vfx.renderer.composite
import rays_vfx.dpsf.pictures
import rays_vfx.io.usd.read as usd
from rays_vfx.pipeline.node import discover_nodes
after = ({k: oiio.get_int_attribute(k) for k in ("try_all_readers", "limits:imagesize_MB", "limits:channels")},
         dict(os.environ))
assert rays_vfx.__file__.startswith(sys.argv[1]), rays_vfx.__file__
assert sorted(discover_nodes()) == ["Camera", "ColorTransform", "DPSFBank", "Defocus", "Eye", "Read", "Write"]
assert before == after, (before[0], after[0], set(after[1].items()) ^ set(before[1].items()))
camera.GetAttribute("focalLength").Set(50.0); camera.GetAttribute("horizontalAperture").Set(36.0)
camera.GetAttribute("verticalAperture").Set(20.0); camera.GetAttribute("fStop").Set(2.0)
camera.GetAttribute("focusDistance").Set(300.0)
UsdGeom.SetStageMetersPerUnit(stage, 0.01)
sample = usd.camera_sample(camera, 1)  # schemas registered too late for USD: read from the prim and schema files
assert sample.blades == 6 and sample.anamorphic_squeeze == 1.0 and usd.has_api(camera, "RaysLensAPI"), sample
print("ok")
"""


@pytest.mark.slow
def test_the_wheel_embeds_cleanly(tmp_path):
    wheels, target, work = tmp_path / "wheels", tmp_path / "site", tmp_path / "work"
    work.mkdir()
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(ROOT)],
        check=True,
        capture_output=True,
    )
    (wheel,) = wheels.glob("rays_vfx-*.whl")
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target), str(wheel)],
        check=True,
        capture_output=True,
    )
    assert (next(target.glob("rays_vfx-*.dist-info")) / "top_level.txt").read_text().split() == ["rays_vfx"]
    assert (next(target.glob("rays_vfx-*.dist-info")) / "licenses" / "LICENSE").is_file()
    assert (target / "rays_vfx" / "py.typed").is_file() and (target / "rays_vfx" / "api.py").is_file()  # typed API
    (work / "nodes.py").write_text("raise SystemExit('the working folder shadowed the nodes')\n")
    (work / "usd_schemas.py").write_text("raise SystemExit('the working folder shadowed the schemas')\n")
    env = {"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    result = subprocess.run(
        [sys.executable, "-c", PROBE, str(target)], cwd=work, env=env, capture_output=True, text=True
    )
    assert result.returncode == 0 and result.stdout.strip() == "ok", result.stderr
