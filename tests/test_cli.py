import numpy as np
import pytest

from rays_vfx.cli import main
from rays_vfx.io.exr import read_parts
from rays_vfx.io.synthetic import card_scene
from tests.conftest import rgbaz

LENS_FLAGS = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "3", "--sensor-width-mm", "36"]


@pytest.fixture
def scene_exr(write_exr):
    rgba, depth = card_scene(96, 54)
    return write_exr("scene.exr", rgbaz(rgba, depth))


def test_render_writes_the_input_layout_with_lens_metadata(scene_exr, tmp_path, capsys):
    out = tmp_path / "out.exr"
    assert main(["render", str(scene_exr), "-o", str(out), *LENS_FLAGS]) == 0
    assert "planes" in capsys.readouterr().out
    (part,) = read_parts(out)
    (source,) = read_parts(scene_exr)
    assert part.channel_names == source.channel_names
    z = part.channel_names.index("Z")
    assert np.array_equal(part.pixels[..., z], source.pixels[..., z])
    assert part.spec.getattribute("rays:focusDistanceM") == pytest.approx(3.0)
    assert part.spec.getattribute("rays:focalLengthMm") == pytest.approx(50.0)
    assert not np.allclose(part.pixels[..., :3], source.pixels[..., :3])


def test_info_reports_parts_detection_and_depth_range(scene_exr, capsys):
    assert main(["info", str(scene_exr)]) == 0
    text = capsys.readouterr().out
    assert "channels: A, B, G, R, Z" in text or "channels: R, G, B, A, Z" in text
    assert "detected: colour R, G, B; alpha A; depth Z" in text
    assert "depth range: 1.2 .. 12" in text


