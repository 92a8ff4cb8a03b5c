"""Blender side of bench_production.py (run under a Python with ``bpy==5.0.1``): one of the truth suite's Cycles
scenes as a production frame, a focus pull exported with Blender's own USD exporter, and Blender's compositor
Defocus node timed on that frame at each pulled focus.

    python blender_production.py OUTDIR --scene silhouette --width 1920 --height 1080 --frames 8 \
        --near-m 3 --far-m 5 [--focal-length-mm 85 --f-number 1.4] [--objects] [--blender-frames 3]

Writes into OUTDIR: ``pinhole.exr`` and ``depth.exr`` (the whole scene, pinhole; planar View Z), with
``--objects`` ``object.<k>.color.exr``/``object.<k>.depth.exr`` (each object alone, for the deep frame),
``rack.usda`` (the camera, its focus keyed linearly from --near-m at frame 1 to --far-m at the last frame) and
``production.json`` (lens, objects, Blender's seconds per Defocus frame, after one untimed set-up frame).
Objects are hidden from rendering while Defocus is timed, so each frame's cost is the compositor's, not a Cycles
render's.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "truth"))

import blender_scenes as bs  # noqa: E402  (needs the path above)
from production_shot import add_shot_arguments  # noqa: E402  (beside this file)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("outdir", type=Path)
    add_shot_arguments(parser)
    parser.add_argument("--samples", type=int, default=16, help="pinhole samples (timing only needs the pixels)")
    parser.add_argument("--objects", action="store_true", help="also each object alone, for the deep frame")
    args = parser.parse_args()
    if args.scene not in bs.SCENES:
        parser.error(f"--scene: one of {', '.join(sorted(bs.SCENES))}")
    args.outdir.mkdir(parents=True, exist_ok=True)
    spec = dict(bs.SCENES[args.scene])
    spec |= {"focal_length_mm": args.focal_length_mm or spec["focal_length_mm"]}
    spec |= {"f_number": args.f_number or spec["f_number"], "focus_distance_m": args.near_m}
    scene = bs.build_scene(spec, args.width, args.height)
    camera = scene.camera.data
    camera.dof.use_dof = True  # Blender exports fStop and focusDistance only for a camera with depth of field
    for frame, focus in ((1, args.near_m), (args.frames, args.far_m)):
        camera.dof.focus_distance = focus
        camera.dof.keyframe_insert("focus_distance", frame=frame)
    for curve in (
        camera.animation_data.action.layers[0].strips[0].channelbag(camera.animation_data.action.slots[0]).fcurves
    ):
        for key in curve.keyframe_points:
            key.interpolation = "LINEAR"
    scene.frame_start, scene.frame_end = 1, args.frames
    bpy = bs.bpy
    bpy.ops.wm.usd_export(
        filepath=str(args.outdir / "rack.usda"),
        export_animation=True,
        export_meshes=False,
        export_materials=False,
        export_lights=False,
    )
    scene.frame_set(1)
    bs.render(scene, args.outdir / "pinhole.exr", samples=args.samples, dof=False)
    bs.render_depth(scene, args.outdir / "depth.exr", samples=4)
    objects = [obj for obj in scene.objects if obj.type == "MESH"]
    if args.objects:
        bs.render_objects(scene, args.outdir, samples=args.samples)
    for obj in objects:
        obj.hide_render = True
    seconds = []
    for k in range(-1, args.blender_frames):  # the first (set-up) frame is timed but not counted
        frame = 1 + round(max(k, 0) * (args.frames - 1) / max(args.blender_frames - 1, 1))
        scene.frame_set(frame)
        focus = scene.camera.data.dof.focus_distance
        blur_max = 1.25 * bs.max_blur_radius_px({**spec, "focus_distance_m": focus}, args.width) + 2
        start = time.perf_counter()
        bs.blender_defocus(
            scene,
            args.outdir / "pinhole.exr",
            args.outdir / "depth.exr",
            args.outdir / f"blender.{frame:04d}.exr",
            blur_max_px=blur_max,
        )
        seconds.append(time.perf_counter() - start)
    meta = {key: spec[key] for key in ("focal_length_mm", "f_number")}
    meta |= {key: spec[key] for key in ("blades", "blade_rotation_deg") if key in spec}
    meta |= {
        "scene": args.scene,
        "width": args.width,
        "height": args.height,
        "frames": args.frames,
        "near_m": args.near_m,
        "far_m": args.far_m,
        "objects": [obj.name for obj in objects],
        "blender_seconds": seconds[1:],
    }
    (args.outdir / "production.json").write_text(json.dumps(meta, indent=2))


if __name__ == "__main__":
    main()
