"""Files other tools made: OpenEXR's sample images (tests/data/openexr-images, BSD-3-Clause, COPYING beside
them): Weta's deep pass with its data window inside the display window, the Beachball stereo frames in one part
and in ten; and the conventions of other tools (inverse depth)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from rays_vfx.cli import main
from rays_vfx.io.deep import read_deep, write_deep
from tests.conftest import rgbaz

SAMPLES = Path(__file__).parent.parent / "data" / "openexr-images"
TRUNKS = SAMPLES / "LowResLeftView_Trunks.exr"
LENS = ["--focal-length-mm", "35", "--sensor-width-mm", "36", "--focus-distance-m", "5"]


def _windows(path: Path) -> tuple[tuple[int, int, int, int], tuple[int, int, int, int]]:
    spec = oiio.ImageInput.open(str(path)).spec()
    return (spec.x, spec.y, spec.width, spec.height), (spec.full_x, spec.full_y, spec.full_width, spec.full_height)


def _in_display(path: Path) -> np.ndarray:
    """An image's pixels placed in its display window (what lies outside its data window: zero)."""
    buffer = oiio.ImageBuf(str(path))
    spec = buffer.spec()
    out = np.zeros((spec.full_height, spec.full_width, spec.nchannels), np.float32)
    out[
        spec.y - spec.full_y : spec.y - spec.full_y + spec.height,
        spec.x - spec.full_x : spec.x - spec.full_x + spec.width,
    ] = buffer.get_pixels(oiio.FLOAT)
    return out


def test_the_weta_deep_pass_keeps_its_display_window_and_the_blur_grows_its_data_window(tmp_path):
    out = tmp_path / "trunks.exr"
    assert main(["render", str(TRUNKS), "-o", str(out), *LENS, "--fstop", "1.4"]) == 0
    (x, y, width, height), display = _windows(out)
    assert display == (0, 0, 1024, 576)  # the input's
    assert (x, width) == (0, 1024) and y < 141 and y + height == 576  # grown upwards into the picture, no further


def test_a_deep_frame_at_a_pinhole_equals_openimageios_flatten(tmp_path):
    out = tmp_path / "pinhole.exr"
    assert main(["render", str(TRUNKS), "-o", str(out), *LENS, "--fstop", "1e6"]) == 0
    flattened = oiio.ImageBufAlgo.flatten(oiio.ImageBuf(str(TRUNKS)))
    spec = flattened.spec()
    expected = np.zeros((576, 1024, 4), np.float32)
    expected[spec.y : spec.y + spec.height] = flattened.get_pixels(oiio.FLOAT)[..., :4]
    rendered = _in_display(out)[..., :4]
    np.testing.assert_array_equal(rendered, expected.astype(np.float16).astype(np.float32))  # written as half


def _point_samples(width: int, height: int, at: tuple[int, int]) -> list[list[tuple[float, ...]]]:
    samples: list[list[tuple[float, ...]]] = [[] for _ in range(width * height)]
    samples[at[1] * width + at[0]] = [(40.0, 30.0, 20.0, 1.0, 1.5, 1.5)]
    samples[(at[1] + 3) * width + at[0] - 4] = [(0.2, 0.4, 0.6, 1.0, 9.0, 9.0)]
    return samples


def test_a_deep_frame_with_an_offset_data_window_blurs_a_point_as_the_whole_frame_does(tmp_path):
    display = (160, 90)
    write_deep(tmp_path / "whole.exr", 90, 160, _point_samples(160, 90, (70, 40)))
    offset = write_deep(
        tmp_path / "offset.exr",
        30,
        50,
        _point_samples(50, 30, (10, 12)),
        data_origin_px=(60, 28),
        display_size_px=display,
    )
    assert read_deep(offset).film_window.width_px == 160
    lens = ["--focal-length-mm", "85", "--sensor-width-mm", "36", "--focus-distance-m", "5", "--fstop", "1"]
    for name in ("whole", "offset"):
        assert main(["render", str(tmp_path / f"{name}.exr"), "-o", str(tmp_path / f"{name}_out.exr"), *lens]) == 0
    a, b = _in_display(tmp_path / "whole_out.exr")[..., :4], _in_display(tmp_path / "offset_out.exr")[..., :4]
    (x, y, width, height), _ = _windows(tmp_path / "offset_out.exr")
    assert x < 60 and y < 28 and x + width > 110 and y + height > 58  # room for the blur around the data window
    assert np.count_nonzero(a[..., 3] > 0) > 40  # the point is blurred into a disc
    np.testing.assert_array_equal(a, b)


