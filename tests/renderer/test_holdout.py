"""Deep holdouts: what lies behind a held-out element is removed where the element covers the pixel, pixel-sharp
however wide the blur; what lies in front, blurred over its silhouette, stays; a holdout behind everything
changes nothing. For flat and deep plates alike."""

import numpy as np
import pytest

from rays_vfx.dpsf.bank import uniform_planes
from rays_vfx.dpsf.thin_lens import plane_step_diopters, thin_lens_bank
from rays_vfx.io.deep import DeepFrame
from rays_vfx.optics.lens import ThinLens
from rays_vfx.renderer.composite import defocus
from rays_vfx.renderer.deep import defocus_deep
from rays_vfx.renderer.holdout import holdout_from_samples, transmittance

H, W = 96, 128
LENS = ThinLens(50.0, 1.4, 2.0, 36.0)


def _bank(near_m: float, far_m: float):
    step = plane_step_diopters(LENS, W, 1.5)
    planes = uniform_planes(1 / far_m, 1 / near_m, step, anchor_diopters=LENS.focus_diopters, max_planes=256)
    return thin_lens_bank(LENS, W, planes)


def _plate() -> tuple[np.ndarray, np.ndarray]:
    """A textured far wall (6 m, blurred 3 px) with a bright bar in front (0.5 m, blurred 5 px) right of the
    card's place."""
    rng = np.random.default_rng(3)
    rgba = np.ones((H, W, 4), np.float32)
    rgba[..., :3] = 0.2 + 0.6 * rng.random((H, W, 3), dtype=np.float32)
    depth = np.full((H, W), 6.0, np.float32)
    rgba[:, 52:58, :3] = (2.0, 0.1, 0.1)
    depth[:, 52:58] = 0.5
    return rgba, depth


def _card(depth_m: float, alpha: float = 1.0, box=(slice(30, 70), slice(20, 50))):
    rows, cols = box
    yy, xx = np.mgrid[rows, cols]
    pixel = (yy * W + xx).ravel()
    n = pixel.size
    return holdout_from_samples(
        pixel, np.full(n, alpha, np.float32), np.full(n, depth_m, np.float32), np.full(n, depth_m, np.float32), H, W
    )


def _deep(rgba, depth) -> DeepFrame:
    from pathlib import Path

    n = H * W
    return DeepFrame(Path("plate.exr"), H, W, np.arange(n), rgba.reshape(n, 4), depth.ravel(), depth.ravel())


@pytest.fixture(params=["flat", "deep"])
def render(request):
    rgba, depth = _plate()
    bank = _bank(0.5, 6.0)
    if request.param == "flat":
        return lambda holdout=None: defocus(rgba, depth, bank, holdout=holdout)
    plate = _deep(rgba, depth)
    return lambda holdout=None: defocus_deep(plate, bank, holdout=holdout)


def test_a_card_between_the_layers_cuts_the_wall_sharply_and_leaves_the_bar(render):
    plain, held = render(), render(_card(2.0))
    assert np.abs(held[32:68, 22:45, :3]).max() < 1e-4  # the wall behind the card: gone
    np.testing.assert_allclose(held[:, 100:], plain[:, 100:], atol=1e-5)  # far from the card: unchanged
    assert np.abs(held[50, 19] - plain[50, 19]).max() < 1e-5  # one pixel outside the card: unchanged
    assert held[50, 20, 3] < 1e-4 and held[50, 19, 3] > 0.99  # a one-pixel edge in the coverage
    # the bar's blurred light (0.5 m, in front of the card) still spreads over the card's right edge, alone
    edge = held[50, 46:50]
    np.testing.assert_allclose(edge[:, :3], edge[:, 3:] * (2.0, 0.1, 0.1), rtol=1e-3, atol=1e-6)
    assert edge[-1, 3] > 0.1 and plain[50, 49, 1] > 0.15  # (the wall showed there before)


def test_a_holdout_behind_everything_changes_nothing(render):
    np.testing.assert_allclose(render(_card(10.0)), render(), atol=1e-6)


def test_a_half_transparent_card_in_front_of_everything_halves_the_frame(render):
    plain, held = render(), render(_card(0.3, alpha=0.5))
    np.testing.assert_allclose(held[32:68, 22:48], 0.5 * plain[32:68, 22:48], rtol=1e-4, atol=1e-6)


