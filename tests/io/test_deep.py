"""Deep EXR reading: channel detection and overrides as for flat input, scanline and tiled files, clear errors."""

import numpy as np
import OpenEXR
import pytest

from rays_vfx.cli import main
from rays_vfx.errors import InputError
from rays_vfx.io.deep import read_deep, write_deep

SAMPLES = [
    [(0.5, 0.25, 0.125, 0.5, 1.5, 1.5), (0.1, 0.2, 0.3, 1.0, 4.0, 6.0)],
    [],
    [(0.2, 0.2, 0.2, 1.0, 2.0, 2.0)],
    [(0.0, 0.1, 0.0, 0.25, 1.0, 1.0), (0.3, 0.3, 0.0, 0.5, 2.5, 2.5), (0.4, 0.0, 0.4, 1.0, 9.0, 9.0)],
]


def _same(a, b):
    assert (a.height, a.width) == (b.height, b.width)
    for name in ("pixel", "rgba", "z", "zback"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_layered_and_tiled_files_read_like_bare_scanlines(tmp_path):
    bare = read_deep(write_deep(tmp_path / "bare.exr", 2, 2, SAMPLES))
    assert len(bare.z) == 6 and bare.pixel.tolist() == [0, 0, 2, 3, 3, 3]
    np.testing.assert_array_equal(bare.zback[:2], [1.5, 6.0])
    _same(read_deep(write_deep(tmp_path / "layer.exr", 2, 2, SAMPLES, layer="beauty")), bare)
    _same(read_deep(write_deep(tmp_path / "tiled.exr", 2, 2, SAMPLES, tile_px=1)), bare)


def test_layer_and_depth_overrides_pick_among_several(tmp_path):
    cells = {}
    for layer, scale in (("beauty", 1.0), ("spec", 2.0)):
        for c, name in enumerate(("R", "G", "B", "A")):
            cell = np.empty((1, 1), dtype=object)
            cell[0, 0] = np.array([0.25 * scale * (c + 1) if name != "A" else 1.0], np.float32)
            cells[f"{layer}.{name}"] = cell
    for name, value in (("depth.Z", 2.0), ("depth.ZBack", 3.0), ("Z", 5.0)):
        cell = np.empty((1, 1), dtype=object)
        cell[0, 0] = np.array([value], np.float32)
        cells[name] = cell
    path = tmp_path / "two.exr"
    OpenEXR.File({"compression": OpenEXR.ZIPS_COMPRESSION, "type": OpenEXR.deepscanline}, cells).write(str(path))
    auto = read_deep(path)
    assert auto.rgba[0, 0] == 0.25 and auto.z[0] == 5.0  # bare Z is preferred, as for flat input
    chosen = read_deep(path, rgba_layer="spec", depth_channel="depth.Z")
    assert chosen.rgba[0, 0] == 0.5 and chosen.z[0] == 2.0 and chosen.zback[0] == 3.0
    with pytest.raises(InputError, match="two.exr.*layer 'diffuse'"):
        read_deep(path, rgba_layer="diffuse")
    with pytest.raises(InputError, match="two.exr.*'depth.W'"):
        read_deep(path, depth_channel="depth.W")


def test_deep_without_alpha_is_refused_by_name(tmp_path):
    cells = {}
    for name in ("R", "G", "B", "Z"):
        cell = np.empty((1, 1), dtype=object)
        cell[0, 0] = np.array([1.0], np.float32)
        cells[name] = cell
    path = tmp_path / "noalpha.exr"
    OpenEXR.File({"compression": OpenEXR.ZIPS_COMPRESSION, "type": OpenEXR.deepscanline}, cells).write(str(path))
    with pytest.raises(InputError, match="noalpha.exr: deep image lacks an alpha channel"):
        read_deep(path)


def test_info_reports_samples_and_detected_channels(tmp_path, capsys):
    path = write_deep(tmp_path / "layer.exr", 2, 2, SAMPLES, layer="beauty", tile_px=2)
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "6 samples, 1.50 per pixel (max 3), 1 volumetric" in out
    assert (
        "detected: colour beauty.R, beauty.G, beauty.B; alpha beauty.A; depth beauty.Z; back depth beauty.ZBack" in out
    )


def test_render_reads_a_tiled_layered_deep_file_with_overrides(tmp_path):
    bare = write_deep(tmp_path / "bare.exr", 2, 2, SAMPLES)
    layered = write_deep(tmp_path / "layered.exr", 2, 2, SAMPLES, layer="beauty", tile_px=1)
    flags = ["--focal-length-mm", "50", "--fstop", "2", "--focus-distance-m", "2", "--sensor-width-mm", "0.1"]
    assert main(["render", str(bare), "-o", str(tmp_path / "a.exr"), *flags]) == 0
    assert (
        main(
            [
                "render",
                str(layered),
                "-o",
                str(tmp_path / "b.exr"),
                "--rgba-layer",
                "beauty",
                "--depth-channel",
                "beauty.Z",
                *flags,
            ]
        )
        == 0
    )
    from rays_vfx.io.exr import read_parts

    (a,), (b,) = read_parts(tmp_path / "a.exr"), read_parts(tmp_path / "b.exr")
    np.testing.assert_array_equal(a.pixels, b.pixels)
    assert main(["render", str(layered), "-o", str(tmp_path / "c.exr"), "--rgba-part", "x", *flags]) == 2


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        ((0.1, 0.1, 0.1, 1.0, float("nan"), 3.0), "1 deep sample.s. have NaN"),
        ((0.1, 0.1, 0.1, 1.0, 0.0, 3.0), "1 deep sample.s. have NaN"),
        ((0.1, 0.1, 0.1, 1.0, float("inf"), 3.0), "1 deep sample.s. have NaN"),
        ((float("inf"), 0.1, 0.1, 1.0, 2.0, 3.0), "1 deep sample.s. have NaN"),
        ((0.1, float("nan"), 0.1, 1.0, 2.0, 3.0), "1 deep sample.s. have NaN"),
        ((0.1, 0.1, 0.1, float("nan"), 2.0, 3.0), "1 deep sample.s. have NaN"),
        ((0.1, 0.1, -3e8, 1.0, 2.0, 3.0), "1 pixel.s. have colour beyond"),
        ((0.1, 0.1, 0.1, 1.01, 2.0, 3.0), "alpha outside"),
        ((0.1, 0.1, 0.1, -0.01, 2.0, 3.0), "alpha outside"),
    ],
)
def test_every_bad_sample_is_refused_with_the_file_named(tmp_path, bad, message):
    samples = [list(pixel) for pixel in SAMPLES]
    samples[3] = [samples[3][0], bad, samples[3][2]]  # among good samples, not first or last
    path = write_deep(tmp_path / "bad.exr", 2, 2, samples)
    with pytest.raises(InputError, match=f"bad.exr: {message}"):
        read_deep(path)


