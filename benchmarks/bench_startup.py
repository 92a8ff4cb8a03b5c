"""Benchmark (not a test): a farm task's cost from process start to the written frame, against the marginal frame
of a sequence, `oiiotool --info` and a warm cache, all measured in the same run.

    .venv/bin/python benchmarks/bench_startup.py [--repeats 3]

* one-frame task: ``rays-vfx render still.exr -o out.exr`` as a fresh process (warm compile and bank caches),
  with the native module (``python -m rays_vfx.compute.native`` builds it, timed here) and with numba's JIT
  (``RAYS_NATIVE=0``);
* marginal frame: (a 7-frame plate, each frame its own pixels, − its first frame alone) / 6, each a fresh
  process, so start-up cancels;
* ``info`` against ``oiiotool --info`` on the same file;
* a cold first render (empty ``$RAYS_CACHE_DIR``: nothing compiled, no bank on disk) against a warm one (with the
  native module, and with numba's JIT).

The lens is 50 mm f/1.4 focused at 3 m on a 36 mm film (the synthetic card scene). Medians of ``--repeats``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from rays_vfx.io.exr import write_rgba_z
from rays_vfx.io.synthetic import card_scene

LENS = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "3", "--sensor-width-mm", "36"]
RAYS = [sys.executable, "-m", "rays_vfx"]
OIIOTOOL = Path(sys.executable).with_name("oiiotool")


def _seconds(command: list[str], env: dict[str, str], repeats: int, before=None) -> float:
    """Median wall time of ``command`` as a fresh process (``before()`` run ahead of each, untimed)."""
    times = []
    for _ in range(repeats):
        if before is not None:
            before()
        start = time.perf_counter()
        subprocess.run(command, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def _case(folder: Path, width: int, height: int, env: dict[str, str], repeats: int) -> None:
    for frame in range(1, 8):  # a plate: each frame its own pixels (a still's frames would share one render)
        rgba, depth = card_scene(width, height, seed=frame)
        write_rgba_z(folder / f"plate_{width}.{frame:04d}.exr", rgba, depth.astype(np.float32), {})
    still = folder / f"plate_{width}.0001.exr"
    plate = [*RAYS, "render", str(folder / f"plate_{width}.####.exr"), *LENS, "-q", "--overwrite"]
    render = [*RAYS, "render", str(still), *LENS, "-q", "--overwrite"]
    subprocess.run([*render, "-o", str(folder / "warm.exr")], env=env, check=True)  # caches warm
    subprocess.run([*render, "-o", str(folder / "warm.exr")], env=env, check=True)  # (the second marks it so)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "rays_vfx.compute.native"], env=env, check=True, stdout=subprocess.DEVNULL)
    if width == 960:
        print(f"native module built in {time.perf_counter() - start:.1f} s (numba's cache warm)")
    jit_env = env | {"RAYS_NATIVE": "0"}
    one = _seconds([*render, "-o", str(folder / "one.exr")], env, repeats)
    jit = _seconds([*render, "-o", str(folder / "one.exr")], jit_env, repeats)
    first = _seconds([*plate, "-o", str(folder / "seq1.####.exr"), "--frames", "1"], env, repeats)
    seven = _seconds([*plate, "-o", str(folder / "seq7.####.exr"), "--frames", "1-7"], env, repeats)
    marginal = (seven - first) / 6
    print(
        f"{width}x{height}: one-frame task {one:.2f} s (numba's JIT: {jit:.2f} s, {jit / one:.2f}×); marginal frame "
        f"{marginal:.2f} s; task − marginal {one - marginal:.2f} s (JIT {jit - marginal:.2f} s); task / marginal "
        f"{one / marginal:.2f}× (JIT {jit / marginal:.2f}×)"
    )
    if width == 960:
        info = _seconds([*RAYS, "info", str(still)], env, repeats)
        oiio = _seconds([str(OIIOTOOL), "--info", "-v", str(still)], env, repeats)
        print(f"info {info:.2f} s; oiiotool --info {oiio:.2f} s; ratio {info / oiio:.1f}×")
        cold_folder = folder / "cold"
        cold_env = env | {"RAYS_CACHE_DIR": str(cold_folder)}

        def empty() -> None:
            shutil.rmtree(cold_folder, ignore_errors=True)

        cold = _seconds([*render, "-o", str(folder / "cold.exr")], cold_env, repeats, before=empty)
        print(
            f"cold first render {cold:.2f} s; warm {one:.2f} s (JIT {jit:.2f} s); cold − warm {cold - one:.2f} s "
            f"(against the JIT's warm task {cold - jit:.2f} s)"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    repeats = parser.parse_args().repeats
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        env.setdefault("RAYS_CACHE_DIR", str(folder / "cache"))
        for width, height in ((960, 540), (1920, 1080)):
            _case(folder, width, height, env, repeats)


if __name__ == "__main__":
    main()