def test_inverse_depth_renders_as_the_planar_depth_it_encodes(write_exr, tmp_path, capsys):
    from rays_vfx.io.synthetic import card_scene

    rgba, depth = card_scene(96, 54)
    depth[:, :10] = np.inf
    rgba[:3, :3] = 0.0  # empty pixels: a zero depth there is "nothing", in every convention
    inverse = np.where(np.isinf(depth), 0.0, 1.0 / depth).astype(np.float32)
    with np.errstate(divide="ignore"):
        planar = np.where(inverse == 0, np.inf, np.float32(1) / inverse).astype(np.float32)  # the same float32 values
    planar[:3, :3] = inverse[:3, :3] = 0.0
    for name, z in (("planar", planar), ("inverse", inverse)):
        write_exr(f"{name}.exr", rgbaz(rgba, z))
    lens = [*LENS, "--fstop", "2"]
    assert main(["render", str(tmp_path / "planar.exr"), "-o", str(tmp_path / "a.exr"), *lens]) == 0
    assert (
        main(["render", str(tmp_path / "inverse.exr"), "-o", str(tmp_path / "b.exr"), *lens, "--depth-kind", "inverse"])
        == 0
    )
    a, b = (oiio.ImageBuf(str(tmp_path / n)).get_pixels(oiio.FLOAT)[..., :4] for n in ("a.exr", "b.exr"))
    np.testing.assert_array_equal(a, b)
    capsys.readouterr()
    assert main(["info", str(tmp_path / "inverse.exr"), "--depth-kind", "inverse"]) == 0
    assert "inverse" in capsys.readouterr().out


@pytest.mark.parametrize("kind", ["inverse", "planar"])
def test_negative_or_nan_inverse_depth_where_something_is_seen_is_refused(write_exr, tmp_path, capsys, kind):
    from rays_vfx.io.synthetic import card_scene

    rgba, depth = card_scene(64, 36)
    z = np.where(np.isinf(depth), 0.0, 1.0 / depth).astype(np.float32) if kind == "inverse" else depth
    z[5, 5] = -0.5
    path = write_exr("bad.exr", rgbaz(rgba, z))
    status = main(["render", str(path), "-o", str(tmp_path / "o.exr"), *LENS, "--fstop", "2", "--depth-kind", kind])
    assert status == 2 and "negative or zero" in capsys.readouterr().err


# --- stereo: every view with its own depth ------------------------------------------------------------------------

STEREO_LENS = [
    "--focal-length-mm",
    "50",
    "--fstop",
    "2",
    "--focus-distance-m",
    "3",
    "--sensor-width-mm",
    "36",
    "--depth-unit-m",
    "0.1",
]  # (the Beachball depth is in tenths of its scene units)


def _alone(tmp_path: Path, source: Path, prefix: str) -> Path:
    """One view of a single-part stereo frame as a plain RGBA + Z file (the same window, types and pixels)."""
    from rays_vfx.io.exr import read_parts, write_parts

    (part,) = read_parts(source)
    index = [part.channel_names.index(prefix + c) for c in "RGBAZ"]
    spec = oiio.ImageSpec(part.spec)
    spec.channelnames, spec.nchannels = tuple("RGBAZ"), 5
    spec.channelformats = tuple(part.spec.channelformat(k) for k in index)
    spec.erase_attribute("multiView")
    path = tmp_path / f"alone_{prefix or 'default'}.exr"
    write_parts(path, [spec], [part.pixels[..., index]])
    return path


