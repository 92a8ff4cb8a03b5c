"""Benchmark (not a test): building eye DPSF banks, against naive baselines measured in the same run.

    .venv/bin/python benchmarks/bench_dpsf.py

* ray: 11 planes × 1 M rays, one wavelength, an aberrated 5 mm eye at 1280 px over 46°. Baseline: the same rays
  binned with np.histogram2d (the obvious way).
* wave: 3 wavelengths × 11 planes. Baseline: the same pupils through numpy.fft in complex128.
"""

from __future__ import annotations

import math
import time

import numpy as np

from rays_vfx.dpsf.ray import pupil_samples, ray_kernels
from rays_vfx.dpsf.wave import wave_kernels
from rays_vfx.io.wavefront_files import load_wavefront
from rays_vfx.optics.eye import Eye, pixel_pitch_rad

PLANES = [0.25 * i for i in range(11)]


def timed(function):
    start = time.perf_counter()
    result = function()
    return time.perf_counter() - start, result


def naive_ray_histograms(eye: Eye, pitch: float, rays: int) -> None:
    x, y = pupil_samples(eye.pupil_diameter_mm, rays)
    gx, gy = eye.simulated_wavefront.slope(x, y)
    for plane in PLANES:
        d = eye.defocus_diopters(plane, 555.0)
        u, v = (x * d - gx) * 1e-3 / pitch, (y * d - gy) * 1e-3 / pitch
        h = int(np.abs(np.concatenate([u, v])).max()) + 1
        np.histogram2d(v, u, bins=2 * h + 1, range=[[-h - 0.5, h + 0.5]] * 2)


def naive_wave(eye: Eye, n: int = 1024) -> None:
    c = np.linspace(-1, 1, n) * eye.pupil_diameter_mm
    x, y = np.meshgrid(c, c)
    inside = x**2 + y**2 <= (eye.pupil_diameter_mm / 2) ** 2
    w = np.where(inside, eye.simulated_wavefront.opd_um(x, y), 0)
    for lam in (450.0, 550.0, 610.0):
        for plane in PLANES:
            phase = 2 * np.pi / (lam * 1e-3) * (0.5 * eye.defocus_diopters(plane, lam) * (x**2 + y**2) - w)
            np.abs(np.fft.fft2(inside * np.exp(1j * phase))) ** 2


def main() -> None:
    wavefront, _ = load_wavefront("normal_mean")
    eye = Eye(wavefront, 5.0, 2.0)
    pitch = pixel_pitch_rad(46.0, 1280)
    ray_s, _ = timed(lambda: ray_kernels(eye, PLANES, pitch, [555.0], rays=1_000_000))
    ray_naive_s, _ = timed(lambda: naive_ray_histograms(eye, pitch, 1_000_000))
    wave_s, kernels = timed(lambda: wave_kernels(eye, PLANES, pitch, [450.0, 550.0, 610.0]))
    wave_naive_s, _ = timed(lambda: naive_wave(eye))
    print(
        f"ray:  11 planes x 1M rays: {ray_s:.2f} s (np.histogram2d baseline {ray_naive_s:.2f} s, "
        f"{ray_naive_s / ray_s:.1f}x)"
    )
    print(
        f"wave: 3 wavelengths x 11 planes: {wave_s:.2f} s, kernels up to {max(k.shape[-1] for k in kernels)} px "
        f"(numpy complex128 1024² baseline {wave_naive_s:.2f} s, {wave_naive_s / wave_s:.1f}x)"
    )
    print(f"pixel pitch {pitch * 180 * 60 / math.pi:.2f} arcmin")


if __name__ == "__main__":
    main()
