"""Benchmark (not a test): the marginal per-frame cost of a rack focus, rays_vfx against Blender's compositor
Defocus node on the same frame, on this machine, in the same run.

    .venv/bin/python benchmarks/bench_rack_focus.py --bpy-python /work/venv-bpy/bin/python [--frames 12]

Blender (``bpy==5.0.1`` in its own venv) renders the truth suite's occluder scene (50 mm f/1.4, blur up to
~18 px radius at 960×540; ``--focal-length-mm 85``: ~52 px) as a pinhole colour + depth frame and
times its Defocus node while the focus pulls
from 1.6 to 3.0 m (blender_rack_defocus.py). The same pixels become one RGBA+Z EXR and a USD camera with the same
focus keyed per frame; ``rays-vfx render --usd`` renders the sequence once with one frame and once with all of
them, and the marginal cost is the difference over the extra frames (start-up, imports and the first bank
excluded, as for Blender, whose start-up and scene build are outside its timed loop); the pair runs ``--repeats``
times and the median is kept, this shared machine being noisy.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pxr import Usd, UsdGeom

from rays_vfx.io.exr import read_parts, write_rgba_z
from rays_vfx.io.usd.author import author_camera

HERE = Path(__file__).resolve().parent


def _cli(*args: str) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "rays_vfx.cli", *args], check=True, capture_output=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bpy-python", required=True, help="a Python with bpy==5.0.1")
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--width", type=int, default=960)
    parser.add_argument("--height", type=int, default=540)
    parser.add_argument("--focal-length-mm", type=float, default=50.0, help="85 mm triples the blur of 50 mm")
    parser.add_argument("--repeats", type=int, default=3, help="rays_vfx runs (one frame, then all), median kept")
    args = parser.parse_args()
    near_m, far_m = 1.6, 3.0
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        subprocess.run(
            [
                args.bpy_python,
                str(HERE / "blender_rack_defocus.py"),
                str(work),
                "--width",
                str(args.width),
                "--height",
                str(args.height),
                "--frames",
                str(args.frames),
                "--near-m",
                str(near_m),
                "--far-m",
                str(far_m),
                "--focal-length-mm",
                str(args.focal_length_mm),
            ],
            check=True,
            capture_output=True,
        )
        blender = json.loads((work / "blender_timing.json").read_text())["seconds"]
        rgba = read_parts(work / "pinhole.exr")[0].pixels[..., :4]
        depth = read_parts(work / "depth.exr")[0].pixels[..., 0]
        write_rgba_z(work / "still.exr", np.ascontiguousarray(rgba), np.ascontiguousarray(depth), {})
        stage = Usd.Stage.CreateNew(str(work / "rack.usda"))
        UsdGeom.SetStageMetersPerUnit(stage, 1.0)
        focus = {k + 1: near_m + (far_m - near_m) * k / max(args.frames - 1, 1) for k in range(args.frames)}
        author_camera(
            stage,
            "/World/Cam",
            focal_length_mm=args.focal_length_mm,
            horizontal_aperture_mm=36.0,
            vertical_aperture_mm=36.0 * args.height / args.width,
            f_number=1.4,
            focus_distance_m=focus,
        )
        stage.GetRootLayer().Save()
        common = ["render", str(work / "still.exr"), "--usd", str(work / "rack.usda"), "--overwrite"]
        marginals = []
        for _ in range(args.repeats):
            one = _cli(*common, "-o", str(work / "one.####.exr"), "--frames", "1")
            many = _cli(*common, "-o", str(work / "many.####.exr"), "--frames", f"1-{args.frames}")
            marginals.append((many - one) / (args.frames - 1))
    ours = statistics.median(marginals)
    theirs = statistics.median(blender[1:])
    print(
        f"{args.width}x{args.height}, {args.frames} frames, focus {near_m}-{far_m} m, {args.focal_length_mm:g} mm f/1.4"
    )
    print(
        f"Blender 5.0.1 Defocus node: {theirs:.3f} s/frame (median of frames 2-{args.frames}; "
        f"range {min(blender):.2f}-{max(blender):.2f})"
    )
    print(
        f"rays_vfx render --usd:      {ours:.3f} s/frame marginal (median of {args.repeats} runs, range "
        f"{min(marginals):.3f}-{max(marginals):.3f}; last run {one:.2f} s for 1 frame, {many:.2f} s for "
        f"{args.frames})"
    )
    print(f"ratio: {theirs / ours:.1f}x")


if __name__ == "__main__":
    main()
