"""Faults: a killed render leaves either no frame or a complete one; SIGTERM stops promptly and cleans up."""

import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from rays_vfx.io.exr import read_parts
from rays_vfx.io.synthetic import card_scene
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
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )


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


def test_a_kill_inside_the_write_leaves_no_frame_and_the_next_run_removes_the_temporary(big_frame, tmp_path):
    """SIGKILL the moment the frame's temporary appears (certainly inside the write): no frame under the output's
    name, and the temporary is removed by the next run, which writes the whole frame."""
    out = tmp_path / "out.exr"
    process = start(big_frame, out)
    deadline = time.time() + 120
    while not list(tmp_path.glob(".out*")) and process.poll() is None and time.time() < deadline:
        time.sleep(0.0005)
    assert list(tmp_path.glob(".out*")), "the write was never seen under way"
    process.kill()
    process.wait(timeout=10)
    assert not out.exists(), "a partial frame under the output's name"
    assert (
        subprocess.run(
            [sys.executable, "-m", "rays_vfx", "render", str(big_frame), "-o", str(out), *LENS], capture_output=True
        ).returncode
        == 0
    )
    assert [p.name for p in tmp_path.iterdir()] == ["out.exr"]  # the killed run's temporary removed
    (part,) = read_parts(out)
    assert part.pixels.shape == (1080, 1920, 5) and np.all(np.isfinite(part.pixels))


def test_sigterm_mid_job_exits_130_within_ten_seconds_and_removes_partial_files(big_frame, tmp_path):
    out = tmp_path / "out.####.exr"
    command = [sys.executable, "-m", "rays_vfx", "render", str(big_frame), "-o", str(out), "--frames", "1-40", *LENS]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while not list(tmp_path.glob("out.*.exr")) and time.time() < deadline:  # mid-job: a frame is done
        time.sleep(0.01)
    sent = time.perf_counter()
    process.send_signal(signal.SIGTERM)
    code = process.wait(timeout=10)
    assert time.perf_counter() - sent < 10
    assert code == 130 and process.stderr.read().decode().strip() == "rays-vfx: interrupted"
    written = sorted(tmp_path.glob("out.*.exr"))
    assert 1 <= len(written) < 40 and not list(tmp_path.glob(".out*")), "temporary file left behind"
    for frame in written:  # every frame there is whole (a write under way when the stop came is finished)
        (part,) = read_parts(frame)
        assert part.pixels.shape == (1080, 1920, 5) and np.all(np.isfinite(part.pixels))


def _limit_file_size():  # a full disk, as the writer sees it: writes past 64 KiB fail with EFBIG
    import resource

    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))


def test_a_full_disk_is_reported_not_hidden(big_frame, tmp_path):
    out = tmp_path / "out.exr"
    result = subprocess.run(
        [sys.executable, "-m", "rays_vfx.cli", "render", str(big_frame), "-o", str(out), *LENS],
        capture_output=True,
        preexec_fn=_limit_file_size,
        timeout=60,
    )
    err = result.stderr.decode().strip()
    assert result.returncode == 4, err
    assert err.startswith(f"rays-vfx: error: {out}: write failed") and len(err.splitlines()) == 1
    assert not out.exists() and not list(tmp_path.glob(".out*"))


def test_rerun_is_byte_identical_and_concurrent_writers_do_not_corrupt(big_frame, tmp_path):
    first, second = tmp_path / "a.exr", tmp_path / "b.exr"
    for out in (first, second):
        assert (
            subprocess.run(
                [sys.executable, "-m", "rays_vfx.cli", "render", str(big_frame), "-o", str(out), *LENS],
                capture_output=True,
            ).returncode
            == 0
        )
    assert first.read_bytes() == second.read_bytes()
    shared = tmp_path / "same.exr"
    writers = [start(big_frame, shared) for _ in range(2)]
    assert [w.wait(timeout=60) for w in writers] == [0, 0]
    assert shared.read_bytes() == first.read_bytes()  # whichever rename landed last, the frame is whole


@pytest.mark.parametrize("delay_s", [0.15, 0.3, 0.5, 0.8])
@pytest.mark.parametrize("which", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_during_start_up_exits_130_cleanly(big_frame, tmp_path, delay_s, which):
    out = tmp_path / "out.####.exr"
    args = [sys.executable, "-m", "rays_vfx", "render", str(big_frame), "-o", str(out), "--frames", "1-3", *LENS]
    process = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    time.sleep(delay_s)
    process.send_signal(which)
    code = process.wait(timeout=20)
    err = process.stderr.read().decode().strip()
    assert code == 130, (code, err)  # never swallowed (a library's import catching it must not let frames render)
    assert err == "rays-vfx: interrupted"
    assert not list(tmp_path.glob(".out*"))


def test_a_sequence_stopped_and_rerun_equals_an_uninterrupted_one(tmp_path):
    from tests.conftest import write_exr_parts

    rgba, depth = card_scene(480, 270)
    plate = write_exr_parts(tmp_path / "plate.exr", {None: rgbaz(rgba, depth)})
    whole, resumed = tmp_path / "whole", tmp_path / "resumed"
    command = [sys.executable, "-m", "rays_vfx", "render", str(plate), "--frames", "1-12", *LENS, "-o"]
    assert subprocess.run([*command, str(whole / "f.####.exr")], capture_output=True).returncode == 0
    process = subprocess.Popen(
        [*command, str(resumed / "f.####.exr")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    time.sleep(2.5)
    process.send_signal(signal.SIGTERM)
    assert process.wait(timeout=20) in (0, 130)
    assert subprocess.run([*command, str(resumed / "f.####.exr")], capture_output=True).returncode == 0
    names = sorted(p.name for p in resumed.iterdir())
    assert names == sorted(p.name for p in whole.iterdir()) and len(names) == 12  # no temporaries either
    for name in names:
        assert (resumed / name).read_bytes() == (whole / name).read_bytes()


def test_a_stop_while_numba_compiles_is_raised_as_the_compiler_is_left(monkeypatch):
    """A stop raised inside numba's compiler (in LLVM's callbacks, which cannot pass it on) was lost and left the
    pass without code: exit 70 instead of 130. It waits for the compiler, and is raised as that is left."""
    from numba.core.compiler_lock import global_compiler_lock

    from rays_vfx.compute import jit as compiled
    from rays_vfx.pipeline import stop

    monkeypatch.setattr(stop, "_STOPPED", [])
    with pytest.raises(KeyboardInterrupt, match="signal 15"):
        with global_compiler_lock:
            with global_compiler_lock:  # nested, as a pass compiling another is
                stop._stop(signal.SIGTERM, None)  # held back: no exception here
            assert compiled._DEFERRED_STOPS == [signal.SIGTERM]  # still inside the outer compile
    assert compiled._DEFERRED_STOPS == [] and stop._STOPPED == [signal.SIGTERM]
    with pytest.raises(KeyboardInterrupt):
        stop._stop(signal.SIGTERM, None)  # outside the compiler: at once
