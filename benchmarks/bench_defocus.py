"""Benchmark (not a test): seconds per frame and peak memory, fast path against the naive full-frame path.

    .venv/bin/python benchmarks/bench_defocus.py            # the full matrix (a few minutes)
    .venv/bin/python benchmarks/bench_defocus.py --quick    # 1080p, 16 planes, large blur only

Frames are rays_vfx.synthetic.card_scene (depths 1.2-12 m and a ground plane) at 1920×1080 and 4096×2160, lens
50 mm on a 36 mm back focused at 3 m: f/8 ("small" blur, up to ~9 px at 1080p) or f/1.4 ("large", up to ~51 px
at 1080p and ~108 px at 4K), with the planes capped at 8, 16 or 32. "naive" convolves every depth interval
full-frame at full resolution with one padded FFT size and precomputed kernel spectra; "fast" crops each
interval to its bounding box plus the blur reach, applies kernels of radius ≤ 4 directly and wide ones at 1/2-1/8
resolution, with 7-smooth FFT sizes. Both fill occluded content the same way. Each measurement runs in its own
process so its peak RSS is its own; the naive result is the reference for the fast path's relative RMS error.
"""

from __future__ import annotations

import argparse
import multiprocessing
import resource
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np


def measure(width: int, height: int, f_number: float, planes: int, naive: bool, repeats: int, out: str) -> dict:
    """Run in a child process: warm once, time ``repeats`` frames, save the result, report peak RSS."""
    from rays_vfx.memory import retain_freed_memory
    from rays_vfx.optics.lens import ThinLens
    from rays_vfx.pipeline.job import PlaneOptions, frame_bank
    from rays_vfx.render.composite import RenderSettings, defocus
    from rays_vfx.render.convolve import SpectrumCache
    from rays_vfx.synthetic import card_scene

    retain_freed_memory()  # as the CLI does
    lens = ThinLens(50.0, f_number, 3.0, 36.0)
    rgba, depth = card_scene(width, height)
    bank = frame_bank(lens, depth, rgba[..., 3], PlaneOptions(max_planes=planes))
    settings = RenderSettings.naive() if naive else RenderSettings()
    cache = SpectrumCache()
    start = time.perf_counter()
    result = defocus(rgba, depth, bank, settings, cache)
    cold = time.perf_counter() - start
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        defocus(rgba, depth, bank, settings, cache)
        times.append(time.perf_counter() - start)
    np.save(out, result)
    blur = float(lens.coc_diameter_px_at_diopters(bank.diopters, width).max())
    return {
        "median": statistics.median(times) if times else cold,
        "min": min(times) if times else cold,
        "cold": cold,
        "peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "planes": len(bank.diopters),
        "blur_px": blur,
    }


def run(pool, *args) -> dict:
    return pool.apply(measure, args)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="1080p, 16 planes, large blur only")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    frames = [("1080p", 1920, 1080)] + ([] if args.quick else [("4K", 4096, 2160)])
    plane_caps = [16] if args.quick else [8, 16, 32]
    blurs = [("large", 1.4)] if args.quick else [("small", 8.0), ("large", 1.4)]
    context = multiprocessing.get_context("spawn")
    print("frame  planes blur(px)   fast s/frame (min)  naive s/frame  ratio  fast peak MiB  naive peak MiB  rel RMS")
    with tempfile.TemporaryDirectory() as tmp:
        for label, width, height in frames:
            for caps in plane_caps:
                for blur_label, f_number in blurs:
                    fast_file, naive_file = str(Path(tmp) / "fast.npy"), str(Path(tmp) / "naive.npy")
                    with context.Pool(1, maxtasksperchild=1) as pool:
                        fast = run(pool, width, height, f_number, caps, False, args.repeats, fast_file)
                    naive_repeats = 1 if width > 2000 else max(1, args.repeats - 1)
                    with context.Pool(1, maxtasksperchild=1) as pool:
                        naive = run(pool, width, height, f_number, caps, True, naive_repeats, naive_file)
                    a, b = np.load(fast_file), np.load(naive_file)
                    rel_rms = float(np.sqrt(((a - b) ** 2).mean() / (b**2).mean()))
                    print(
                        f"{label:6} {fast['planes']:6d} {blur_label:5} {fast['blur_px']:4.0f}  "
                        f"{fast['median']:7.3f} ({fast['min']:.3f})      {naive['median']:8.3f}  "
                        f"{naive['median'] / fast['median']:5.1f}x  {fast['peak_mib']:13.0f}  {naive['peak_mib']:14.0f}"
                        f"  {rel_rms:.1e}",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
