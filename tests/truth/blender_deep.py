"""Ray-traced truth for deep input (run under a Python with ``bpy==5.0.1``): a scene rendered once per object,
so every surface along each pixel's ray is recorded, as a deep renderer would, plus Cycles' thin-lens truth.

For a scene of ``blender_scenes.SCENES`` this writes, into OUTDIR:

* ``object.<k>.color.exr`` - pinhole RGBA of object k alone (transparent film: alpha is its coverage);
* ``object.<k>.depth.exr`` - its planar depth (View Z, 0.01 px filter: one surface per pixel);
* ``pinhole.exr``/``depth.exr`` - the whole scene, as the flat renderer would get it;
* ``truth.exr`` - the whole scene through Cycles' thin lens; ``deep_scene.json`` - lens and object names.

deep_check.py packs the objects into a deep EXR (one sample per object per pixel) and scores rays_vfx on it.
Shading is pure emission and nothing casts light on anything else, so the objects' pinhole images composited
front to back are the whole scene's pinhole image.

    python blender_deep.py OUTDIR --scene occluder --width 640 --height 360 --samples 2048
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import blender_scenes as bs


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("outdir", type=Path)
    parser.add_argument("--scene", default="occluder")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=360)
    parser.add_argument("--samples", type=int, default=2048)
    parser.add_argument("--pinhole-samples", type=int, default=64)
    args = parser.parse_args()
    args.outdir.mkdir(parents=True, exist_ok=True)
    spec = bs.SCENES[args.scene]
    scene = bs.build_scene(spec, args.width, args.height)
    bs.render(scene, args.outdir / "pinhole.exr", samples=args.pinhole_samples, dof=False)
    bs.render_depth(scene, args.outdir / "depth.exr", samples=4)
    bs.render(scene, args.outdir / "truth.exr", samples=args.samples, dof=True)
    objects = bs.render_objects(scene, args.outdir, samples=args.pinhole_samples)
    meta = {k: spec[k] for k in ("focal_length_mm", "f_number", "focus_distance_m")}
    meta.update({k: spec[k] for k in ("blades", "blade_rotation_deg") if k in spec})
    meta.update(
        sensor_width_mm=bs.SENSOR_WIDTH_MM,
        width=args.width,
        height=args.height,
        samples=args.samples,
        objects=[obj.name for obj in objects],
    )
    (args.outdir / "deep_scene.json").write_text(json.dumps(meta, indent=2))


if __name__ == "__main__":
    main()
