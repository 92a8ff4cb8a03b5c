"""Benchmark (not a test): a rack focus on production frames, end to end through the command line, against the
I/O floor, Blender's Defocus node and the flat frame, all measured in the same run on this machine.

    .venv/bin/python benchmarks/bench_production.py --bpy-python /tmp/bpy/bin/python            # 1080p, deep too
    .venv/bin/python benchmarks/bench_production.py --bpy-python ... --width 3840 --height 2160 --no-deep
    .venv/bin/python benchmarks/bench_production.py --bpy-python ... --scene occluder --width 960 --height 540 \
        --focal-length-mm 50 --near-m 1.6 --far-m 3.0

Blender (``bpy==5.0.1`` in its own venv, blender_production.py) renders a truth-suite scene with Cycles (default
``silhouette``: 85 mm f/1.4, HDR lights beside silhouettes, a floor over every depth) as a pinhole frame and,
for deep input, each object alone; it exports the camera's focus pull (--near-m → --far-m over --frames) with
its own USD exporter and times its Defocus node at frames of that pull. Here the frame becomes what a render
farm hands over: a multilayer EXR sequence (``RenderLayer.Combined`` half RGBA + ``RenderLayer.Depth.Z`` float,
zip; one file per frame) and a deep scanline EXR sequence (one sample per object per pixel, half RGBA + float Z).

Measured, per frame, each the median of --repeats runs:

* **I/O floor**: OpenImageIO alone reading a frame and writing it back in its own layout;
* **rays_vfx**: ``rays-vfx render input.####.exr --usd rack.usda`` over the sequence, as marginal seconds per
  frame ((N frames − 1 frame) / (N − 1): start-up, imports and the first bank excluded, as Blender's start-up
  and scene build are outside its timing), as EXR and as PNG through the OCIO config's default view; and the
  process's peak memory;
* **deep**: the same on the deep sequence;
* **Blender**: its Defocus node per frame (after one set-up frame).
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
from production_shot import add_shot_arguments, shot_arguments  # (beside this file)

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests" / "truth"))

_RUN = (
    "import resource, sys\n"
    "from rays_vfx.cli import main\n"
    "code = main(sys.argv[1:])\n"
    "print('peak_rss_kib', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)\n"
    "sys.exit(code)\n"
)


def _cli(*args: str) -> tuple[float, float]:
    """Seconds and peak resident memory (GiB) of one ``rays-vfx`` run."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _RUN, *args], capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode:
        raise SystemExit(f"rays-vfx {' '.join(args)} failed:\n{done.stderr}")
    peak = next(int(line.split()[1]) for line in done.stderr.splitlines() if line.startswith("peak_rss_kib"))
    return seconds, peak / 2**20


def _multilayer(raw: Path, out: Path) -> None:
    """Blender's pinhole colour and depth as one multilayer EXR (half RGBA + float Z, zip)."""
    from rays_vfx.io.exr import read_parts, write_parts

    rgba = read_parts(raw / "pinhole.exr")[0].pixels[..., :4]
    depth = read_parts(raw / "depth.exr")[0].pixels[..., 0]
    depth = np.where(depth > 0, depth, 1e10).astype(np.float32)  # nothing hit: far
    height, width = depth.shape
    spec = oiio.ImageSpec(width, height, 5, oiio.HALF)
    spec.channelnames = tuple(f"RenderLayer.Combined.{c}" for c in "RGBA") + ("RenderLayer.Depth.Z",)
    spec.channelformats = (oiio.HALF,) * 4 + (oiio.FLOAT,)
    spec.attribute("compression", "zip")
    write_parts(out, [spec], [np.concatenate([rgba, depth[..., None]], axis=-1)])


def _sequence(frame: Path, pattern: str, frames: int) -> str:
    """``frames`` copies of ``frame`` as a numbered sequence (each frame is its own file, read in turn)."""
    for k in range(1, frames + 1):
        shutil.copyfile(frame, frame.with_name(pattern.replace("####", f"{k:04d}")))
    return str(frame.with_name(pattern))