def _channels(path: Path, part_name: str | None, names: str, prefix: str = "") -> np.ndarray:
    from rays_vfx.io.exr import read_parts

    part = next(p for p in read_parts(path) if part_name in (None, p.name))
    return part.pixels[..., [part.channel_names.index(prefix + c) for c in names]]


@pytest.fixture(scope="module")
def stereo(tmp_path_factory):
    """frame 1 rendered from the single-part and the multi-part Beachball."""
    folder = tmp_path_factory.mktemp("stereo")
    for layout in ("singlepart", "multipart"):
        assert (
            main(["render", str(SAMPLES / f"{layout}.0001.exr"), "-o", str(folder / f"{layout}.exr"), *STEREO_LENS])
            == 0
        )
    return folder


@pytest.mark.parametrize("prefix", ["", "left."])
def test_each_view_of_a_stereo_frame_equals_that_view_rendered_alone(stereo, tmp_path, prefix):
    alone = _alone(tmp_path, SAMPLES / "singlepart.0001.exr", prefix)
    assert main(["render", str(alone), "-o", str(tmp_path / "alone_out.exr"), *STEREO_LENS]) == 0
    expected = _channels(tmp_path / "alone_out.exr", None, "RGBA")
    np.testing.assert_array_equal(_channels(stereo / "singlepart.exr", None, "RGBA", prefix), expected)
    source = _channels(SAMPLES / "singlepart.0001.exr", None, "RGBA", prefix)
    assert np.abs(expected - source).max() > 0.05  # really blurred


@pytest.mark.parametrize("view", ["right", "left"])
def test_the_single_part_and_multi_part_stereo_frames_give_the_same_pixels(stereo, view):
    single = oiio.ImageInput.open(str(stereo / "singlepart.exr")).spec()
    part = next(p for p in oiio_parts(stereo / "multipart.exr") if p.getattribute("name") == f"rgba_{view}")
    x = part.x - single.x
    multi = _channels(stereo / "multipart.exr", f"rgba_{view}", "RGBA")
    one = _channels(stereo / "singlepart.exr", None, "RGBA", "" if view == "right" else "left.")
    np.testing.assert_array_equal(multi, one[part.y - single.y : part.y - single.y + part.height, x : x + part.width])


def oiio_parts(path: Path) -> list[oiio.ImageSpec]:
    inp = oiio.ImageInput.open(str(path))
    specs, index = [], 0
    while inp.seek_subimage(index, 0):
        specs.append(inp.spec())
        index += 1
    return specs


def test_the_output_keeps_the_inputs_parts_views_and_windows(stereo):
    for layout in ("singlepart", "multipart"):
        source, written = oiio_parts(SAMPLES / f"{layout}.0001.exr"), oiio_parts(stereo / f"{layout}.exr")
        assert [
            (s.getattribute("name"), s.getattribute("view"), s.channelnames, s.x, s.y, s.width, s.height)
            for s in source
        ] == [
            (s.getattribute("name"), s.getattribute("view"), s.channelnames, s.x, s.y, s.width, s.height)
            for s in written
        ]
    assert list(oiio_parts(stereo / "singlepart.exr")[0].getattribute("multiView")) == ["right", "left"]


def test_views_selects_what_is_rendered_and_the_rest_passes_through(tmp_path):
    source = SAMPLES / "singlepart.0002.exr"
    out = tmp_path / "left_only.exr"
    assert main(["render", str(source), "-o", str(out), *STEREO_LENS, "--views", "left"]) == 0
    np.testing.assert_array_equal(_channels(out, None, "RGBA"), _channels(source, None, "RGBA").astype(np.float32))
    assert not np.array_equal(_channels(out, None, "RGBA", "left."), _channels(source, None, "RGBA", "left."))


