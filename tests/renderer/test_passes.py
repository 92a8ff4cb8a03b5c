"""The compiled per-pixel passes against the plain numpy expressions they stand for."""

import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from rays_vfx.compute import jit, threads
from rays_vfx.compute import passes as compiled
from rays_vfx.renderer import convolve, fill, layers, resample
from rays_vfx.renderer import planes as plane_passes

RNG = np.random.default_rng(7)


def rgba_frame(height: int, width: int) -> np.ndarray:
    return RNG.random((height, width, 4), dtype=np.float32)


def test_assign_positions_matches_the_numpy_formula_with_snapping_and_clamping():
    planes = np.array([0.1, 0.35, 0.6, 0.85])
    step = planes[1] - planes[0]
    diopters = np.concatenate(
        [RNG.uniform(-0.5, 1.5, 1000), planes + 1e-5, planes - 4e-4 * step, [0.0, np.inf]]
    ).astype(np.float32)
    index, fraction = plane_passes.assign_positions(diopters, planes[0], step, len(planes), 1e-3)
    position = (diopters - np.float32(planes[0])) / np.float32(step)
    nearest = np.rint(position)
    with np.errstate(invalid="ignore"):  # inf − inf
        position = np.where(np.abs(position - nearest) < 1e-3, nearest, position).clip(0, len(planes) - 1)
    expected_index = np.minimum(position.astype(np.int32), len(planes) - 2)
    assert np.array_equal(index, expected_index)
    assert np.array_equal(fraction, (position - expected_index).astype(np.float32))
    assert np.all(fraction[1000:1004] == [0, 0, 0, 1])  # snapped onto the planes (the last one from below)


def test_interval_boxes_match_find_objects():
    index = np.full((37, 53), 5, np.int32)
    index[3:9, 4:50] = 0
    index[20, 7] = 2
    index[30:, :10] = 1
    index[0, 52] = 2
    boxes = layers.interval_boxes(index, 4)
    assert boxes == ndimage.find_objects(index + 1, max_label=4)
    assert boxes[3] is None


@pytest.mark.parametrize("fill", [True, False])
def test_extract_interval_matches_masking(fill):
    rgba = rgba_frame(40, 50)
    index = RNG.integers(0, 4, (40, 50)).astype(np.int32)
    fraction = RNG.random((40, 50), dtype=np.float32)
    region = (slice(5, 33), slice(12, 50))
    layer, near_share, known = layers.extract_interval(rgba, index, fraction, 2, region, fill)
    inside = (index == 2)[region]
    expected = np.where(inside[..., None], rgba[region], 0)
    assert np.array_equal(layer, expected)
    assert np.array_equal(near_share, fraction[region] * expected[..., 3])
    if fill:
        assert np.array_equal(known, 1 - rgba[region][..., 3] * (index[region] > 2))
    else:
        assert known is None
    _, _, nothing_hidden = layers.extract_interval(rgba, index, fraction, 3, region, True)
    assert nothing_hidden is None  # no nearer interval: nothing to fill


def test_split_layer_parts_sum_to_the_layer():
    layer = rgba_frame(17, 23)
    layer[0, 0] = 0  # empty pixel: no division by zero
    near_share = layer[..., 3] * RNG.random((17, 23), dtype=np.float32)
    far, near = layers.split_layer(layer, near_share)
    t = near_share / np.maximum(layer[..., 3], compiled.EPS)
    assert np.array_equal(far, layer * (1 - t)[..., None])
    assert np.array_equal(near, layer - far)
    assert np.all(np.isfinite(far)) and np.all(far[0, 0] == 0)


def test_split_layer_margins_repeat_the_edge():
    layer = rgba_frame(9, 13)
    near_share = layer[..., 3] * 0.3
    far, near = layers.split_layer(layer, near_share)
    grown_far, grown_near = layers.split_layer(layer, near_share, (2, 0, 3, 1))
    assert np.array_equal(grown_far, np.pad(far, ((2, 0), (3, 1), (0, 0)), mode="edge"))
    assert np.array_equal(grown_near, np.pad(near, ((2, 0), (3, 1), (0, 0)), mode="edge"))


