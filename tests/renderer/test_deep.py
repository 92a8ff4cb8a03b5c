"""Deep input: exact occlusion from the samples the flat image hides."""

import numpy as np
import pytest

from rays_vfx.cli import main
from rays_vfx.errors import InputError
from rays_vfx.io.deep import read_deep, write_deep
from rays_vfx.io.exr import read_parts
from rays_vfx.io.synthetic import card_scene
from rays_vfx.optics.lens import ThinLens
from rays_vfx.renderer.composite import RenderSettings, defocus
from rays_vfx.renderer.deep import defocus_deep
from tests.renderer.test_composite import bank_for, scatter_reference

LENS = ThinLens(50.0, 1.4, 3.0, 36.0)


def deep_from_flat(path, rgba, depth):
    h, w = depth.shape
    write_deep(path, h, w, [[(*rgba[y, x], depth[y, x], depth[y, x])] for y in range(h) for x in range(w)])
    return read_deep(path)


def test_one_sample_per_pixel_renders_like_the_flat_image(tmp_path):
    rgba, depth = card_scene(160, 90)
    deep = deep_from_flat(tmp_path / "d.exr", rgba, depth)
    bank = bank_for(depth)
    # (the flat renderer also splits anti-aliased edge pixels in two; a deep file's samples are what they are)
    flat = defocus(rgba, depth, bank, RenderSettings(crop=False, split_edges=False))
    assert np.abs(defocus_deep(deep, bank) - flat).max() < 1e-4


def test_samples_in_any_order_render_as_samples_read_in_order():
    """A frame's samples as read come pixel by pixel (and the ordering skips its sort by pixel then); built in
    any order, with each pixel's samples back to front, the same samples give the same frame to the bit."""
    from rays_vfx.io.deep import DeepFrame

    rgba, depth = card_scene(96, 54, highlights=6)
    rgba[..., :3] *= 4.0
    h, w = depth.shape
    pixel = np.repeat(np.arange(h * w), 2)
    behind = np.concatenate([[0.2, 0.3, 0.4, 1.0]] * (h * w)).reshape(-1, 4).astype(np.float32)
    samples = np.stack([rgba.reshape(-1, 4), behind], 1).reshape(-1, 4) * np.float32(0.5)
    z = np.stack([depth.reshape(-1), np.full(h * w, 9.0, np.float32)], 1).reshape(-1).astype(np.float32)
    z = np.where(np.isfinite(z), z, np.float32(20.0))
    in_order = DeepFrame(None, h, w, pixel, samples, z, z)
    shuffle = np.random.default_rng(3).permutation(pixel.size)
    shuffled = DeepFrame(None, h, w, pixel[shuffle], samples[shuffle], z[shuffle], z[shuffle])
    bank = bank_for(depth)
    assert np.array_equal(defocus_deep(shuffled, bank), defocus_deep(in_order, bank))


def test_hidden_background_revealed_by_blur_matches_a_full_scene_scatter(tmp_path):
    height, width = 48, 64
    lens = ThinLens(50.0, 2.0, 2.0, 36.0 * width / 160 * 0.5)
    y, x = np.mgrid[0:height, 0:width] / 8.0
    ones = np.ones((height, width, 1))
    wall = np.concatenate(
        [
            0.5 + 0.4 * np.sin(x + 0.3 * y)[..., None],
            0.5 + 0.4 * np.cos(0.7 * y)[..., None],
            (0.4 + 0.3 * np.sin(x * y / 6))[..., None],
            ones,
        ],
        -1,
    )
    card = np.concatenate([0.9 * ones, 0.2 * ones, 0.1 * ones, ones], -1)
    full = np.ones((height, width), bool)
    near = np.zeros_like(full)
    near[14:36, 20:44] = True
    wall_depth, card_depth = np.full((height, width), 6.0), np.full((height, width), 1.1)
    surfaces = [(wall, wall_depth, full), (card, card_depth, near)]
    expected = scatter_reference(surfaces, lens, width)
    samples = []
    for yy in range(height):
        for xx in range(width):
            pixel = [(*wall[yy, xx], 6.0, 6.0)]  # the wall is recorded behind the card too
            if near[yy, xx]:
                pixel.insert(0, (*card[yy, xx], 1.1, 1.1))
            samples.append(pixel)
    write_deep(tmp_path / "hidden.exr", height, width, samples)
    deep = read_deep(tmp_path / "hidden.exr")
    flat_rgba, flat_depth = np.where(near[..., None], card, wall), np.where(near, card_depth, wall_depth)
    bank = bank_for(flat_depth.astype(np.float32), lens, width=width)
    deep_error = defocus_deep(deep, bank)[..., :3] - expected
    flat_error = defocus(flat_rgba.astype(np.float32), flat_depth.astype(np.float32), bank)[..., :3] - expected
    deep_rms, flat_rms = np.sqrt((deep_error**2).mean()), np.sqrt((flat_error**2).mean())
    # the recorded background beats the invented one (measured 1.2e-3 against 2.1e-3)
    assert deep_rms < 2e-3 and deep_rms < 0.6 * flat_rms


