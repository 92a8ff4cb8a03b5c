"""A real Dask cluster on loopback: every frame once, identical to a single-process render, even when a worker
is killed mid-job."""

import os
import signal
import threading
import time

import pytest
from dask.distributed import LocalCluster

from rays_vfx.cli import main
from rays_vfx.io.synthetic import card_scene
from rays_vfx.pipeline.distributed import render_on_cluster
from rays_vfx.pipeline.executors import run_frames
from tests.conftest import camera_stage, lens_graph, rgbaz

FRAMES = list(range(1001, 1013))


def rack_focus_stage(folder) -> str:
    """A metre stage whose 50 mm f/1.4 camera pulls focus 1.5 → 3.7 m over the frames."""
    stage = camera_stage(
        folder / "rack.usda",
        prim_path="/World/Cam",
        focal_length_mm=50.0,
        horizontal_aperture_mm=36.0,
        vertical_aperture_mm=20.25,
        f_number=1.4,
        focus_distance_m={f: 1.5 + 0.2 * (f - 1001) for f in FRAMES},
    )
    stage.GetRootLayer().Save()
    return str(folder / "rack.usda")


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as local:
        yield local


def test_frames_once_and_identical_with_a_worker_killed_mid_job(cluster, write_exr, tmp_path):
    local = cluster
    rgba, depth = card_scene(480, 270)
    still = write_exr("still.exr", rgbaz(rgba, depth))
    usd = rack_focus_stage(tmp_path)
    single = lens_graph(still, tmp_path / "single" / "f.####.exr", usd=usd)
    assert [s for _, s, _ in run_frames(single, FRAMES)] == ["rendered"] * len(FRAMES)

    pids = [nanny.process.pid for nanny in local.workers.values()]  # the worker processes under the nannies
    killed = []

    def kill_one_worker():  # once a few frames are done, SIGKILL one worker process
        deadline = time.time() + 60
        while time.time() < deadline and len(list((tmp_path / "dask").glob("f.*.exr"))) < 3:
            time.sleep(0.05)
        os.kill(pids[0], signal.SIGKILL)
        killed.append(pids[0])

    killer = threading.Thread(target=kill_one_worker)
    killer.start()
    graph = lens_graph(still, tmp_path / "dask" / "f.####.exr", usd=usd)
    finished = list(render_on_cluster(graph, FRAMES, scheduler=local.scheduler_address))
    killer.join()
    assert killed
    assert sorted(frame for frame, _ in finished) == FRAMES  # every frame reported exactly once
    for frame in FRAMES:
        ours = (tmp_path / "dask" / f"f.{frame:04d}.exr").read_bytes()
        assert ours == (tmp_path / "single" / f"f.{frame:04d}.exr").read_bytes()
    assert sorted(p.name for p in (tmp_path / "dask").iterdir()) == [f"f.{f:04d}.exr" for f in FRAMES]


def test_command_line_local_workers_and_resume(write_exr, tmp_path, capsys):
    rgba, depth = card_scene(160, 90)
    still = write_exr("still.exr", rgbaz(rgba, depth))
    args = [
        "render",
        str(still),
        "-o",
        str(tmp_path / "o.####.exr"),
        "--frames",
        "1-4",
        "--workers",
        "2",
        "--focal-length-mm",
        "50",
        "--fstop",
        "2",
        "--focus-distance-m",
        "3",
    ]
    assert main(args) == 0
    assert capsys.readouterr().out.count(": rendered") == 4
    assert main(args) == 0
    assert capsys.readouterr().out.count(": up to date") == 4