def test_over_in_place_on_a_window_of_the_frame():
    front = rgba_frame(10, 12)
    frame = rgba_frame(30, 30)
    expected = frame.copy()
    expected[5:15, 8:20] = frame[5:15, 8:20] * (1 - front[..., 3:]) + front
    layers.over_in_place(front, frame, (slice(5, 15), slice(8, 20)))
    np.testing.assert_allclose(frame, expected, rtol=1e-6, atol=1e-7)
    assert np.array_equal(frame[:5], expected[:5])


def test_normalise_coverage_divides_by_alpha_and_sets_it_to_one():
    image = rgba_frame(9, 11)
    image[0, 0] = (0.1, 0.2, 0.3, 0.0)
    expected = image[..., :3] / np.maximum(image[..., 3:], compiled.EPS)
    layers.normalise_coverage(image)
    np.testing.assert_allclose(image[..., :3], expected, rtol=1e-6)
    assert np.all(image[..., 3] == 1)


@pytest.mark.parametrize("shape", [(16, 20), (15, 21), (1, 7)])
def test_pull_level_is_a_renormalised_block_mean(shape):
    values = RNG.random((*shape, 3), dtype=np.float32)
    known = RNG.random(shape, dtype=np.float32) * (RNG.random(shape) > 0.3)
    (coarse,), coarse_known = fill.pull_level([values], known)
    padded = np.zeros((-(-shape[0] // 2) * 2, -(-shape[1] // 2) * 2, 4), np.float32)
    padded[: shape[0], : shape[1], :3] = values
    padded[: shape[0], : shape[1], 3] = known
    mean = padded.reshape(padded.shape[0] // 2, 2, padded.shape[1] // 2, 2, 4).mean(axis=(1, 3))
    gain = 4 / np.maximum(4 * mean[..., 3], 1)
    np.testing.assert_allclose(coarse, mean[..., :3] * gain[..., None], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(coarse_known, mean[..., 3] * gain, rtol=1e-6)
    assert coarse_known.max() <= 1 + 1e-6


@pytest.mark.parametrize("shape", [(12, 14), (13, 15), (1, 7)])
def test_push_level_blends_the_enlarged_coarser_level_by_the_unknown_share(shape):
    coarse = RNG.random((-(-shape[0] // 2), -(-shape[1] // 2), 4), dtype=np.float32)
    values = RNG.random((*shape, 4), dtype=np.float32)
    known = RNG.random(shape, dtype=np.float32)
    known[::2, ::3] = 1  # known pixels (whole rows of them too) are left as they are
    known[-1] = 1
    expected = resample.enlarge(coarse, 2, (*shape, 4)) * (1 - known[..., None]) + values  # OpenCV's bilinear warp
    given = values.copy()
    (out,) = fill.push_level([coarse], [values], known)
    assert out is values  # in place
    np.testing.assert_allclose(out, expected, rtol=1e-6, atol=1e-7)
    assert np.array_equal(out[known == 1], given[known == 1])


@pytest.mark.parametrize("edges", [(True, True, True, True), (False, False, False, False), (True, False, False, True)])
def test_pad_planar_matches_numpy_padding(edges):
    layer = rgba_frame(13, 19)
    radius, shape = 3, (21, 28)
    out = convolve.pad_planar(layer, radius, edges, shape)
    top, bottom, left, right = (radius if side else 0 for side in edges)
    grown = np.pad(layer, ((top, bottom), (left, right), (0, 0)), mode="edge")
    expected = np.zeros((4, *shape), np.float32)
    y0, x0 = radius - top, radius - left
    expected[:, y0 : y0 + grown.shape[0], x0 : x0 + grown.shape[1]] = grown.transpose(2, 0, 1)
    assert np.array_equal(out, expected)


@pytest.mark.parametrize("kernel_channels", [1, 4])
def test_multiply_add_accumulates_spectra(kernel_channels):
    shape = (4, 6, 9)
    total = (RNG.random(shape) + 1j * RNG.random(shape)).astype(np.complex64)
    spectrum = (RNG.random(shape) + 1j * RNG.random(shape)).astype(np.complex64)
    kernel = (RNG.random((kernel_channels, 6, 9)) + 1j * RNG.random((kernel_channels, 6, 9))).astype(np.complex64)
    kernel = kernel[0] if kernel_channels == 1 else kernel
    expected = total + spectrum * kernel
    convolve.multiply_add(total, spectrum, kernel)
    np.testing.assert_allclose(total, expected, rtol=1e-6)


def test_compiles_without_a_writable_cache(monkeypatch, tmp_path):
    blocked = tmp_path / "file"
    blocked.write_text("")
    monkeypatch.setenv("RAYS_CACHE_DIR", str(blocked))  # a file where the folder should be: nowhere to cache

    def add_one(x):
        return x + 1

    function = jit.dispatcher(add_one)
    assert function(np.float32(1)) == 2 and function._cache.__class__.__name__ == "NullCache"


def test_compiled_passes_are_cached_in_the_users_cache_folder_not_the_package(monkeypatch, tmp_path):
    monkeypatch.setenv("RAYS_CACHE_DIR", str(tmp_path))

    def add_two(x):
        return x + 2

    function = jit.dispatcher(add_two)
    assert function(np.float32(1)) == 3
    assert list((tmp_path / "numba").rglob("*.nbi"))
    assert jit.cache_folder() == tmp_path / "numba"
    monkeypatch.delenv("RAYS_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert jit.cache_folder() == tmp_path / "xdg" / "rays_vfx" / "numba"


COMPILE_AHEAD_CHECK = """
from pathlib import Path

import numpy as np
from rays_vfx.compute import jit
from rays_vfx.compute import passes as compiled
from rays_vfx.io.deep import DeepFrame
from rays_vfx.optics.lens import ThinLens
from rays_vfx.pipeline.executors import FRAME_CALL_ORDER
from rays_vfx.renderer.composite import defocus
from rays_vfx.renderer.deep import defocus_deep
from rays_vfx.renderer.holdout import holdout_from_samples
from rays_vfx.io.synthetic import card_scene
from tests.renderer.test_composite import bank_for

from rays_vfx.compute import precompile

assert set(FRAME_CALL_ORDER) <= {p.name for p in compiled.PASSES}, "a name in FRAME_CALL_ORDER is not a pass"
assert not precompile.frame_passes_marker().exists()
with compiled.compiling_ahead(FRAME_CALL_ORDER) as process:
    assert process is not None and process.wait(timeout=600) == 0
assert [p.is_cached() for p in compiled.PASSES] == [p.name in FRAME_CALL_ORDER for p in compiled.PASSES]
with compiled.compiling_ahead(FRAME_CALL_ORDER) as process:
    assert process is None  # nothing left that every frame calls
assert precompile.frame_passes_marker().exists() and precompile.start_early() is None  # so none starts early
compiled.compile_passes([p.name for p in compiled.PASSES if not p.is_cached()])  # the rest, as declared
compiled_here = {p.name: dict(p.dispatcher.stats.cache_misses) for p in compiled.PASSES}
rgba, depth = card_scene(320, 180, highlights=40)
rgba[..., :3] *= 8.0  # HDR highlights: traced at large blur
for focus_m in (1.2, 3.0, 12.0):  # near, middle and far focus: every pass a flat frame has
    bank = bank_for(depth, ThinLens(85.0, 1.4, focus_m, 36.0, 6, 0.0), step_px=1.5, width=320)
    defocus(rgba, depth, bank)
    pixel = np.arange(depth.size, dtype=np.int64)
    deep = DeepFrame(Path("cards.exr"), 180, 320, pixel, rgba.reshape(-1, 4).copy(), depth.reshape(-1).copy(),
                     depth.reshape(-1).copy())
    held = holdout_from_samples(pixel[:5000], np.full(5000, 0.5, np.float32), np.full(5000, 2.0, np.float32),
                                np.full(5000, 2.0, np.float32), 180, 320)
    defocus_deep(deep, bank, holdout=held)
missed = {p.name: [s for s, n in p.dispatcher.stats.cache_misses.items() if n > compiled_here[p.name].get(s, 0)]
          for p in compiled.PASSES}
missed = {name: signatures for name, signatures in missed.items() if signatures}
assert not missed, f"compiled at first call, not ahead (argument types not declared?): {missed}"
print("ok", sum(1 for p in compiled.PASSES if p.dispatcher.stats.cache_hits))
"""


def test_compiling_ahead_fills_a_fresh_cache_with_what_frames_then_call(tmp_path):
    """On a fresh cache the second process compiles the passes every frame calls, and the rest compile as
    declared, with the argument types a frame's first calls then look up (a flat frame at three focus
    distances, a deep one with a holdout): no pass compiles again."""
    env = dict(os.environ, RAYS_CACHE_DIR=str(tmp_path))
    done = subprocess.run(
        [sys.executable, "-c", COMPILE_AHEAD_CHECK],
        cwd=Path(__file__).parents[2],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert int(done.stdout.split()[-1]) >= 20  # passes loaded from the cache


def test_a_compiling_process_started_early_is_the_one_compiling_ahead_adopts_and_stops(monkeypatch, tmp_path):
    """The command line starts compiling at its first moment on a cache without the marker; the sequence's
    compiling_ahead then runs that process (no second one) and stops it when the sequence ends."""
    from rays_vfx.compute import precompile
    from rays_vfx.renderer.composite import FRAME_CALL_ORDER

    monkeypatch.setenv("RAYS_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(compiled, "_CACHED", set())
    early = precompile.start_early()
    assert early is not None and precompile.start_early() is None  # one at a time
    with compiled.compiling_ahead(FRAME_CALL_ORDER) as process:
        assert process is early
    assert early.poll() is not None and precompile.take_early() is None
    precompile.stop_early()  # nothing left to stop
    monkeypatch.setenv("RAYS_COMPILE_AHEAD", "0")
    assert precompile.start_early() is None


def test_side_by_side_keeps_order_bounds_what_is_pending_and_raises_a_works_error_in_turn():
    import time

    taken = []

    def work(n):
        def run():
            time.sleep(0.01 * (n % 3))  # finishing out of order
            if n == 6:
                raise ValueError("work 6")
            return n * n, threads.threads() == 1, threading.current_thread().name

        return run

    def items(numbers, weight):
        for n in numbers:
            taken.append(n)
            yield n, work(n), weight

    results = []
    with pytest.raises(ValueError, match="work 6"):
        for tag, (square, serial, thread) in threads.side_by_side(items(range(10), 1), 3, 100):
            assert len(taken) == min(tag + 1 + 3, 10)  # 3 pending beyond the one due
            assert threads.threads() == 1  # the caller's passes (and FFTs) run serially meanwhile
            results.append((tag, square, serial, thread.startswith("rays-side")))
    assert results == [(n, n * n, True, True) for n in range(6)]  # in order, each on a side thread, serially
    assert threads.threads() == threads._cores()  # restored once the caller is done with it
    taken.clear()
    seen = [(tag, len(taken)) for tag, _ in threads.side_by_side(items((1, 2, 4), 60), 12, 100)]
    assert seen == [(1, 2), (2, 3), (4, 3)]  # 60 + 60 > 100: each is due once the next is taken