def test_a_volume_holds_out_by_the_share_in_front_of_each_depth():
    pixel = np.array([0])
    holdout = holdout_from_samples(
        pixel, np.array([0.75], np.float32), np.array([1.0], np.float32), np.array([3.0], np.float32), 1, 1
    )
    whole = (slice(0, 1), slice(0, 1))
    assert transmittance(holdout, 0.9, whole)[0, 0] == 1.0
    assert transmittance(holdout, 2.0, whole)[0, 0] == pytest.approx(0.25**0.5, rel=1e-6)  # half of it in front
    assert transmittance(holdout, 5.0, whole)[0, 0] == pytest.approx(0.25, rel=1e-6)


def test_the_command_line_holds_out_a_deep_element_and_records_it(tmp_path, capsys):
    from rays_vfx.cli import main
    from rays_vfx.io.deep import write_deep
    from rays_vfx.io.exr import read_parts, write_rgba_z
    from rays_vfx.pipeline.graph import load_graph

    rgba, depth = _plate()
    write_rgba_z(tmp_path / "plate.exr", rgba, depth, {})
    element = [[] for _ in range(H * W)]
    for y in range(30, 70):
        for x in range(20, 50):
            element[y * W + x] = [(0.0, 0.0, 0.0, 1.0, 2.0, 2.0)]
    write_deep(tmp_path / "element.exr", H, W, element)
    lens = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "2", "--sensor-width-mm", "36"]
    common = ["render", str(tmp_path / "plate.exr"), *lens, "-q"]
    assert main([*common, "-o", str(tmp_path / "plain.exr")]) == 0
    held = [*common, "-o", str(tmp_path / "held.exr"), "--holdout", str(tmp_path / "element.exr")]
    assert main([*held, "--save-graph", str(tmp_path / "graph.json")]) == 0
    (plain,), (out,) = read_parts(tmp_path / "plain.exr"), read_parts(tmp_path / "held.exr")
    assert np.abs(out.pixels[32:68, 22:45, :4]).max() < 1e-3  # half-float output
    np.testing.assert_array_equal(out.pixels[:, 100:], plain.pixels[:, 100:])
    assert out.spec.getattribute("rays:holdout") == str(tmp_path / "element.exr")
    assert load_graph(tmp_path / "graph.json").wiring["defocus"]["holdout"] == "holdout"
    write_deep(tmp_path / "small.exr", 10, 10, [[(0.0, 0.0, 0.0, 1.0, 2.0, 2.0)]] * 100)
    capsys.readouterr()
    wrong = [*common, "-o", str(tmp_path / "wrong.exr"), "--holdout", str(tmp_path / "small.exr")]
    assert main(wrong) != 0
    assert "--holdout" in capsys.readouterr().err and not (tmp_path / "wrong.exr").exists()


def test_a_graph_refuses_an_input_its_node_does_not_take():
    from rays_vfx.errors import InputError
    from rays_vfx.pipeline.graph import build_graph

    spec = {
        "read": {"type": "Read", "params": {"path": "in.exr"}},
        "colour": {"type": "ColorTransform", "inputs": {"plate": "read", "holdout": "read"}},
    }
    with pytest.raises(InputError, match="has no input"):
        build_graph(spec, ["colour"])


def test_an_element_out_of_frame_holds_out_nothing_and_an_empty_plate_is_refused(tmp_path, capsys):
    from rays_vfx.cli import main
    from rays_vfx.io.deep import write_deep
    from rays_vfx.io.exr import read_parts, write_rgba_z

    rgba, depth = _plate()
    write_rgba_z(tmp_path / "plate.exr", rgba, depth, {})
    write_deep(tmp_path / "gone.exr", H, W, [[]] * (H * W))  # the element has left the frame: no samples
    lens = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "2", "-q"]
    assert main(["render", str(tmp_path / "plate.exr"), "-o", str(tmp_path / "plain.exr"), *lens]) == 0
    assert (
        main(
            [
                "render",
                str(tmp_path / "plate.exr"),
                "-o",
                str(tmp_path / "held.exr"),
                *lens,
                "--holdout",
                str(tmp_path / "gone.exr"),
            ]
        )
        == 0
    )
    (plain,), (held,) = read_parts(tmp_path / "plain.exr"), read_parts(tmp_path / "held.exr")
    np.testing.assert_array_equal(held.pixels, plain.pixels)
    capsys.readouterr()
    assert main(["render", str(tmp_path / "gone.exr"), "-o", str(tmp_path / "none.exr"), *lens]) != 0
    assert "gone.exr: deep image has no samples" in capsys.readouterr().err
    assert main(["info", str(tmp_path / "gone.exr")]) == 0
