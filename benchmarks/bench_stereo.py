"""Benchmark (not a test): OpenEXR's stereo Beachball frames (2048×1556 display window, 20 channels, two views, in
one part and in ten) per frame, against the I/O floor of the same files, in the same run.

    .venv/bin/python benchmarks/bench_stereo.py [--repeats 3]

The render is a 50 mm f/2 lens focused at 3 m (the frames' depth in tenths of their units), both views, every AOV
defocused, through the same graph the command line builds (in one process: start-up excluded, the first frame
of each layout rendered once before timing). The I/O floor reads every part of the frame and writes it back in
its own layout (the same reader and writer). Ratios are render / floor; medians of ``--repeats`` runs.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from rays_vfx.io.exr import read_parts
from rays_vfx.io.flat import read_views, write_like
from rays_vfx.pipeline.executors import run_frames
from rays_vfx.pipeline.render_graph import render_graph

SAMPLES = Path(__file__).resolve().parent.parent / "tests" / "data" / "openexr-images"
LENS = {"focal_length_mm": 50.0, "f_number": 2.0, "focus_distance_m": 3.0, "sensor_width_mm": 36.0}


def _io_floor(source: Path, target: Path) -> float:
    start = time.perf_counter()
    frames = read_views(source)
    write_like([(frame, frame.rgba, {}) for frame in frames.values()], target)
    return time.perf_counter() - start


def _render(source: Path, target: Path) -> float:
    graph = render_graph(
        input=str(source), output=str(target), optics_node="Camera", optics=LENS, read={"depth_unit_m": 0.1}
    )
    start = time.perf_counter()
    list(run_frames(graph, [1], overwrite=True))
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        print(f"{'frame':24s} {'render s':>9s} {'I/O s':>7s} {'ratio':>6s}")
        for layout in ("singlepart", "multipart"):
            for frame in (1, 2):
                source = SAMPLES / f"{layout}.{frame:04d}.exr"
                read_parts(source)  # the file in the page cache
                _render(source, out / "warm.exr")
                renders = [_render(source, out / "dof.exr") for _ in range(args.repeats)]
                floors = [_io_floor(source, out / "copy.exr") for _ in range(args.repeats)]
                r, f = statistics.median(renders), statistics.median(floors)
                print(f"{source.name:24s} {r:9.2f} {f:7.2f} {r / f:6.1f}")


if __name__ == "__main__":
    main()
