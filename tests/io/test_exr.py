import numpy as np
import OpenImageIO as oiio
import pytest

from rays_vfx.errors import InputError, MissingFileError, OutputError
from rays_vfx.io.exr import read_parts
from rays_vfx.io.flat import read_flat, write_like
from rays_vfx.io.values import depth_to_metres

H, W = 6, 8
RNG = np.random.default_rng(3)
COLOR = RNG.uniform(0, 2, (4, H, W)).astype(np.float16).astype(np.float32)
COLOR[3] *= 0.5  # alpha within [0, 1]
DEPTH = RNG.uniform(1, 20, (H, W)).astype(np.float32)


def _named(names, depth_name):
    return {**dict(zip(names, COLOR, strict=True)), depth_name: DEPTH}


@pytest.mark.parametrize(
    ("channels", "color_names", "depth_name"),
    [
        (("R", "G", "B", "A"), ("R", "G", "B", "A"), "Z"),
        (
            ("ViewLayer.Combined.R", "ViewLayer.Combined.G", "ViewLayer.Combined.B", "ViewLayer.Combined.A"),
            None,
            "ViewLayer.Depth.Z",
        ),
        (("rgba.red", "rgba.green", "rgba.blue", "rgba.alpha"), None, "depth.Z"),
        (("R", "G", "B", "A"), None, "depth.Z"),
        (("r", "g", "b", "a"), None, "z"),
    ],
    ids=["bare", "blender", "nuke", "depth.Z", "lowercase"],
)
def test_renderer_channel_naming_is_detected(write_exr, channels, color_names, depth_name):
    path = write_exr("in.exr", _named(channels, depth_name))
    frame = read_flat(path)
    assert [c.name for c in frame.layout.color] == list(channels[:3])
    assert frame.layout.alpha.name == channels[3]
    assert frame.layout.depth.name == depth_name
    assert np.array_equal(frame.rgba, np.moveaxis(COLOR, 0, -1))
    assert np.array_equal(frame.depth_raw, DEPTH)


def test_blender_view_layer_depth_is_preferred_to_another_layers_z(write_exr):
    channels = _named(("Main.Combined.R", "Main.Combined.G", "Main.Combined.B", "Main.Combined.A"), "Main.Depth.Z")
    channels["Other.Depth.Z"] = DEPTH * 2
    frame = read_flat(write_exr("in.exr", channels))
    assert frame.layout.depth.name == "Main.Depth.Z"


def test_explicit_layer_and_depth_channel_override_the_guess(write_exr):
    channels = _named(("R", "G", "B", "A"), "Z")
    channels.update({"back.R": COLOR[1], "back.G": COLOR[2], "back.B": COLOR[0], "zfar": DEPTH + 1})
    frame = read_flat(write_exr("in.exr", channels), rgba_layer="back", depth_channel="zfar")
    assert [c.name for c in frame.layout.color] == ["back.R", "back.G", "back.B"]
    assert frame.layout.alpha is None and np.all(frame.rgba[..., 3] == 1)
    assert np.allclose(frame.depth_raw, DEPTH + 1, rtol=1e-3)  # written as half


def test_multi_part_colour_and_depth_in_separate_parts(write_exr):
    parts = {
        "beauty": dict(zip(("R", "G", "B", "A"), COLOR, strict=True)),
        "utility": {"N.X": DEPTH, "Z": DEPTH},
        "alt": {"R": COLOR[2], "G": COLOR[1], "B": COLOR[0]},
    }
    path = write_exr("multi.exr", parts=parts)
    frame = read_flat(path)
    assert (frame.layout.color[0].part, frame.layout.depth.part) == (0, 1)
    picked = read_flat(path, rgba_part="alt")
    assert np.array_equal(picked.rgba[..., 0], COLOR[2])
    with pytest.raises(InputError, match="no part named 'nope'"):
        read_flat(path, rgba_part="nope")


