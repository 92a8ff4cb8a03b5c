"""Benchmark (not a test): a 1920×1080 deep frame with ~3 samples per pixel, seconds per frame.

    .venv/bin/python benchmarks/bench_deep.py

Samples per pixel: the visible surface of rays_vfx.io.synthetic.card_scene, the 12 m wall behind it, and a thin
volumetric haze sample (alpha 0.05 from 2 to 2.5 m) in front. Lens 50 mm f/1.4 focused at 3 m, 16 planes.
Reported: building the samples, reading them back from a real deep EXR, and the defocus itself; against the flat
renderer on the visible surface alone.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from rays_vfx.io.deep import DeepFrame, read_deep
from rays_vfx.io.synthetic import card_scene
from rays_vfx.optics.lens import ThinLens
from rays_vfx.pipeline.frame import PlaneOptions, frame_bank
from rays_vfx.renderer.composite import defocus
from rays_vfx.renderer.deep import defocus_deep


def deep_samples(rgba: np.ndarray, depth: np.ndarray) -> DeepFrame:
    height, width = depth.shape
    n = height * width
    pixels = np.arange(n)
    wall = np.full(n, 12.0, np.float32)
    behind = depth.ravel() < 12.0
    haze = np.tile(np.array([0.02, 0.02, 0.025, 0.05], np.float32), (n, 1))
    pixel = np.concatenate([pixels, pixels, pixels[behind]])
    colour = np.concatenate([haze, rgba.reshape(-1, 4), np.tile([0.3, 0.28, 0.25, 1.0], (int(behind.sum()), 1))])
    z = np.concatenate([np.full(n, 2.0, np.float32), depth.ravel(), wall[behind]])
    zback = np.concatenate([np.full(n, 2.5, np.float32), depth.ravel(), wall[behind]])
    return DeepFrame(Path("bench.exr"), height, width, pixel, colour.astype(np.float32), z, zback)


def main() -> None:
    from rays_vfx.compute.memory import retain_freed_memory
    from rays_vfx.io.deep import write_deep

    retain_freed_memory()  # as the CLI does
    rgba, depth = card_scene(1920, 1080)
    start = time.perf_counter()
    deep = deep_samples(rgba, depth)
    build = time.perf_counter() - start
    lens = ThinLens(50.0, 1.4, 3.0, 36.0)
    bank = frame_bank(lens, depth, rgba[..., 3], PlaneOptions(max_planes=16))
    defocus_deep(deep, bank)  # warm
    times = []
    for _ in range(3):
        start = time.perf_counter()
        defocus_deep(deep, bank)
        times.append(time.perf_counter() - start)
    flat_times = []
    for _ in range(3):
        start = time.perf_counter()
        defocus(rgba, depth, bank)
        flat_times.append(time.perf_counter() - start)
    with tempfile.TemporaryDirectory() as tmp:
        order = np.argsort(deep.pixel, kind="stable")
        per_pixel = np.split(
            np.column_stack([deep.rgba, deep.z, deep.zback])[order],
            np.cumsum(np.bincount(deep.pixel, minlength=deep.height * deep.width))[:-1],
        )
        path = Path(tmp) / "deep.exr"
        start = time.perf_counter()
        write_deep(path, deep.height, deep.width, [p.tolist() for p in per_pixel])
        write_s = time.perf_counter() - start
        start = time.perf_counter()
        read_deep(path)
        read_s = time.perf_counter() - start
    print(
        f"deep 1920x1080, {deep.samples_per_pixel:.2f} samples/pixel ({len(deep.z)} samples), "
        f"{len(bank.diopters)} planes"
    )
    flat_s = sorted(flat_times)[1]
    print(f"defocus: {sorted(times)[1]:.2f} s/frame (flat renderer on the visible surface: {flat_s:.2f} s)")
    print(f"read {read_s:.2f} s, write {write_s:.2f} s (test writer), build {build:.2f} s")


if __name__ == "__main__":
    main()
