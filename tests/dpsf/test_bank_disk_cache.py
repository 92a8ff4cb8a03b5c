"""DPSF banks kept on disk between jobs: a second task reads the first one's banks back (the same frame to the
bit), a damaged file is rebuilt, the folder stays within its budget, tasks writing at once leave one good file,
and the cache can be turned off."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rays_vfx.dpsf.cache import BankCache, DiskBanks
from rays_vfx.dpsf.thin_lens import thin_lens_bank
from rays_vfx.io.exr import read_parts, write_rgba_z
from rays_vfx.io.synthetic import card_scene
from rays_vfx.optics.lens import ThinLens

LENS = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "3", "--sensor-width-mm", "36"]


def _render(tmp_path: Path, target: str, budget_mb: str = "64", *extra: str) -> subprocess.CompletedProcess:
    env = os.environ | {
        "RAYS_CACHE_DIR": str(tmp_path / "cache"),
        "RAYS_BANK_CACHE_MB": budget_mb,
        "RAYS_COMPILE_AHEAD": "0",
    }
    command = [
        sys.executable,
        "-m",
        "rays_vfx",
        "render",
        str(tmp_path / "plate.exr"),
        "-o",
        str(tmp_path / target),
        *LENS,
        "--cat-eye",
        "0.4",
        *extra,
    ]
    return subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)


@pytest.fixture
def plate(tmp_path: Path) -> Path:
    rgba, depth = card_scene(160, 90)
    write_rgba_z(tmp_path / "plate.exr", rgba, depth, {})
    return tmp_path / "plate.exr"


def _banks(tmp_path: Path) -> list[Path]:
    return sorted((tmp_path / "cache" / "banks").glob("*.npz"))


def test_a_second_task_reads_the_first_tasks_banks_and_renders_the_same_bits(tmp_path, plate):
    first = _render(tmp_path, "first.exr")
    assert first.returncode == 0, first.stderr
    assert "25 DPSF bank(s) built" in first.stdout  # a 5×5 field of banks (cat-eye)
    assert len(_banks(tmp_path)) == 25
    second = _render(tmp_path, "second.exr")
    assert second.returncode == 0, second.stderr
    assert "0 DPSF bank(s) built, 25 read back from the bank cache" in second.stdout
    (a,), (b,) = read_parts(tmp_path / "first.exr"), read_parts(tmp_path / "second.exr")
    np.testing.assert_array_equal(a.pixels, b.pixels)
    other = _render(tmp_path, "other.exr", "64", "--blades", "6")  # other optics: other banks
    assert "25 DPSF bank(s) built" in other.stdout and len(_banks(tmp_path)) == 50


def test_a_damaged_bank_file_is_rebuilt_and_written_again(tmp_path):
    disk = DiskBanks(tmp_path / "banks", 64 * 2**20)
    lens = ThinLens(50.0, 1.4, 3.0, 36.0)
    diopters = np.array([0.1, 0.3, 0.5])
    built = []

    def build():
        built.append(1)
        return thin_lens_bank(lens, 320, diopters)

    BankCache(disk=disk).bank("lens", 320, diopters, build)
    (path,) = sorted((tmp_path / "banks").glob("*.npz"))
    good = path.read_bytes()
    BankCache(disk=disk).bank("lens", 320, diopters, build)
    assert len(built) == 1 and disk.reads == 1
    for damage in (good[: len(good) // 2], good[:-40] + bytes(40), b"not a bank"):
        path.write_bytes(damage)
        bank = BankCache(disk=disk).bank("lens", 320, diopters, build)
        assert len(bank.kernels) == 3 and path.read_bytes() == good
    assert len(built) == 4
    stored = dict(np.load(path))
    stored["kernel1"] = stored["kernel1"] * 2  # a valid file whose arrays do not match their checksum
    with open(path, "wb") as out:
        np.savez(out, **stored)
    BankCache(disk=disk).bank("lens", 320, diopters, build)
    assert len(built) == 5 and path.read_bytes() == good


def test_the_folder_stays_within_its_budget_least_recently_used_first(tmp_path):
    lens = ThinLens(50.0, 1.4, 3.0, 36.0)
    disk = DiskBanks(tmp_path / "banks", 300_000)
    paths = []
    for k in range(8):
        diopters = np.array([0.1, 0.2 + 0.05 * k, 2.0])
        BankCache(disk=disk).bank("lens", 1920, diopters, lambda d=diopters: thin_lens_bank(lens, 1920, d))
        paths.append(disk.path(("lens", 1920, diopters.tobytes())))
        os.utime(paths[-1], ns=(k * 10**9, k * 10**9))  # an order the filesystem's clock cannot blur
    held = sorted((tmp_path / "banks").glob("*.npz"))
    assert sum(p.stat().st_size for p in held) <= 300_000 < sum(8 * [paths[-1].stat().st_size])
    assert paths[-1] in held and paths[0] not in held  # the newest kept, the oldest gone


def test_tasks_writing_at_once_leave_one_good_file_and_no_temporaries(tmp_path, plate):
    env = os.environ | {
        "RAYS_CACHE_DIR": str(tmp_path / "cache"),
        "RAYS_BANK_CACHE_MB": "64",
        "RAYS_COMPILE_AHEAD": "0",
    }
    command = [sys.executable, "-m", "rays_vfx", "render", str(plate), *LENS]
    tasks = [
        subprocess.Popen(
            [*command, "-o", str(tmp_path / f"task{k}.exr")],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for k in range(4)
    ]
    assert [task.wait(timeout=300) for task in tasks] == [0, 0, 0, 0], [t.stderr.read() for t in tasks]
    (stored,) = _banks(tmp_path)
    assert sorted(p.name for p in (tmp_path / "cache" / "banks").iterdir()) == [stored.name]
    assert DiskBanks(tmp_path / "cache" / "banks", 1 << 30).load(("x",)) is None
    pixels = [read_parts(tmp_path / f"task{k}.exr")[0].pixels for k in range(4)]
    for other in pixels[1:]:
        np.testing.assert_array_equal(other, pixels[0])


def test_turned_off_nothing_is_written_and_a_bad_budget_is_refused(tmp_path, plate):
    done = _render(tmp_path, "off.exr", "0")
    assert done.returncode == 0 and not (tmp_path / "cache" / "banks").exists()
    bad = _render(tmp_path, "bad.exr", "lots")
    assert bad.returncode == 2 and "RAYS_BANK_CACHE_MB" in bad.stderr and not (tmp_path / "bad.exr").exists()


def test_a_folder_that_cannot_be_written_does_not_stop_the_render(tmp_path, plate):
    (tmp_path / "cache").mkdir()
    (tmp_path / "cache" / "banks").write_text("a file where the folder should be")
    done = _render(tmp_path, "out.exr")
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "out.exr").is_file() and "25 DPSF bank(s) built" in done.stdout
