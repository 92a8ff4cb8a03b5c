"""Benchmark (not a test): traced visibility for deep input, seconds per frame next to the fast deep path and the
flat renderer in the same run, and where the traced mode's time goes.

    .venv/bin/python benchmarks/bench_traced.py [--rays 256]

Frames: the synthetic card scene as a deep frame (bench_deep.deep_samples: haze, the visible surface and the wall
behind it, ~3 samples a pixel) at 960×540 and 1920×1080, 50 mm f/1.4 focused at 3 m; and the truth suite's
Cycles deep renders (fence: a fence at 55 px blur; silhouette), with their own lenses. Each figure is the median
of three runs after a warm-up; the breakdown is the traced run's own log line (region, rays, tracing).
"""

from __future__ import annotations

import argparse
import functools
import json
import logging
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).parents[1]))

from bench_deep import deep_samples  # noqa: E402

from rays_vfx.io.deep import read_deep  # noqa: E402
from rays_vfx.io.flat import read_flat  # noqa: E402
from rays_vfx.io.synthetic import card_scene  # noqa: E402
from rays_vfx.optics.lens import ThinLens  # noqa: E402
from rays_vfx.pipeline.frame import DepthOptions, PlaneOptions, deep_bank, frame_bank, frame_depth_m  # noqa: E402
from rays_vfx.renderer.composite import RenderSettings, defocus  # noqa: E402
from rays_vfx.renderer.deep import defocus_deep  # noqa: E402
from tests.truth import scene_lens  # noqa: E402

TRUTH = Path(__file__).parents[1] / "tests" / "truth" / "data"


class _Breakdown(logging.Handler):
    """Keeps the traced run's last log line."""

    line = ""

    def emit(self, record: logging.LogRecord) -> None:
        if "traced visibility" in record.getMessage():
            self.line = record.getMessage()


def _median(work) -> float:
    work()  # warm: compiled passes loaded, spectra cached
    times = []
    for _ in range(3):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _row(name: str, deep, bank, flat, rays: int, breakdown: _Breakdown) -> None:
    fast_s = _median(lambda: defocus_deep(deep, bank))
    traced_s = _median(lambda: defocus_deep(deep, bank, RenderSettings(visibility="traced", trace_rays=rays)))
    flat_s = _median(flat)
    print(
        f"{name}: flat {flat_s:.2f} s, deep fast {fast_s:.2f} s, deep traced {traced_s:.2f} s "
        f"({traced_s / fast_s:.1f}x fast, {traced_s / flat_s:.1f}x flat); {breakdown.line}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rays", type=int, default=256)
    args = parser.parse_args()
    from rays_vfx.compute.memory import retain_freed_memory

    retain_freed_memory()  # as the CLI does
    breakdown = _Breakdown()
    logger = logging.getLogger("rays_vfx.renderer.deep")
    logger.addHandler(breakdown)
    logger.setLevel(logging.INFO)
    lens = ThinLens(50.0, 1.4, 3.0, 36.0)
    for width, height in ((960, 540), (1920, 1080)):
        rgba, depth = card_scene(width, height)
        deep = deep_samples(rgba, depth)
        bank = frame_bank(lens, depth, rgba[..., 3], PlaneOptions())
        _row(
            f"cards {width}x{height} ({deep.samples_per_pixel:.1f} samples/px, {len(bank.diopters)} planes)",
            deep,
            bank,
            functools.partial(defocus, rgba, depth, bank),
            args.rays,
            breakdown,
        )
    scenes = json.loads((TRUTH / "scenes.json").read_text())
    for scene in ("fence", "silhouette"):
        meta = scenes[scene]
        lens = scene_lens(meta)
        deep = read_deep(TRUTH / f"{scene}.deep.exr")
        bank = deep_bank(lens, deep, PlaneOptions())
        frame = read_flat(TRUTH / f"{scene}.input.exr")
        depth = frame_depth_m(frame, lens, DepthOptions())
        flat_bank = frame_bank(lens, depth, frame.rgba[..., 3], PlaneOptions())
        _row(
            f"Cycles {scene} {deep.width}x{deep.height} ({len(bank.diopters)} planes)",
            deep,
            bank,
            functools.partial(defocus, frame.rgba, depth, flat_bank),
            args.rays,
            breakdown,
        )


if __name__ == "__main__":
    main()