def test_mismatched_part_sizes_are_an_error(write_exr):
    parts = {"beauty": dict(zip(("R", "G", "B"), COLOR[:3], strict=True)), "depth": {"Z": np.ones((3, 3))}}
    with pytest.raises(InputError, match="is 8x6 but depth part 'depth' is 3x3"):
        read_flat(write_exr("bad.exr", parts=parts))


def test_missing_depth_names_the_file_and_lists_channels(write_exr):
    path = write_exr("nodepth.exr", dict(zip(("R", "G", "B", "A"), COLOR, strict=True)))
    with pytest.raises(InputError, match=r"nodepth\.exr: missing a depth channel.*'R', 'G', 'B', 'A'"):
        read_flat(path)


def test_missing_and_non_exr_files(tmp_path):
    with pytest.raises(MissingFileError, match="no such file"):
        read_parts(tmp_path / "absent.exr")
    junk = tmp_path / "junk.exr"
    junk.write_bytes(b"not an image at all" * 10)
    with pytest.raises(InputError, match="junk.exr"):
        read_parts(junk)


def test_truncated_exr_is_a_clear_error(write_exr, tmp_path):
    path = write_exr("whole.exr", _named(("R", "G", "B", "A"), "Z"))
    cut = tmp_path / "cut.exr"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(InputError, match="cut.exr"):
        read_flat(cut)


def test_depth_semantics_far_values_and_errors(tmp_path):
    alpha = np.ones((2, 3), np.float32)
    raw = np.array([[1.0, 1e9, np.inf], [2.5, 3.0, 1e10]], np.float32)
    metres = depth_to_metres(raw, alpha, unit_m=0.01, path=tmp_path / "f.exr")
    assert np.allclose(metres[0, 0], 0.01) and np.allclose(metres[1, :2], [0.025, 0.03])
    assert np.isinf(metres[0, 1:]).all() and np.isinf(metres[1, 2])
    transparent = alpha.copy()
    transparent[0, 0] = 0
    raw_nan = raw.copy()
    raw_nan[0, 0] = np.nan  # hidden by zero alpha: far, not an error
    assert np.isinf(depth_to_metres(raw_nan, transparent, unit_m=1, path=tmp_path / "f.exr")[0, 0])
    raw_nan[1, 0] = np.nan
    with pytest.raises(InputError, match=r"f\.exr: depth is NaN in 1 pixel"):
        depth_to_metres(raw_nan, transparent, unit_m=1, path=tmp_path / "f.exr")
    with pytest.raises(InputError, match=r"negative or zero in 2 pixel"):
        depth_to_metres(np.array([[-1.0, 0.0, 2.0]]), np.ones((1, 3)), unit_m=1, path=tmp_path / "f.exr")


def test_write_keeps_layout_formats_other_channels_and_records_attributes(write_exr, tmp_path):
    channels = _named(("rgba.red", "rgba.green", "rgba.blue", "rgba.alpha"), "depth.Z")
    channels["crypto.R"] = DEPTH * 3
    frame = read_flat(write_exr("in.exr", channels))
    result = np.full((H, W, 4), 0.5, np.float32)
    out = tmp_path / "out.exr"
    write_like([(frame, result, {})], out, attributes={"rays:fNumber": 1.4, "rays:method": "thin_lens"})
    (part,) = read_parts(out)
    assert part.channel_names == frame.parts[0].channel_names  # EXR stores channels sorted by name
    names = part.channel_names
    formats = dict(zip(names, (str(f) for f in part.spec.channelformats), strict=True))
    assert formats == {n: ("float" if n == "depth.Z" else "half") for n in channels}
    for name in ("rgba.red", "rgba.green", "rgba.blue", "rgba.alpha"):
        assert np.all(part.pixels[..., names.index(name)] == 0.5)
    assert np.array_equal(part.pixels[..., names.index("depth.Z")], DEPTH)  # depth passed through
    assert np.allclose(part.pixels[..., names.index("crypto.R")], DEPTH * 3, rtol=1e-3)
    assert part.spec.getattribute("rays:fNumber") == pytest.approx(1.4)
    assert part.spec.getattribute("rays:method") == "thin_lens"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temporary left