def test_volumetric_samples_keep_the_in_focus_composite(tmp_path):
    # one volumetric sample (alpha 0.6 from 2 m to 4 m) over an opaque wall, through a pinhole-like lens
    samples = [[(0.3, 0.2, 0.1, 0.6, 2.0, 4.0), (0.1, 0.1, 0.4, 1.0, 8.0, 8.0)] for _ in range(8 * 8)]
    write_deep(tmp_path / "v.exr", 8, 8, samples)
    deep = read_deep(tmp_path / "v.exr")
    pinhole = ThinLens(50.0, 10_000.0, 3.0, 36.0)  # blur far below a pixel: identity kernels
    bank = bank_for(np.array([[2.0, 8.0]], np.float32), pinhole, step_px=1e-6, width=8)
    assert len(bank.diopters) > 3  # the volume spans several intervals and is sliced
    out = defocus_deep(deep, bank)
    expected = np.array([0.3, 0.2, 0.1]) + 0.4 * np.array([0.1, 0.1, 0.4])
    assert np.allclose(out[..., :3], expected, atol=1e-5) and np.allclose(out[..., 3], 1.0)


def test_deep_files_through_the_command_line_and_bad_deep_files(tmp_path, capsys):
    rgba, depth = card_scene(64, 36)
    deep_from_flat(tmp_path / "d.exr", rgba, depth)
    out = tmp_path / "out.exr"
    flags = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "3"]
    assert main(["info", str(tmp_path / "d.exr")]) == 0
    assert "2304 samples, 1.00 per pixel" in capsys.readouterr().out
    assert main(["render", str(tmp_path / "d.exr"), "-o", str(out), *flags]) == 0
    (part,) = read_parts(out)
    assert part.channel_names == ("R", "G", "B", "A", "Z") and part.spec.getattribute("rays:deepSamples") == 2304
    data = (tmp_path / "d.exr").read_bytes()
    (tmp_path / "cut.exr").write_bytes(data[: len(data) // 2])
    assert main(["render", str(tmp_path / "cut.exr"), "-o", str(tmp_path / "x.exr"), *flags]) == 2
    assert "cut.exr" in capsys.readouterr().err and not (tmp_path / "x.exr").exists()
    write_deep(tmp_path / "nan.exr", 1, 2, [[(0, 0, 0, 1, float("nan"), 1)], [(0, 0, 0, 1, 2, 2)]])
    with pytest.raises(InputError, match="1 deep sample"):
        read_deep(tmp_path / "nan.exr")


def test_a_nan_zback_beside_volumetric_samples_renders_as_a_point_sample(tmp_path):
    """A NaN ZBack once became a NaN depth when the frame held volumetric samples to slice (its interval out of
    range: the render crashed); it is a point sample at its Z."""
    samples = [[(0.5, 0.5, 0.5, 1.0, 3.0, 3.0)] for _ in range(32 * 32)]
    samples[5] = [(0.9, 0.1, 0.1, 1.0, 2.0, float("nan"))]
    samples[100] = [(0.2, 0.2, 0.2, 0.5, 1.5, 2.5), (0.5, 0.5, 0.5, 1.0, 3.0, 3.0)]
    write_deep(tmp_path / "nan_back.exr", 32, 32, samples)
    out = tmp_path / "out.exr"
    flags = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "2"]
    assert main(["render", str(tmp_path / "nan_back.exr"), "-o", str(out), *flags]) == 0
    (part,) = read_parts(out)
    assert np.isfinite(part.pixels).all()
    assert part.pixels[0, 5, 0] > 0.8  # the red sample at the focus distance stays sharp


def test_sample_cap(tmp_path, monkeypatch):
    write_deep(tmp_path / "many.exr", 2, 2, [[(0, 0, 0, 0.5, 1 + k, 1 + k) for k in range(5)]] * 4)
    monkeypatch.setenv("RAYS_MAX_DEEP_SAMPLES", "10")
    with pytest.raises(InputError, match="20 deep samples, more than the 10"):
        read_deep(tmp_path / "many.exr")


def test_a_tilted_floor_across_interval_boundaries_hides_what_it_hides(monkeypatch):
    """A textured floor receding from 1.5 to 8 m (it crosses every interval boundary) with a bright surface
    recorded 5 cm behind it in every pixel (its underside, say) and a wall behind both: the bright surface must
    not shine through the floor's blurred edges where the floor crosses into the next interval (the bright seams
    of a naive layered deep render). The reference is the flat render of the visible surface, which has no
    samples behind the floor to leak; with the rule switched off the seams come back."""
    from pathlib import Path

    import rays_vfx.renderer.deep as deep_render
    from rays_vfx.io.deep import DeepFrame

    height, width = 128, 128
    rows = np.arange(height, dtype=np.float32)[:, None]
    depth = np.broadcast_to(1.5 + 6.5 * rows / (height - 1), (height, width)).astype(np.float32)
    rgba = np.ones((height, width, 4), np.float32)
    checks = ((np.arange(width)[None, :] // 8 + np.arange(height)[:, None] // 8) % 2).astype(np.float32)
    rgba[..., :3] = (0.1 + 0.3 * checks)[..., None]
    n = height * width
    pixel = np.tile(np.arange(n), 3)
    behind = np.tile(np.array([1.0, 1.0, 1.0, 1.0], np.float32), (n, 1))
    samples = np.concatenate([rgba.reshape(n, 4), behind, behind * 0.5 + 0.5])
    z = np.concatenate([depth.ravel(), depth.ravel() + 0.05, np.full(n, 12.0, np.float32)])
    deep = DeepFrame(Path("floor.exr"), height, width, pixel, samples, z, z)
    bank = bank_for(np.concatenate([depth.ravel(), [12.0]]).reshape(1, -1), ThinLens(85.0, 1.2, 3.0, 36.0), width=width)
    assert len(bank.diopters) >= 10  # blur radius 3.6 px at 1.5 m, 2.7 px at 12 m
    flat = defocus(rgba, depth, bank)
    inner = (slice(8, -8), slice(8, -8))
    error = np.abs(defocus_deep(deep, bank)[inner] - flat[inner]).max()
    monkeypatch.setattr(deep_render, "CONTINUING_INTERVALS", 0)
    seams = np.abs(defocus_deep(deep, bank)[inner] - flat[inner]).max()
    assert error < 0.006 and seams > 0.05, (error, seams)  # measured 0.0055 against 0.18


def test_nothing_recorded_behind_a_blurred_bar_is_nothing_there(monkeypatch):
    """An in-focus subject (a bright square) over a dark wall, a blurred bar at 0.9 m crossing its edge, every
    surface recorded (per-object passes packed into one deep image). Outside the subject's silhouette nothing
    of it is there, behind the bar or not, and the subject is in focus: the render there must match the same
    image without the subject. Filling those pixels as unknown (what a flat image needs) extends the subject
    past its silhouette behind the bar, and it shows through the bar's blurred edge as a halo."""
    from pathlib import Path

    import rays_vfx.renderer.deep as deep_render
    from rays_vfx.io.deep import DeepFrame

    height, width = 96, 128
    lens = ThinLens(85.0, 1.8, 2.5, 36.0 * width / 480)
    subject = np.zeros((height, width), bool)
    subject[24:72, 40:88] = True
    bar = np.zeros((height, width), bool)
    bar[:, 80:92] = True
    surfaces = [(bar, 0.9, (0.3, 0.25, 0.2)), (subject, 2.5, (2.0, 1.6, 1.2)), (np.ones_like(bar), 6.0, (0.05,) * 3)]

    def frame(with_subject: bool) -> DeepFrame:
        pixel, rgba, z = [], [], []
        for mask, depth, colour in surfaces if with_subject else surfaces[::2]:
            where = np.flatnonzero(mask)
            pixel.append(where)
            rgba.append(np.tile(np.array([*colour, 1.0], np.float32), (where.size, 1)))
            z.append(np.full(where.size, depth, np.float32))
        pixel, rgba, z = np.concatenate(pixel), np.concatenate(rgba), np.concatenate(z)
        order = np.argsort(pixel, kind="stable")
        return DeepFrame(Path("bar.exr"), height, width, pixel[order], rgba[order], z[order], z[order])

    bank = bank_for(np.array([[0.9, 6.0]], np.float32), lens, width=width)
    assert bank.max_radius_px > 15
    outside = ~subject
    outside[22:74, 38:90] = False  # 2 px clear of the silhouette
    outside[:, :70] = False  # near the bar
    reference = defocus_deep(frame(False), bank)[outside]
    error = np.abs(defocus_deep(frame(True), bank)[outside] - reference).max()
    monkeypatch.setattr(deep_render, "CONTINUING_EMPTY_PX", 1e3)
    halo = np.abs(defocus_deep(frame(True), bank)[outside] - reference).max()
    assert error < 0.01 and halo > 0.1, (error, halo)  # measured 0 against 0.46
