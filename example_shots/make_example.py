"""Write the example shot's input: a procedural 960×540 scene with exact planar depth, as RGBA half + Z float EXR.

    python example_shots/make_example.py OUTDIR

The scene (rays_vfx.synthetic.card_scene) is a near box at 1.2 m, a figure at 3 m, a card at 6 m, a ground plane
and a wall at 12 m, with small HDR highlights; framed for a 50 mm lens on a 36 mm film back.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from rays_vfx.io.exr import write_parts
from rays_vfx.synthetic import card_scene

WIDTH, HEIGHT = 960, 540


def main(outdir: Path) -> Path:
    outdir.mkdir(parents=True, exist_ok=True)
    rgba, depth = card_scene(WIDTH, HEIGHT, focal_length_mm=50.0, sensor_width_mm=36.0)
    spec = oiio.ImageSpec(WIDTH, HEIGHT, 5, oiio.HALF)
    spec.channelnames = ("R", "G", "B", "A", "Z")
    spec.channelformats = (oiio.HALF,) * 4 + (oiio.FLOAT,)
    spec.attribute("compression", "zip")
    spec.attribute("rays:description", "rays_vfx example: procedural scene, planar depth in metres")
    path = outdir / "scene.exr"
    write_parts(path, [spec], [np.concatenate([rgba, depth[..., None]], axis=-1)])
    print(f"wrote {path}")
    return path


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).parent / "still")