def test_failed_write_leaves_no_file(write_exr, tmp_path):
    frame = read_flat(write_exr("in.exr", _named(("R", "G", "B", "A"), "Z")))
    (tmp_path / "a_file").write_text("not a folder")
    with pytest.raises(OutputError, match="cannot create the output folder"):
        write_like([(frame, frame.rgba, {})], tmp_path / "a_file" / "out.exr")
    write_like([(frame, frame.rgba, {})], tmp_path / "new" / "folder" / "out.exr")  # missing folders are made
    assert (tmp_path / "new" / "folder" / "out.exr").is_file()


def test_oiio_reads_what_we_write_as_exr(write_exr):
    path = write_exr("check.exr", _named(("R", "G", "B", "A"), "Z"))
    inp = oiio.ImageInput.open(str(path))
    assert inp.format_name() == "openexr"
    inp.close()


def test_overscan_blurs_per_display_width_and_keeps_both_windows(tmp_path):
    """A 960×540 data window over an 864×486 display window: the film back spans the display window, so the
    render equals the same pixels as a plain frame on a film back 960/864 wider, and, inside the display window,
    the render of the frame cropped to it."""
    import OpenImageIO as oiio

    from rays_vfx.cli import main
    from rays_vfx.io.exr import write_parts
    from rays_vfx.io.quality import psnr_srgb
    from rays_vfx.io.synthetic import card_scene

    rgba, depth = card_scene(960, 540)
    pixels = np.concatenate([rgba, depth[..., None]], axis=-1)

    def write(path, data, *, overscan):
        spec = oiio.ImageSpec(data.shape[1], data.shape[0], 5, oiio.FLOAT)
        spec.channelnames = ("R", "G", "B", "A", "Z")
        if overscan:
            spec.x, spec.y = -48, -27
            spec.full_x, spec.full_y, spec.full_width, spec.full_height = 0, 0, 864, 486
        write_parts(path, [spec], [data])
        return path

    lens = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "3"]
    over = write(tmp_path / "over.exr", pixels, overscan=True)
    plain = write(tmp_path / "plain.exr", pixels, overscan=False)
    cropped = write(tmp_path / "cropped.exr", pixels[27:513, 48:912], overscan=False)
    assert main(["render", str(over), "-o", str(tmp_path / "over_dof.exr"), *lens]) == 0
    assert (
        main(
            [
                "render",
                str(plain),
                "-o",
                str(tmp_path / "wide_dof.exr"),
                *lens,
                "--sensor-width-mm",
                str(36 * 960 / 864),
            ]
        )
        == 0
    )
    assert main(["render", str(cropped), "-o", str(tmp_path / "crop_dof.exr"), *lens]) == 0
    (result,), (wide,), (crop,) = (read_parts(tmp_path / f"{n}_dof.exr") for n in ("over", "wide", "crop"))
    spec = result.spec
    assert (spec.x, spec.y, spec.width, spec.height) == (-48, -27, 960, 540)
    assert (spec.full_x, spec.full_y, spec.full_width, spec.full_height) == (0, 0, 864, 486)
    assert np.allclose(result.pixels[..., :4], wide.pixels[..., :4], atol=1e-5)
    inner = (slice(27 + 60, 513 - 60), slice(48 + 60, 912 - 60))  # away from the cropped frame's border
    assert psnr_srgb(result.pixels[inner], crop.pixels[60:-60, 60:-60]) > 50


def _header_and_pixels(path):
    """Every part's geometry, channels, formats, attributes (as OpenImageIO reads them) and pixels."""
    inp = oiio.ImageInput.open(str(path))
    parts, index = [], 0
    while inp.seek_subimage(index, 0):
        spec = inp.spec()
        attributes = sorted((a.name, str(a.type), str(a.value)) for a in spec.extra_attribs)
        geometry = (spec.x, spec.y, spec.width, spec.height, spec.full_width, spec.full_height, spec.tile_width)
        parts.append(
            (geometry, spec.channelnames, [str(f) for f in spec.channelformats], attributes, inp.read_image(oiio.FLOAT))
        )
        index += 1
    inp.close()
    return parts


