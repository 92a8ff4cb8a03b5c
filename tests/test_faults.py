"""Faults: a killed render leaves either no frame or a complete one; SIGTERM stops promptly and cleans up."""

import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from rays_vfx.io.exr import read_parts
from rays_vfx.synthetic import card_scene
from tests.conftest import rgbaz

LENS = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "3"]


@pytest.fixture(scope="module")
def big_frame(tmp_path_factory):
    from tests.conftest import write_exr_parts

    rgba, depth = card_scene(1920, 1080)
    return write_exr_parts(tmp_path_factory.mktemp("in") / "frame.exr", {None: rgbaz(rgba, depth)})


def start(frame, out):
    return subprocess.Popen(
        [sys.executable, "-m", "rays_vfx.cli", "render", str(frame), "-o", str(out), *LENS],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )  # fmt: skip


@pytest.mark.parametrize("delay_s", [0.4, 0.8, 1.2, 1.6, 2.0, 2.4, 2.8, 3.5])
def test_sigkill_at_any_moment_leaves_no_frame_or_a_complete_one(big_frame, tmp_path, delay_s):
    out = tmp_path / "out.exr"
    process = start(big_frame, out)
    time.sleep(delay_s)
    process.kill()
    process.wait(timeout=10)
    if out.exists():  # complete: every pixel readable, finite, the render's header present
        (part,) = read_parts(out)
        assert part.pixels.shape == (1080, 1920, 5) and np.all(np.isfinite(part.pixels))
        assert part.spec.getattribute("rays:software")
    assert [p.name for p in tmp_path.iterdir() if p.name != "out.exr" and not p.name.startswith(".out")] == []


def test_sigterm_stops_within_ten_seconds_and_removes_partial_files(big_frame, tmp_path):
    out = tmp_path / "out.exr"
    process = start(big_frame, out)
    time.sleep(1.5)
    sent = time.perf_counter()
    process.send_signal(signal.SIGTERM)
    code = process.wait(timeout=10)
    assert time.perf_counter() - sent < 10
    if code == 0:  # it had finished
        assert out.exists()
    else:
        assert code == 130 and not out.exists()
        assert b"interrupted" in process.stderr.read()
    assert not list(tmp_path.glob(".out*")), "temporary file left behind"