def test_bad_depth_is_one_clear_line_and_no_output(write_exr, tmp_path, capsys):
    rgba, depth = card_scene(32, 18)
    depth[3, 4] = np.nan
    bad = write_exr("nan_depth.exr", rgbaz(rgba, depth))
    out = tmp_path / "out.exr"
    assert main(["render", str(bad), "-o", str(out), *LENS_FLAGS]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"rays-vfx: error: {bad}: depth is NaN in 1 pixel(s)"
    assert not out.exists() and not list(tmp_path.glob(".out*"))


def test_missing_input_and_bad_lens_exit_codes(tmp_path, scene_exr, capsys):
    assert main(["render", str(tmp_path / "none.exr"), "-o", str(tmp_path / "o.exr"), *LENS_FLAGS]) == 3
    capsys.readouterr()
    flags = [*LENS_FLAGS]
    flags[flags.index("--fstop") + 1] = "-2"
    assert main(["render", str(scene_exr), "-o", str(tmp_path / "o.exr"), *flags]) == 2
    assert capsys.readouterr().err.strip().endswith("argument --fstop: must be in [0.5, 1e+06], got -2.0")
    assert not (tmp_path / "o.exr").exists()


def test_explicit_channel_flags_reach_the_reader(write_exr, tmp_path):
    rgba, depth = card_scene(32, 18)
    channels = {f"beauty.{c}": rgba[..., i] for i, c in enumerate("RGBA")} | {"zdist": depth}
    path = write_exr("named.exr", channels)
    out = tmp_path / "o.exr"
    args = ["render", str(path), "-o", str(out), *LENS_FLAGS, "--rgba-layer", "beauty", "--depth-channel", "zdist"]
    assert main(args) == 0 and out.exists()
    assert main(["render", str(path), "-o", str(out), *LENS_FLAGS, "--depth-channel", "nope"]) == 2


def test_ray_distance_depth_and_unit_scale_give_the_planar_result(write_exr, tmp_path):
    rgba, depth = card_scene(64, 36)
    pitch_mm = 36.0 / 64
    x = (np.arange(64) + 0.5 - 32) * pitch_mm
    y = (np.arange(36) + 0.5 - 18) * pitch_mm
    stretch = np.sqrt(x[None, :] ** 2 + y[:, None] ** 2 + 50.0**2) / 50.0  # ray length per unit of planar depth
    distance_cm = (depth * stretch * 100).astype(np.float32)
    planar = write_exr("planar.exr", rgbaz(rgba, depth))
    ray = write_exr("ray.exr", rgbaz(rgba, distance_cm))
    out_planar, out_ray = tmp_path / "p.exr", tmp_path / "r.exr"
    assert main(["render", str(planar), "-o", str(out_planar), *LENS_FLAGS]) == 0
    flags = ["--depth-kind", "distance", "--depth-unit-m", "0.01"]
    assert main(["render", str(ray), "-o", str(out_ray), *LENS_FLAGS, *flags]) == 0
    (a,), (b,) = read_parts(out_planar), read_parts(out_ray)
    color = [a.channel_names.index(c) for c in "RGB"]
    assert np.allclose(a.pixels[..., color], b.pixels[..., color], atol=2e-3)


def test_render_with_an_eye_blurs_a_point_by_pupil_times_defocus(write_exr, tmp_path):
    import math

    width, height = 640, 240
    rgba = np.zeros((height, width, 4), np.float32)
    depth = np.full((height, width), np.inf, np.float32)
    rgba[120, 320], depth[120, 320] = (1, 1, 1, 1), 0.5  # 2 D: 1.5 D nearer than the 0.5 D accommodation
    path = write_exr("point.exr", rgbaz(rgba, depth))
    out = tmp_path / "seen.exr"
    flags = ["--eye", "aberration_free", "--pupil-mm", "5", "--fov-deg", "46", "--focus-distance-m", "2"]
    assert main(["render", str(path), "-o", str(out), *flags, "--wavelengths-nm", "555", "--no-sce"]) == 0
    (part,) = read_parts(out)
    image = part.pixels[..., part.channel_names.index("G")]
    y, x = np.indices(image.shape)
    e = image.sum()
    cy, cx = (image * y).sum() / e, (image * x).sum() / e
    r2 = (image * ((y - cy) ** 2 + (x - cx) ** 2)).sum() / e - 1 / 6  # less the pixel's own area
    diameter_rad = 2 * math.sqrt(2 * r2) * 2 * math.tan(math.radians(23)) / width
    assert diameter_rad == pytest.approx(5e-3 * 1.5, rel=0.04)
    assert part.spec.getattribute("rays:pupilDiameterMm") == pytest.approx(5.0)
    assert "aberration_free" in part.spec.getattribute("rays:eye")


def test_eye_render_needs_a_field_of_view_and_a_valid_eye(scene_exr, tmp_path, capsys):
    out = tmp_path / "o.exr"
    assert main(["render", str(scene_exr), "-o", str(out), "--eye", "myope_3d", "--focus-distance-m", "2"]) == 2
    assert "--fov-deg" in capsys.readouterr().err
    bad = tmp_path / "eye.json"
    bad.write_text('{"ordering": "OSA/ANSI", "coefficients": {"4": 0.1}}')
    args = ["render", str(scene_exr), "-o", str(out), "--eye", str(bad), "--fov-deg", "46", "--focus-distance-m", "2"]
    assert main(args) == 2
    assert capsys.readouterr().err.strip() == f"rays-vfx: error: {bad}: missing 'pupil_diameter_mm'"
    assert not out.exists()
    assert main(["render", str(scene_exr), "-o", str(out), "--focus-distance-m", "2"]) == 2


def test_dpsf_command_writes_the_bank_and_its_pictures(tmp_path, capsys):
    out = tmp_path / "bank.exr"
    args = [
        "dpsf",
        "--eye",
        "keratoconus",
        "--pupil-mm",
        "4",
        "--fov-deg",
        "46",
        "--width-px",
        "640",
        "--focus-distance-m",
        "2",
        "--near-d",
        "1.5",
        "--method",
        "wave",
        "-o",
        str(out),
    ]
    assert main(args) == 0
    assert "7 planes" in capsys.readouterr().out
    assert len(read_parts(out)) == 7
    assert (tmp_path / "bank_contact.png").stat().st_size > 10_000
    assert (tmp_path / "bank_wavefront_mtf.png").stat().st_size > 10_000


def test_compare_methods_reports_similarity(tmp_path, capsys):
    out = tmp_path / "compare.png"
    args = [
        "compare-methods",
        "--eye",
        "normal_mean",
        "--pupils-mm",
        "3,6",
        "--defocus-d",
        "0,1,2",
        "--width-px",
        "640",
        "-o",
        str(out),
    ]
    assert main(args) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    small, large = ([float(v) for v in line.split(":")[1].split(",")] for line in lines[-2:])
    assert out.stat().st_size > 10_000 and all(0 <= v <= 1 for v in small + large)
    assert large[0] > small[0]  # a larger pupil is more geometric: diffraction matters less
    assert min(large) > 0.85


def test_aovs_follow_the_beautys_highlights_not_their_own_values(write_exr, tmp_path):
    """A frame with no highlights and an AOV four times its colour (a position-like pass, values past the
    highlight level): the AOV is blurred exactly as the beauty is, so it stays four times the blurred beauty."""
    rgba, depth = card_scene(320, 180, highlights=0)
    rgba[..., :3] = np.clip(rgba[..., :3], 0, 0.9)
    channels = rgbaz(rgba, depth) | {f"P.{c}": 4 * rgba[..., k] for k, c in enumerate("RGB")}
    path = write_exr("p.exr", channels)
    out = tmp_path / "out.exr"
    lens = ["--focal-length-mm", "85", "--fstop", "1.2", "--focus-distance-m", "3", "--sensor-width-mm", "36"]
    assert main(["render", str(path), "-o", str(out), *lens]) == 0  # blurs wide enough for the reduced path
    (part,) = read_parts(out)
    get = lambda name: part.pixels[..., part.channel_names.index(name)]  # noqa: E731
    for c in "RGB":
        assert np.allclose(get(f"P.{c}"), 4 * get(c), rtol=2e-3, atol=4e-3)


def test_aovs_are_defocused_with_the_beauty_and_ids_pass_through(write_exr, tmp_path):
    rgba, depth = card_scene(96, 54)
    channels = rgbaz(rgba, depth)
    channels |= {"diffuse.R": rgba[..., 0] * 0.5, "diffuse.G": rgba[..., 1] * 0.5, "diffuse.B": rgba[..., 2] * 0.5}
    object_id = np.floor(depth).astype(np.float32)
    channels |= {"crypto00.R": object_id, "objectId": object_id}
    path = write_exr("aov.exr", channels)
    out = tmp_path / "out.exr"
    assert main(["render", str(path), "-o", str(out), *LENS_FLAGS]) == 0
    (part,) = read_parts(out)
    get = lambda name: part.pixels[..., part.channel_names.index(name)]  # noqa: E731
    assert np.allclose(get("diffuse.R"), 0.5 * get("R"), rtol=2e-3, atol=2e-3)  # half floats: the beauty's weights
    assert np.allclose(get("diffuse.B"), 0.5 * get("B"), rtol=2e-3, atol=2e-3)
    assert not np.allclose(get("diffuse.G"), rgba[..., 1] * 0.5, atol=1e-2)  # it really was blurred
    assert np.array_equal(get("crypto00.R"), object_id) and np.array_equal(get("objectId"), object_id)
    passthrough = tmp_path / "pass.exr"
    assert main(["render", str(path), "-o", str(passthrough), *LENS_FLAGS, "--aovs", "passthrough"]) == 0
    (kept,) = read_parts(passthrough)
    assert np.allclose(
        kept.pixels[..., kept.channel_names.index("diffuse.G")], rgba[..., 1] * 0.5, rtol=1e-3, atol=1e-3
    )