def test_an_unknown_view_is_named(tmp_path, capsys):
    status = main(
        [
            "render",
            str(SAMPLES / "multipart.0002.exr"),
            "-o",
            str(tmp_path / "o.exr"),
            *STEREO_LENS,
            "--views",
            "centre",
        ]
    )
    err = capsys.readouterr().err
    assert status == 2 and "'centre'" in err and "right, left" in err


def test_info_lists_each_views_colour_depth_and_aovs(capsys):
    assert main(["info", str(SAMPLES / "multipart.0001.exr")]) == 0
    out = capsys.readouterr().out
    assert "views: right, left" in out
    assert "(view left): colour rgba_left:R" in out and "depth depth_left:Z" in out
    assert "(view right): colour rgba_right:R" in out and "depth depth_right:Z" in out


# --- damaged and hostile files -----------------------------------------------------------------------------------

DAMAGED = sorted((SAMPLES / "damaged").glob("*.exr"))


@pytest.mark.parametrize("damaged", DAMAGED, ids=[p.name[:40] for p in DAMAGED])
@pytest.mark.parametrize("command", ["info", "render"])
def test_openexrs_damaged_files_are_refused_in_one_line(tmp_path, capsys, damaged, command):
    import time

    out = tmp_path / "o.exr"
    args = (
        ["info", str(damaged)] if command == "info" else ["render", str(damaged), "-o", str(out), *LENS, "--fstop", "2"]
    )
    start = time.perf_counter()
    status = main(args)
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1 and damaged.name in err and "Traceback" not in err, err
    assert time.perf_counter() - start < 10 and not list(tmp_path.iterdir())


def test_the_damaged_file_set_is_there():
    assert len(DAMAGED) == 12


def test_a_view_placeholder_writes_a_file_per_view_each_as_the_view_alone(stereo, tmp_path, capsys):
    pattern = tmp_path / "dof.%V.####.exr"
    args = ["render", str(SAMPLES / "multipart.####.exr"), "-o", str(pattern), "--frames", "1", *STEREO_LENS]
    assert main(args) == 0
    for view, prefix in (("right", ""), ("left", "left.")):
        written = tmp_path / f"dof.{view}.0001.exr"
        parts = oiio_parts(written)
        assert view in {spec.getattribute("view") for spec in parts} <= {view, None}  # that view's parts alone
        colour = next(spec.getattribute("name") for spec in parts if "R" in spec.channelnames)
        np.testing.assert_array_equal(
            _channels(written, colour, "RGBA"), _channels(stereo / "singlepart.exr", None, "RGBA", prefix)
        )
    capsys.readouterr()
    assert main(args) == 0 and capsys.readouterr().out.count("up to date") == 1  # resumed: both views there
    (tmp_path / "dof.left.0001.exr").unlink()
    assert main(args) == 0 and (tmp_path / "dof.left.0001.exr").is_file()  # one view missing: rendered again
    short = [
        "render",
        str(SAMPLES / "singlepart.0001.exr"),
        "-o",
        str(tmp_path / "v_%v.exr"),
        "--views",
        "left",
        *STEREO_LENS,
    ]
    assert main(short) == 0 and (tmp_path / "v_l.exr").is_file() and not (tmp_path / "v_r.exr").exists()


def test_a_view_placeholder_without_views_is_refused(tmp_path, capsys):
    alone = _alone(tmp_path, SAMPLES / "singlepart.0001.exr", "")
    assert main(["render", str(alone), "-o", str(tmp_path / "o.%V.exr"), *STEREO_LENS]) == 2
    assert "has no views" in capsys.readouterr().err


def _camera_frame(path: Path, **attributes) -> Path:
    """A frame written by the OpenEXR library with OpenEXR 3.2's camera attributes (as a camera or Nuke would)."""
    import OpenEXR

    from rays_vfx.io.synthetic import card_scene

    rgba, depth = card_scene(240, 135)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage} | attributes
    OpenEXR.File(header, {c: rgba[..., k].copy() for k, c in enumerate("RGBA")} | {"Z": depth}).write(str(path))
    return path


