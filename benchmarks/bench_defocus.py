"""Benchmark (not a test): seconds per 1080p frame, fast path against the naive full-frame path, same run.

    .venv/bin/python benchmarks/bench_defocus.py [--planes 16] [--repeats 5]

The frame is rays_vfx.synthetic.card_scene at 1920×1080 (depths 1.2-12 m and a ground plane), lens 50 mm f/1.4
focused at 3 m on a 36 mm back (blur up to 48 px). "naive" convolves every depth interval full-frame with one
padded FFT size and precomputed kernel spectra; "fast" crops each interval to its bounding box plus the blur
reach, uses 7-smooth FFT sizes and direct filtering for radii ≤ 4 px. Both fill occluded content the same way.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import time

import numpy as np

from rays_vfx.fft import FFT_WORKERS
from rays_vfx.optics.lens import ThinLens
from rays_vfx.pipeline.job import PlaneOptions, frame_bank
from rays_vfx.render.composite import RenderSettings, defocus
from rays_vfx.render.convolve import SpectrumCache
from rays_vfx.synthetic import card_scene


def time_frames(rgba, depth, bank, settings, repeats):
    cache = SpectrumCache()
    result = defocus(rgba, depth, bank, settings, cache)  # warm: kernel spectra computed once
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        defocus(rgba, depth, bank, settings, cache)
        times.append(time.perf_counter() - start)
    return statistics.median(times), min(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--planes", type=int, default=16)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--width", type=int, default=1920)
    parser.add_argument("--height", type=int, default=1080)
    args = parser.parse_args()
    lens = ThinLens(50.0, 1.4, 3.0, 36.0)
    rgba, depth = card_scene(args.width, args.height)
    bank = frame_bank(lens, depth, rgba[..., 3], PlaneOptions(max_planes=args.planes))
    max_blur = float(lens.coc_diameter_px_at_diopters(bank.diopters, args.width).max())
    print(
        f"frame {args.width}x{args.height}, {len(bank.diopters)} planes, blur up to {max_blur:.0f} px, "
        f"FFT workers {FFT_WORKERS}"
    )
    fast_median, fast_min, fast = time_frames(rgba, depth, bank, RenderSettings(), args.repeats)
    naive_median, naive_min, naive = time_frames(rgba, depth, bank, RenderSettings.naive(), max(2, args.repeats // 2))
    rel_rms = float(np.sqrt(((fast - naive) ** 2).mean() / (naive**2).mean()))
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"naive: {naive_median:.3f} s/frame (min {naive_min:.3f})")
    print(f"fast:  {fast_median:.3f} s/frame (min {fast_min:.3f})")
    print(
        f"ratio naive/fast: {naive_median / fast_median:.2f}x; fast vs naive relative RMS {rel_rms:.1e}; "
        f"peak RSS {peak_mib:.0f} MiB"
    )


if __name__ == "__main__":
    main()
