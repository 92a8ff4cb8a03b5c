"""Blender side of bench_rack_focus.py (run under a Python with ``bpy==5.0.1``): render the truth suite's
occluder scene's pinhole colour and depth at WIDTH×HEIGHT, then time Blender's compositor Defocus node on that
same frame while the camera's focus distance is pulled, frame by frame.

    python blender_rack_defocus.py OUTDIR --width 960 --height 540 --frames 12 --near-m 1.6 --far-m 3.0 \
        [--focal-length-mm 50]

Writes OUTDIR/pinhole.exr, OUTDIR/depth.exr and OUTDIR/blender_timing.json (seconds per frame). Scene objects
are hidden from rendering while timing, so each frame's cost is the compositor's, not a Cycles render's.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "truth"))

import blender_scenes as bs  # noqa: E402  (needs the path above)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("outdir", type=Path)
    parser.add_argument("--width", type=int, default=960)
    parser.add_argument("--height", type=int, default=540)
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--near-m", type=float, default=1.6)
    parser.add_argument("--far-m", type=float, default=3.0)
    parser.add_argument("--focal-length-mm", type=float, default=50.0)
    args = parser.parse_args()
    args.outdir.mkdir(parents=True, exist_ok=True)
    spec = {**bs.SCENES["occluder"], "focal_length_mm": args.focal_length_mm}
    scene = bs.build_scene(spec, args.width, args.height)
    bs.render(scene, args.outdir / "pinhole.exr", samples=32, dof=False)
    bs.render_depth(scene, args.outdir / "depth.exr", samples=4)
    for obj in scene.objects:
        if obj.type != "CAMERA":
            obj.hide_render = True
    blur_max = 1.25 * bs.max_blur_radius_px({**spec, "focus_distance_m": args.near_m}, args.width) + 2
    seconds = []
    for k in range(args.frames):
        focus = args.near_m + (args.far_m - args.near_m) * k / max(args.frames - 1, 1)
        scene.camera.data.dof.focus_distance = focus
        start = time.perf_counter()
        bs.blender_defocus(
            scene,
            args.outdir / "pinhole.exr",
            args.outdir / "depth.exr",
            args.outdir / f"blender.{k:04d}.exr",
            blur_max_px=blur_max,
        )
        seconds.append(time.perf_counter() - start)
    (args.outdir / "blender_timing.json").write_text(json.dumps({"seconds": seconds, "blur_max_px": blur_max}))


if __name__ == "__main__":
    main()