CAMERA = {
    "focus": 1.2,
    "aperture": 1.4,
    "effectiveFocalLength": 50.0,
    "nominalFocalLength": 48.0,
    "pinholeFocalLength": 49.0,
    "tStop": 1.6,
    "sensorOverallDimensions": (np.float32(30.0), np.float32(16.875)),
}


def test_a_frame_carrying_its_lens_renders_with_no_lens_flags_and_says_where_each_value_came_from(tmp_path, capsys):
    from rays_vfx.io.exr import header_of
    from rays_vfx.io.lens_attributes import lens_in_header

    frame = _camera_frame(tmp_path / "cam.exr", **CAMERA)
    assert main(["info", str(frame)]) == 0
    said = capsys.readouterr().out
    assert "--fstop 1.4 (from aperture)" in said and "--focal-length-mm 50 (from effectiveFocalLength)" in said
    assert main(["render", str(frame), "-o", str(tmp_path / "own.exr")]) == 0
    assert "lens from its header" in capsys.readouterr().out
    f32 = lambda v: repr(float(np.float32(v)))  # noqa: E731 (the file holds float32)
    flags = ["--focal-length-mm", "50", "--fstop", f32(1.4), "--focus-distance-m", f32(1.2), "--sensor-width-mm", "30"]
    assert main(["render", str(frame), "-o", str(tmp_path / "flags.exr"), *flags]) == 0
    np.testing.assert_array_equal(
        _channels(tmp_path / "own.exr", None, "RGBA"), _channels(tmp_path / "flags.exr", None, "RGBA")
    )
    assert main(["render", str(frame), "-o", str(tmp_path / "f4.exr"), "--fstop", "4"]) == 0  # a flag wins
    used = lens_in_header(header_of(tmp_path / "f4.exr"), "f4.exr")  # the output says the lens it used
    assert {k: v for k, (v, _) in used.items()} == pytest.approx(
        {"f_number": 4.0, "focal_length_mm": 50.0, "focus_distance_m": 1.2, "sensor_width_mm": 30.0}
    )
    assert not np.array_equal(
        _channels(tmp_path / "f4.exr", None, "RGBA"), _channels(tmp_path / "own.exr", None, "RGBA")
    )


def test_a_frame_without_focal_length_falls_back_to_the_pinhole_and_a_bad_value_is_named(tmp_path, capsys):
    from rays_vfx.io.exr import header_of
    from rays_vfx.io.lens_attributes import lens_in_header

    partial = {k: v for k, v in CAMERA.items() if k != "effectiveFocalLength"}
    found = lens_in_header(header_of(_camera_frame(tmp_path / "p.exr", **partial)), "p.exr")
    assert found["focal_length_mm"] == (49.0, "pinholeFocalLength")
    _camera_frame(tmp_path / "bad.exr", **(CAMERA | {"aperture": 0.1}))
    assert main(["render", str(tmp_path / "bad.exr"), "-o", str(tmp_path / "x.exr")]) == 2
    err = capsys.readouterr().err
    assert "bad.exr: attribute aperture: must be in [0.5, 1e+06]" in err and not (tmp_path / "x.exr").exists()
    _camera_frame(tmp_path / "none.exr")
    assert main(["render", str(tmp_path / "none.exr"), "-o", str(tmp_path / "y.exr")]) == 2
    assert "--focus-distance-m" in capsys.readouterr().err


