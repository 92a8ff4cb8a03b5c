"""Shared fixtures: real EXR files written through OpenImageIO from arrays made in the test."""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from rays_vfx.io.exr import write_parts

PartSpec = Mapping[str, np.ndarray]

# Tests count the banks they build: none is read back from an earlier run's disk cache (tests/dpsf/
# test_bank_disk_cache.py turns it on in folders of its own).
os.environ["RAYS_BANK_CACHE_MB"] = "0"
# Passes run numba's JIT code, not a native module a render built in the background meanwhile (tests/renderer/
# test_native.py builds one in a folder of its own and holds its frames to the JIT's, bit for bit).
os.environ.setdefault("RAYS_NATIVE", "0")


def exr_spec(name: str | None, channels: PartSpec) -> oiio.ImageSpec:
    first = next(iter(channels.values()))
    height, width = first.shape
    spec = oiio.ImageSpec(width, height, len(channels), oiio.FLOAT)
    spec.channelnames = tuple(channels)
    spec.channelformats = tuple(oiio.FLOAT if n.endswith("Z") else oiio.HALF for n in channels)
    spec.attribute("compression", "zip")
    if name:
        spec.attribute("name", name)
    return spec


def write_exr_parts(path: Path, parts: Mapping[str | None, PartSpec]) -> Path:
    """Write one part per entry (name → {channel name → (H, W) array}) as a real EXR."""
    specs = [exr_spec(name, channels) for name, channels in parts.items()]
    for spec in specs:  # OpenEXR needs one display window for all parts
        spec.full_width, spec.full_height = specs[0].width, specs[0].height
    pixels = [np.stack(list(channels.values()), axis=-1) for channels in parts.values()]
    write_parts(path, specs, pixels)
    return path


@pytest.fixture
def write_exr(tmp_path: Path) -> Callable[..., Path]:
    def write(name: str, channels: PartSpec | None = None, *, parts: Mapping[str | None, PartSpec] | None = None):
        return write_exr_parts(tmp_path / name, parts if parts is not None else {None: channels or {}})

    return write


def rgbaz(rgba: np.ndarray, depth: np.ndarray) -> dict[str, np.ndarray]:
    """Bare R G B A Z channels of a frame."""
    return {"R": rgba[..., 0], "G": rgba[..., 1], "B": rgba[..., 2], "A": rgba[..., 3], "Z": depth}


def lens_graph(source, target, *, usd: str | None = None, **lens):
    """The render graph of a thin lens (parameters, or a USD camera) from ``source`` to ``target``."""
    from rays_vfx.pipeline.render_graph import render_graph

    optics = {"usd": usd, "camera": "/World/Cam"} if usd else lens
    return render_graph(input=str(source), output=str(target), optics_node="Camera", optics=optics)


def camera_stage(path: Path, prim_path: str = "/Cam", **camera):
    """A new USD stage at ``path`` (not yet saved) holding a UsdGeom.Camera at ``prim_path``: 50 mm f/2 focused at
    3 m on 36 × 20 mm film, unless ``camera`` (rays_vfx.io.usd.author.author_camera's keywords) says otherwise."""
    from pxr import Usd

    from rays_vfx.io.usd.author import author_camera

    stage = Usd.Stage.CreateNew(str(path))
    lens = {"focal_length_mm": 50, "horizontal_aperture_mm": 36, "vertical_aperture_mm": 20, "f_number": 2,
            "focus_distance_m": 3} | camera  # fmt: skip
    author_camera(stage, prim_path, **lens)
    return stage


def shot_stage(path: Path, settings: Mapping[str, object]) -> Path:
    """A USD shot at ``path``: a 50 mm f/1.4 camera focused at 3 m (36 × 20.25 mm film) and a RaysShotAPI prim
    naming it, with the shot attributes ``settings`` ("rays:shot:…" → value) authored. Returns the stage's path."""
    from pxr import Sdf

    stage = camera_stage(path, vertical_aperture_mm=20.25, f_number=1.4)
    shot = stage.DefinePrim("/Shot", "Scope")
    shot.ApplyAPI("RaysShotAPI")
    for name, value in settings.items():
        shot.GetAttribute(name).Set(value)
    shot.GetRelationship("rays:shot:camera").SetTargets([Sdf.Path("/Cam")])
    stage.GetRootLayer().Save()
    return path