def test_samples_are_kept_clamped_and_dropped_as_their_values_say(tmp_path):
    """Alpha within the tolerance of [0, 1] is clamped; a ZBack in front of Z, NaN or infinite makes a point
    sample (or one cut at the far limit); a sample at the far limit is dropped, its pixel's others kept."""
    samples = [
        [(0.5, 0.5, 0.5, 1.0005, 2.0, 1.0), (0.1, 0.1, 0.1, -0.0005, 3.0, float("nan"))],
        [(0.2, 0.2, 0.2, 1.0, 2e9, 2e9), (0.3, 0.3, 0.3, 0.5, 4.0, float("inf"))],
        [],
        [(0.4, 0.4, 0.4, 1.0, 5.0, 6.0)],
    ]
    deep = read_deep(write_deep(tmp_path / "edge.exr", 2, 2, samples), depth_unit_m=0.5)
    assert deep.pixel.tolist() == [0, 0, 1, 3]
    np.testing.assert_array_equal(deep.rgba[:, 3], np.float32([1.0, 0.0, 0.5, 1.0]))
    np.testing.assert_array_equal(deep.z, np.float32([1.0, 1.5, 2.0, 2.5]))
    np.testing.assert_array_equal(deep.zback, np.float32([1.0, 1.5, 0.5e9, 3.0]))
    assert deep.rgba.flags.c_contiguous and deep.rgba.dtype == np.float32