@pytest.mark.parametrize("layout", ["bare", "layers", "parts", "tiled window"])
def test_the_openexr_library_writes_what_openimageio_would(write_exr, tmp_path, monkeypatch, layout):
    """Frames are written by the OpenEXR library (faster for half colour beside float depth); the file is the
    one OpenImageIO writes from the same specs: windows, tiles, parts, channel formats, attributes, pixels."""
    import rays_vfx.io.exr as exr

    if layout == "parts":
        source = write_exr("in.exr", parts={"rgba": _named(("R", "G", "B", "A"), "Z"), "aux": {"mv.X": DEPTH}})
    elif layout == "tiled window":
        pixels = np.stack(list(_named(("R", "G", "B", "A"), "Z").values()), axis=-1)
        spec = oiio.ImageSpec(W, H, 5, oiio.HALF)
        spec.channelnames, spec.channelformats = ("R", "G", "B", "A", "Z"), (oiio.HALF,) * 4 + (oiio.FLOAT,)
        spec.x, spec.y, spec.full_width, spec.full_height = 3, 2, W + 8, H + 5
        spec.tile_width = spec.tile_height = 16
        spec.attribute("compression", "piz")
        source = tmp_path / "in.exr"
        exr.write_parts(source, [spec], [pixels])
    else:
        names = ("R", "G", "B", "A") if layout == "bare" else ("beauty.R", "beauty.G", "beauty.B", "beauty.A")
        source = write_exr("in.exr", _named(names, "Z" if layout == "bare" else "depth.Z"))
    frame = read_flat(source)
    attributes = {
        "rays:fNumber": 1.4,
        "rays:planes": 7,
        "oiio:ColorSpace": "lin_rec709",
        "chromaticities": (0.64, 0.33, 0.3, 0.6, 0.15, 0.06, 0.3127, 0.329),
    }
    write_like([(frame, frame.rgba * 0.5, {})], tmp_path / "library.exr", attributes=attributes)
    written = []
    monkeypatch.setattr(exr, "_write_like_source", lambda *args: written.append(args) and False)
    write_like([(frame, frame.rgba * 0.5, {})], tmp_path / "oiio.exr", attributes=attributes)
    assert written  # the fallback was asked first
    ours, theirs = _header_and_pixels(tmp_path / "library.exr"), _header_and_pixels(tmp_path / "oiio.exr")
    assert len(ours) == len(theirs) == len(frame.parts)
    for mine, reference in zip(ours, theirs, strict=True):
        assert mine[:4] == reference[:4]
        np.testing.assert_array_equal(mine[4], reference[4])


def test_channels_the_library_path_does_not_write_go_through_openimageio(write_exr, tmp_path):
    ids = np.arange(H * W, dtype=np.float32).reshape(H, W) / 2**32  # OpenImageIO's float for uint k: k / (2³² − 1)
    pixels = np.stack(list(_named(("R", "G", "B", "A"), "Z").values()) + [ids], axis=-1)
    spec = oiio.ImageSpec(W, H, 6, oiio.HALF)
    spec.channelnames = ("R", "G", "B", "A", "Z", "id")
    spec.channelformats = (oiio.HALF,) * 4 + (oiio.FLOAT, oiio.UINT)
    from rays_vfx.io.exr import write_parts

    write_parts(tmp_path / "in.exr", [spec], [pixels])
    frame = read_flat(tmp_path / "in.exr")
    write_like([(frame, frame.rgba, {})], tmp_path / "out.exr")
    (part,) = read_parts(tmp_path / "out.exr")
    (source,) = read_parts(tmp_path / "in.exr")
    column = part.channel_names.index("id")
    assert str(part.spec.channelformat(column)) == "uint"
    assert np.array_equal(part.pixels[..., column], source.pixels[..., column])
    assert len(np.unique(part.pixels[..., column])) == H * W  # every id kept apart
