"""The native module (passes built ahead of time, loaded without numba): built into a cache folder of its own, it
gives the JIT's frames to the bit, a render with it imports no numba, its functions release the GIL, arguments of
undeclared types go to numba, and a damaged, stale or unbuildable module is never loaded or retried."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from rays_vfx.compute import native, passes, precompile
from rays_vfx.renderer import planes

DATA = Path(__file__).parents[1] / "truth" / "data"
STEREO = Path(__file__).parents[1] / "data" / "openexr-images" / "multipart.0001.exr"
LENS = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "3", "--sensor-width-mm", "36"]
ROOT = Path(__file__).parents[2]


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> dict[str, str]:
    """An environment whose cache folder holds a native module (numba's cache shared with the suite's)."""
    if not any(shutil.which(compiler) for compiler in ("cc", "gcc", "clang")):
        pytest.skip("no C compiler: the native module cannot be built here (numba's JIT serves)")
    folder = tmp_path_factory.mktemp("native_cache")
    suite_cache = precompile.cache_folder()
    suite_cache.mkdir(parents=True, exist_ok=True)
    (folder / "numba").symlink_to(suite_cache, target_is_directory=True)
    env = dict(os.environ, RAYS_CACHE_DIR=str(folder), RAYS_NATIVE="1", RAYS_COMPILE_AHEAD="0")
    done = subprocess.run(
        [sys.executable, "-m", "rays_vfx.compute.native"],
        env=env,
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    manifest = Path(done.stdout.strip().splitlines()[-1])
    assert manifest.parent == folder / "native" and manifest.stem.startswith("rays_passes_")
    return env


def _render(env: dict[str, str], native_on: bool, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "rays_vfx", "render", *args, "--overwrite", "-vv"],
        env=env | {"RAYS_NATIVE": "1" if native_on else "0"},
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.mark.parametrize(
    "case",
    [
        ["{data}/silhouette.input.exr", "--blades", "6", *LENS],  # flat, polygonal, HDR highlights
        ["{data}/occluder.deep.exr", "--holdout", "{data}/near_focus.deep.exr", *LENS],  # deep, a holdout
        ["{data}/hidden_light.deep.exr", "--visibility", "traced", "--trace-rays", "32", *LENS],
        [str(STEREO), "--eye", "keratoconus", "--pupil-mm", "5", "--fov-deg", "46", "--focus-distance-m", "2"],
    ],
    ids=["flat", "deep-holdout", "traced", "eye-stereo"],
)
def test_native_frames_are_the_jits_to_the_bit(built, tmp_path, case):
    args = [a.format(data=DATA) for a in case]
    frames = {}
    for native_on in (True, False):
        out = tmp_path / f"{'native' if native_on else 'jit'}.exr"
        done = _render(built, native_on, *args, "-o", str(out))
        assert done.returncode == 0, done.stderr[-2000:]
        said = next(line for line in done.stdout.splitlines() if "where the time went" in line)
        assert ("native passes" in said) == native_on and ("compiled passes" in said) != native_on, said
        frames[native_on] = out.read_bytes()
    assert frames[True] == frames[False]


def test_a_render_with_the_native_module_imports_no_numba(built, tmp_path):
    from rays_vfx.io.exr import write_rgba_z
    from rays_vfx.io.synthetic import card_scene as cards

    rgba, depth = cards(160, 96, highlights=10)
    write_rgba_z(tmp_path / "plate.exr", rgba, depth, {})
    code = (
        "import sys; from rays_vfx.cli import main; "
        f"code = main(['render', {str(tmp_path / 'plate.exr')!r}, '-o', {str(tmp_path / 'out.exr')!r}, *{LENS!r}]); "
        "print(code, 'numba' in sys.modules, 'llvmlite' in sys.modules)"
    )
    for native_on, loaded in (("1", "False False"), ("0", "True True")):  # the check can fail: numba's JIT loads it
        done = subprocess.run(
            [sys.executable, "-c", code],
            env=built | {"RAYS_NATIVE": native_on},
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert done.stdout.splitlines()[-1].split() == ["0", *loaded.split()], done.stderr[-2000:]


@pytest.fixture
def loaded(built, monkeypatch):
    """This process with the built module loaded (the suite runs numba's JIT otherwise)."""
    monkeypatch.setenv("RAYS_CACHE_DIR", built["RAYS_CACHE_DIR"])
    monkeypatch.setenv("RAYS_NATIVE", "1")
    monkeypatch.setattr(native, "_FUNCTIONS", [])
    assert native.functions()
    yield native.functions()


def _assign_pass() -> passes.CompiledPass:
    """planes' _assign afresh: no dispatcher made, nothing resolved."""
    return passes.CompiledPass(planes._assign.function, planes._assign.argument_types)


def _assign_arguments(diopters: np.ndarray) -> tuple:
    index = np.zeros(diopters.size, np.int32)
    fraction = np.zeros(diopters.size, np.float32)
    return (diopters, np.float32(0.1), np.float32(0.05), 40, np.float32(0.3), index, fraction, 0, diopters.size)


def test_declared_types_run_native_code_and_others_go_to_numba(loaded):
    diopters = np.random.default_rng(1).random(20_001, dtype=np.float32) * 2
    reference = _assign_arguments(diopters.copy())
    planes._assign.dispatcher(*reference)  # numba's
    fresh = _assign_pass()
    native_run = _assign_arguments(diopters.copy())
    fresh(*native_run)
    assert fresh._dispatcher is None, "declared types went to numba"
    assert all(np.array_equal(a, b) for a, b in zip(reference[5:7], native_run[5:7], strict=True))
    strided = np.repeat(diopters, 2)[::2]  # same values, not contiguous: no declared signature holds it
    read_only = diopters.copy()
    read_only.flags.writeable = False
    for odd in (strided, read_only, diopters.astype(np.float64)):
        fresh = _assign_pass()
        run = _assign_arguments(odd)
        fresh(*run)  # (native code given these would read the wrong bytes, or crash)
        assert fresh._dispatcher is not None
        expected = _assign_arguments(diopters.astype(odd.dtype))
        planes._assign.dispatcher(*expected)
        assert all(np.array_equal(a, b) for a, b in zip(expected[5:7], run[5:7], strict=True))


def test_native_passes_release_the_gil(loaded):
    """While a native pass runs on a thread, this one keeps running: the longest pause between its steps is far
    shorter than the pass (with the GIL held it would be the whole pass)."""
    diopters = np.random.default_rng(2).random(40_000_000, dtype=np.float32)
    run = _assign_arguments(diopters)
    fresh = _assign_pass()
    fresh(*_assign_arguments(diopters[:10]))  # resolved before timing
    started = time.perf_counter()
    worker = threading.Thread(target=fresh, args=run)
    worker.start()
    longest, last = 0.0, time.perf_counter()
    while worker.is_alive():
        now = time.perf_counter()
        longest, last = max(longest, now - last), now
    took = time.perf_counter() - started
    assert fresh._dispatcher is None and took > 0.05
    assert longest < took / 3, (longest, took)


def test_a_damaged_module_is_not_loaded_and_numba_serves(built, tmp_path, monkeypatch, caplog):
    source = Path(built["RAYS_CACHE_DIR"]) / "native"
    name = native.module_name()
    manifest = json.loads((source / f"{name}.json").read_text())
    (tmp_path / "native").mkdir()
    shutil.copy(source / f"{name}.json", tmp_path / "native")
    so = (source / manifest["file"]).read_bytes()
    (tmp_path / "native" / manifest["file"]).write_bytes(so[: len(so) // 3])  # a build cut short
    monkeypatch.setenv("RAYS_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("RAYS_NATIVE", "1")
    caplog.set_level("DEBUG", logger="rays_vfx")
    assert native._load(name) == {}
    assert "native passes not loaded" in caplog.text
    (tmp_path / "native" / manifest["file"]).unlink()
    assert native._load(name) == {}
    (tmp_path / "native" / f"{name}.json").write_text(json.dumps({"file": manifest["file"]}))  # no checksum
    assert native._load(name) == {}


def test_the_name_is_new_for_another_cpu_or_other_code(monkeypatch):
    name = native.module_name()
    monkeypatch.setattr(native, "_cpu", lambda: "vendor_id : OtherCPU")
    assert native.module_name() != name
    monkeypatch.undo()
    monkeypatch.setattr(precompile, "code_digest", lambda: "0" * 16)
    assert native.module_name() != name


def test_every_module_declaring_a_pass_is_in_the_digest_of_the_code():
    """A pass outside the digest's sources would keep a stale native module (and numba marker) after a change."""
    passes.import_declaring_modules()
    package = Path(precompile.__file__).resolve().parents[1]
    sources = [package / source for source in precompile.SOURCES]
    for compiled in passes.PASSES:
        file = Path(sys.modules[compiled.function.__module__].__file__).resolve()
        assert any(file == source or source in file.parents for source in sources), compiled.name


def test_a_background_build_starts_once_and_never_after_it_failed(tmp_path, monkeypatch):
    started = []
    monkeypatch.setattr(precompile, "spawn_compiler", lambda *args, **kwargs: started.append(kwargs))
    monkeypatch.setenv("RAYS_CACHE_DIR", str(tmp_path))
    monkeypatch.setenv("RAYS_NATIVE", "1")
    native.build_in_background()
    native.build_in_background()  # one is running
    assert started == [{"detached": True}]
    marker = tmp_path / "native" / f"{native.module_name()}.building"
    old = time.time() - native.BUILD_STALE_S - 1
    os.utime(marker, (old, old))  # it died long ago
    native.build_in_background()
    assert len(started) == 2
    marker.write_text("failed: CompileError: no C compiler\n")
    os.utime(marker, (old, old))
    native.build_in_background()
    assert len(started) == 2
    marker.unlink()
    (tmp_path / "native" / f"{native.module_name()}.json").write_text("{}")
    native.build_in_background()  # built
    monkeypatch.setenv("RAYS_NATIVE", "0")
    (tmp_path / "native" / f"{native.module_name()}.json").unlink()
    native.build_in_background()
    assert len(started) == 2


def test_a_failed_build_leaves_the_marker_saying_why(tmp_path, monkeypatch):
    monkeypatch.setenv("RAYS_CACHE_DIR", str(tmp_path))

    def no_compiler():
        raise RuntimeError("no C compiler")

    monkeypatch.setattr(native, "build", no_compiler)
    native._build_or_mark()
    marker = tmp_path / "native" / f"{native.module_name()}.building"
    assert marker.read_text() == "failed: RuntimeError: no C compiler\n"


def test_a_build_keeps_the_newest_modules_only(tmp_path):
    folder = tmp_path / "native"
    folder.mkdir()
    for age in range(native.MODULES_KEPT + 3):
        for suffix in (".json", ".cpython-311-x86_64-linux-gnu.so", ".building"):
            path = folder / f"rays_passes_{age:016x}{suffix}"
            path.write_text("")
            os.utime(path, (time.time() - 60 * age,) * 2)
    (folder / "unrelated.txt").write_text("")
    for name, age in ((".build-killed", native.BUILD_STALE_S + 1), (".build-running", 1)):
        (folder / name).mkdir()
        os.utime(folder / name, (time.time() - age,) * 2)
    native._prune(folder)
    kept = sorted(p.name for p in folder.iterdir())
    assert kept == sorted(
        [".build-running", "unrelated.txt"]
        + [
            f"rays_passes_{age:016x}{suffix}"
            for age in range(native.MODULES_KEPT)
            for suffix in (".json", ".cpython-311-x86_64-linux-gnu.so", ".building")
        ]
    )