def test_a_multi_part_deep_stereo_file_renders_each_part_as_that_view_alone(tmp_path):
    """Deep renders of a stereo pair are a part per view (view attribute each): each view is defocused from its
    own samples, written back as a part per view (or a file per view with %V), the same as the view alone."""
    import OpenEXR

    from rays_vfx.io.deep import write_deep

    width, height = 64, 40
    for view, shift in (("left", 3), ("right", -3)):
        samples = []
        for y in range(height):
            for x in range(width):
                pixel = [(0.2, 0.3, 0.4, 1.0, 6.0, 6.0)]
                if 12 <= y < 28 and 20 + shift <= x < 40 + shift:
                    pixel.insert(0, (0.9, 0.5, 0.1, 1.0, 1.5, 1.5))
                if (x * 7 + y * 3) % 41 == 0:
                    pixel.append((30.0, 30.0, 30.0, 1.0, 5.9, 5.9))
                samples.append(pixel)
        write_deep(tmp_path / f"{view}.exr", height, width, samples)
    parts = []
    for view in ("left", "right"):
        (part,) = OpenEXR.File(str(tmp_path / f"{view}.exr"), separate_channels=True).parts
        header = {k: v for k, v in part.header.items() if k in ("compression", "type", "dataWindow", "displayWindow")}
        parts.append(OpenEXR.Part(header | {"view": view}, {n: c.pixels for n, c in part.channels.items()}, view))
    OpenEXR.File(parts).write(str(tmp_path / "stereo.exr"))
    lens = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "3", "--sensor-width-mm", "36", "-q"]
    assert main(["render", str(tmp_path / "stereo.exr"), "-o", str(tmp_path / "pair.exr"), *lens]) == 0
    assert main(["render", str(tmp_path / "stereo.exr"), "-o", str(tmp_path / "each.%V.exr"), *lens]) == 0
    written = {spec.getattribute("view"): spec.getattribute("name") for spec in oiio_parts(tmp_path / "pair.exr")}
    assert written == {"left": "left", "right": "right"}
    for view in ("left", "right"):
        assert main(["render", str(tmp_path / f"{view}.exr"), "-o", str(tmp_path / f"alone_{view}.exr"), *lens]) == 0
        alone = _channels(tmp_path / f"alone_{view}.exr", None, "RGBAZ")
        np.testing.assert_array_equal(_channels(tmp_path / "pair.exr", view, "RGBAZ"), alone)
        np.testing.assert_array_equal(_channels(tmp_path / f"each.{view}.exr", None, "RGBAZ"), alone)
    left, right = (_channels(tmp_path / "pair.exr", view, "RGBA") for view in ("left", "right"))
    assert not np.array_equal(left, right)


def test_a_usd_shot_says_how_its_input_depth_is_written_and_a_flag_still_wins(tmp_path, write_exr):
    from rays_vfx.io.synthetic import card_scene
    from tests.conftest import rgbaz, shot_stage

    rgba, depth = card_scene(160, 90)
    planar = write_exr("planar.exr", rgbaz(rgba, depth))
    inverse = write_exr("inverse.exr", rgbaz(rgba, (1 / (depth * 100)).astype(np.float32)))  # 1/Z, Z in cm
    shot_stage(tmp_path / "shot.usda", {"rays:shot:depthKind": "inverse", "rays:shot:depthUnitM": 0.01})
    usd = ["--usd", str(tmp_path / "shot.usda"), "--frames", "1", "-q"]
    assert main(["render", str(inverse), "-o", str(tmp_path / "from_shot.exr"), *usd]) == 0
    lens = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "3", "--sensor-width-mm", "36", "-q"]
    assert main(["render", str(planar), "-o", str(tmp_path / "planar_out.exr"), *lens]) == 0
    np.testing.assert_allclose(
        _channels(tmp_path / "from_shot.exr", None, "RGBA"),
        _channels(tmp_path / "planar_out.exr", None, "RGBA"),
        atol=2e-3,
    )
    flags = ["--depth-kind", "planar", "--depth-unit-m", "1"]  # flags win over the shot
    assert main(["render", str(planar), "-o", str(tmp_path / "flags.exr"), *usd, *flags]) == 0
    np.testing.assert_array_equal(
        _channels(tmp_path / "flags.exr", None, "RGBA"), _channels(tmp_path / "planar_out.exr", None, "RGBA")
    )
