"""Benchmark (not a test): seconds per frame and peak memory, fast path against the naive full-frame path.

    .venv/bin/python benchmarks/bench_defocus.py            # the full matrix (a few minutes)
    .venv/bin/python benchmarks/bench_defocus.py --quick    # 1080p, 16 planes, large blur only

Frames are rays_vfx.io.synthetic.card_scene (depths 1.2-12 m and a ground plane) at 1920×1080 and 4096×2160, lens
50 mm on a 36 mm back focused at 3 m: f/8 ("small" blur, up to ~9 px at 1080p) or f/1.4 ("large", up to ~51 px
at 1080p and ~108 px at 4K), with the planes capped at 8, 16 or 32. "naive" convolves every depth interval
full-frame at full resolution with one padded FFT size and precomputed kernel spectra; "fast" crops each
interval to its bounding box plus the blur reach, applies kernels of radius ≤ 5 directly and wide ones at 1/2-1/8
resolution, with 7-smooth FFT sizes. Both fill occluded content the same way. Peak memory is measured with each
path in its own process; the timings come from one process running fast and naive frames alternately (shuffled
each round), so the shared machine's slow spells hit both sides of the ratio. The naive result is the reference
for the fast path's relative RMS error.
"""

from __future__ import annotations

import argparse
import multiprocessing
import random
import resource
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np


def _frame(width: int, height: int, f_number: float, planes: int):
    from rays_vfx.io.synthetic import card_scene
    from rays_vfx.optics.lens import ThinLens
    from rays_vfx.pipeline.frame import PlaneOptions, frame_bank

    lens = ThinLens(50.0, f_number, 3.0, 36.0)
    rgba, depth = card_scene(width, height)
    bank = frame_bank(lens, depth, rgba[..., 3], PlaneOptions(max_planes=planes))
    return lens, rgba, depth, bank


def measure_memory(width: int, height: int, f_number: float, planes: int, naive: bool, out: str) -> dict:
    """Run in a child process: two frames (cold, warm), save the result, report peak RSS."""
    from rays_vfx.compute.memory import retain_freed_memory
    from rays_vfx.renderer.composite import RenderSettings, defocus
    from rays_vfx.renderer.convolve import SpectrumCache

    retain_freed_memory()  # as the CLI does
    lens, rgba, depth, bank = _frame(width, height, f_number, planes)
    settings, cache = (RenderSettings.naive() if naive else RenderSettings()), SpectrumCache()
    defocus(rgba, depth, bank, settings, cache)
    np.save(out, defocus(rgba, depth, bank, settings, cache))
    blur = float(lens.coc_diameter_px_at_diopters(bank.diopters, width).max())
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"peak_mib": peak, "planes": len(bank.diopters), "blur_px": blur}


def measure_times(width: int, height: int, f_number: float, planes: int, rounds: int) -> dict:
    """Run in a child process: fast and naive frames alternately, in a shuffled order each round, so that the
    shared machine's slow spells hit both; seconds per frame (median, min) of each after one warm frame."""
    from rays_vfx.compute.memory import retain_freed_memory
    from rays_vfx.renderer.composite import RenderSettings, defocus
    from rays_vfx.renderer.convolve import SpectrumCache

    retain_freed_memory()
    _, rgba, depth, bank = _frame(width, height, f_number, planes)
    paths = {"fast": (RenderSettings(), SpectrumCache()), "naive": (RenderSettings.naive(), SpectrumCache())}
    times: dict[str, list[float]] = {name: [] for name in paths}
    for settings, cache in paths.values():
        defocus(rgba, depth, bank, settings, cache)
    for _ in range(rounds):
        for name in random.sample(list(paths), len(paths)):
            settings, cache = paths[name]
            start = time.perf_counter()
            defocus(rgba, depth, bank, settings, cache)
            times[name].append(time.perf_counter() - start)
    return {name: (statistics.median(t), min(t)) for name, t in times.items()}


def run(pool, function, *args) -> dict:
    return pool.apply(function, args)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="1080p, 16 planes, large blur only")
    parser.add_argument("--repeats", type=int, default=5, help="rounds of (fast, naive) frames (4K: one fewer)")
    args = parser.parse_args()
    frames = [("1080p", 1920, 1080)] + ([] if args.quick else [("4K", 4096, 2160)])
    plane_caps = [16] if args.quick else [8, 16, 32]
    blurs = [("large", 1.4)] if args.quick else [("small", 8.0), ("large", 1.4)]
    context = multiprocessing.get_context("spawn")
    print(
        "frame  planes blur(px)   fast s/frame (min)  naive s/frame (min)  ratio  fast peak MiB  naive peak MiB"
        "  rel RMS"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for label, width, height in frames:
            for caps in plane_caps:
                for blur_label, f_number in blurs:
                    files = {"fast": str(Path(tmp) / "fast.npy"), "naive": str(Path(tmp) / "naive.npy")}
                    memory = {}
                    for name, path in files.items():
                        with context.Pool(1, maxtasksperchild=1) as pool:
                            memory[name] = run(
                                pool, measure_memory, width, height, f_number, caps, name == "naive", path
                            )
                    rounds = args.repeats if width < 2000 else max(1, args.repeats - 1)
                    with context.Pool(1, maxtasksperchild=1) as pool:
                        times = run(pool, measure_times, width, height, f_number, caps, rounds)
                    a, b = np.load(files["fast"]), np.load(files["naive"])
                    rel_rms = float(np.sqrt(((a - b) ** 2).mean() / (b**2).mean()))
                    (fast, fast_min), (naive, naive_min) = times["fast"], times["naive"]
                    print(
                        f"{label:6} {memory['fast']['planes']:6d} {blur_label:5} {memory['fast']['blur_px']:4.0f}  "
                        f"{fast:7.3f} ({fast_min:.3f})      {naive:7.3f} ({naive_min:.3f})     {naive / fast:5.1f}x  "
                        f"{memory['fast']['peak_mib']:13.0f}  {memory['naive']['peak_mib']:14.0f}  {rel_rms:.1e}",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