def _io_floor(frame: Path, work: Path, repeats: int) -> float:
    """Median seconds to read ``frame`` with OpenImageIO and write it back in its own layout."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        source = oiio.ImageInput.open(str(frame))
        spec = oiio.ImageSpec(source.spec())
        pixels = source.read_image(oiio.FLOAT)
        source.close()
        target = oiio.ImageOutput.create(str(work / "floor.exr"))
        target.open(str(work / "floor.exr"), spec)
        target.write_image(pixels)
        target.close()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _marginal(source: str, usd: Path, work: Path, frames: int, suffix: str, repeats: int) -> tuple[list, float]:
    """rays_vfx's marginal seconds per frame over the sequence (one per repeat) and its peak memory (GiB)."""
    common = ["render", source, "--usd", str(usd), "--overwrite", "--quiet"]
    marginals, peak = [], 0.0
    for _ in range(repeats):
        one, _ = _cli(*common, "-o", str(work / f"one.####.{suffix}"), "--frames", "1")
        many, memory = _cli(*common, "-o", str(work / f"many.####.{suffix}"), "--frames", f"1-{frames}")
        marginals.append((many - one) / (frames - 1))
        peak = max(peak, memory)
    return marginals, peak


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bpy-python", required=True, help="a Python with bpy==5.0.1")
    add_shot_arguments(parser)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-deep", action="store_true", help="skip the deep sequence")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work, raw = Path(tmp), Path(tmp) / "raw"
        blender = [args.bpy_python, str(HERE / "blender_production.py"), str(raw), *shot_arguments(args)]
        subprocess.run(blender + ([] if args.no_deep else ["--objects"]), check=True, capture_output=True)
        meta = json.loads((raw / "production.json").read_text())
        _multilayer(raw, work / "frame.exr")
        flat = _sequence(work / "frame.exr", "flat.####.exr", args.frames)
        floor = _io_floor(work / "frame.exr", work, 2 * args.repeats + 1)
        usd = raw / "rack.usda"
        exr, peak = _marginal(flat, usd, work, args.frames, "exr", args.repeats)
        png, _ = _marginal(flat, usd, work, args.frames, "png", args.repeats)
        rows = [("flat EXR", exr, peak), ("flat PNG (display view)", png, None)]
        if not args.no_deep:
            from deep_check import write_deep_scene

            write_deep_scene(raw, len(meta["objects"]), work / "frame.deep.exr")
            deep = _sequence(work / "frame.deep.exr", "deep.####.exr", args.frames)
            deep_times, deep_peak = _marginal(deep, usd, work, args.frames, "exr", args.repeats)
            rows.append(("deep EXR", deep_times, deep_peak))
    theirs = statistics.median(meta["blender_seconds"])
    print(
        f"{meta['scene']} {args.width}x{args.height}, {meta['focal_length_mm']:g} mm f/{meta['f_number']:g}, "
        f"focus {args.near_m:g} -> {args.far_m:g} m over {args.frames} frames"
    )
    print(f"I/O floor (OpenImageIO read + write): {floor:.3f} s/frame")
    print(f"Blender 5.0.1 Defocus node: {theirs:.3f} s/frame (median of {len(meta['blender_seconds'])})")
    flat_median = statistics.median(exr)
    for name, times, memory in rows:
        median = statistics.median(times)
        extra = f", peak {memory:.2f} GiB" if memory else ""
        print(
            f"rays_vfx {name}: {median:.3f} s/frame (range {min(times):.3f}-{max(times):.3f}{extra}): "
            f"{median / floor:.2f}x the I/O floor, {theirs / median:.1f}x faster than Blender, "
            f"{median / flat_median:.2f}x the flat EXR"
        )


if __name__ == "__main__":
    main()
