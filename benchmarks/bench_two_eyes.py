"""Benchmark (not a test): a stereo 1080p frame seen by two eyes, each with its own prescription, against the same
frame seen by one eye, in the same run: the second eye's bank is the only extra work.

    .venv/bin/python benchmarks/bench_two_eyes.py [--repeats 3]

The frame is the monovision example's scene (example_shots/make_example.py) at 1920×1080: right and left views
64 mm apart, each its own RGBA + Z, in one multi-view EXR. One eye: aberration-free, plano, for both views. Two
eyes: the right plano, the left plano add +1.50. 3.5 mm pupils, no accommodation, 39.6° field of view, ray-optics
DPSFs at 450/550/610 nm. Each render runs in this process through the command line's graph, its DPSF banks built
afresh (the in-memory caches cleared, no disk cache), the first render of each kind done once before timing.
Medians of ``--repeats``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ["RAYS_BANK_CACHE_MB"] = "0"  # every render builds its banks

from rays_vfx.cli import main as rays  # noqa: E402
from rays_vfx.pipeline.executors import shared_results  # noqa: E402
from rays_vfx.pipeline.frame import shared_banks, shared_spectra  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "example_shots"))
import make_example  # noqa: E402

EYES = ["--pupil-mm", "3.5", "--fov-deg", "39.6", "--focus-distance-m", "inf", "-q", "--overwrite"]
ONE = ["--eye", "aberration_free"]
TWO = [*ONE, "--rx", "right=plano", "--rx", "left=plano add +1.50"]


def _seconds(source: Path, target: Path, eyes: list[str], repeats: int) -> float:
    times = []
    for _ in range(repeats + 1):
        for cache in (shared_banks(), shared_spectra(), shared_results()):  # nothing kept from the run before
            cache.clear()
        start = time.perf_counter()
        assert rays(["render", str(source), "-o", str(target), *EYES, *eyes]) == 0
        times.append(time.perf_counter() - start)
    return statistics.median(times[1:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    repeats = parser.parse_args().repeats
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        make_example.monovision(folder, 1920, 1080)
        source = folder / "monovision" / "pair.exr"
        one = _seconds(source, folder / "one.exr", ONE, repeats)
        two = _seconds(source, folder / "two.exr", TWO, repeats)
    print(
        f"stereo 1920x1080: one eye {one:.2f} s, two eyes {two:.2f} s; ratio {two / one:.2f}×; the second "
        f"eye's extra {two - one:.2f} s"
    )


if __name__ == "__main__":
    main()
