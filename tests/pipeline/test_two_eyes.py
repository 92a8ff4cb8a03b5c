"""Each view of a stereo frame through its own eye and prescription (--eye VIEW=..., --rx VIEW=...): the same
pixels as that view rendered alone with that eye, the pair accommodated together, a graph node per eye."""

from __future__ import annotations

import numpy as np
import OpenImageIO as oiio
import pytest

from rays_vfx.cli import main
from rays_vfx.pipeline.graph import load_graph
from tests.io.test_files_others_made import SAMPLES, _alone, _channels

STEREO = SAMPLES / "singlepart.0001.exr"  # views right (the default: bare channel names) and left
EYES = ["--fov-deg", "40", "--focus-distance-m", "2", "--depth-unit-m", "0.1", "--pupil-mm", "4"]
PAIR = ["--eye", "right=myope_3d", "--eye", "left=aberration_free", "--rx", "left=+1.50 DS"]


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pair")
    assert (
        main(
            [
                "render",
                str(STEREO),
                "-o",
                str(folder / "pair.exr"),
                *EYES,
                *PAIR,
                "-q",
                "--save-graph",
                str(folder / "pair.json"),
            ]
        )
        == 0
    )
    return folder


@pytest.mark.parametrize(
    ("prefix", "eye"), [("", ["--eye", "myope_3d"]), ("left.", ["--eye", "aberration_free", "--rx", "+1.50 DS"])]
)
def test_each_view_through_its_own_eye_equals_that_view_alone_with_that_eye(pair, tmp_path, prefix, eye):
    alone = _alone(tmp_path, STEREO, prefix)
    assert main(["render", str(alone), "-o", str(tmp_path / "alone.exr"), *EYES, *eye, "-q"]) == 0
    expected = _channels(tmp_path / "alone.exr", None, "RGBA")
    np.testing.assert_array_equal(_channels(pair / "pair.exr", None, "RGBA", prefix), expected)


def test_the_two_eyes_see_differently_and_the_header_says_which_saw_which(pair):
    right, left = (_channels(pair / "pair.exr", None, "RGBA", prefix) for prefix in ("", "left."))
    source_right, source_left = (_channels(STEREO, None, "RGBA", prefix) for prefix in ("", "left."))
    assert np.abs(right - source_right).mean() > 1.5 * np.abs(left - source_left).mean()  # −3 D sees 2 m blurred
    spec = oiio.ImageInput.open(str(pair / "pair.exr")).spec()
    assert "myope_3d" in spec.getattribute("rays:view:right")
    left_header = spec.getattribute("rays:view:left")
    assert "aberration_free" in left_header and "rx +1.50 DS at 12 mm" in left_header and "-1.53 DS" in left_header


def test_the_saved_graph_has_an_eye_node_per_view_and_renders_the_same_bytes(pair, tmp_path):
    graph = load_graph(pair / "pair.json")
    eyes = {name: node.params["view"] for name, node in graph.nodes.items() if graph.types[name] == "Eye"}
    assert sorted(eyes.values()) == ["", "left", "right"]
    assert main(["run", str(pair / "pair.json"), "--overwrite", "-q"]) == 0  # writes pair.exr again
    first = _channels(pair / "pair.exr", None, "RGBA", "left.")
    assert main(["render", str(STEREO), "-o", str(tmp_path / "again.exr"), *EYES, *PAIR, "-q"]) == 0
    np.testing.assert_array_equal(_channels(tmp_path / "again.exr", None, "RGBA", "left."), first)


def test_a_bare_eye_serves_the_views_not_named(tmp_path):
    bare = ["--eye", "myope_3d", "--rx", "left=-3.00 DS"]
    assert main(["render", str(STEREO), "-o", str(tmp_path / "bare.exr"), *EYES, *bare, "-q"]) == 0
    assert main(["render", str(STEREO), "-o", str(tmp_path / "one.exr"), *EYES, "--eye", "myope_3d", "-q"]) == 0
    np.testing.assert_array_equal(
        _channels(tmp_path / "bare.exr", None, "RGBA"), _channels(tmp_path / "one.exr", None, "RGBA")
    )
    corrected, naked = (_channels(tmp_path / name, None, "RGBA", "left.") for name in ("bare.exr", "one.exr"))
    assert not np.array_equal(corrected, naked)


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--eye", "middle=myope_3d", "--eye", "myope_3d"], "view(s) middle"),
        (["--eye", "left=myope_3d"], "no eye for this view (give --eye right=EYE"),
        (["--eye", "myope_3d", "--eye", "normal_mean"], "--eye: given twice for every view"),
        (["--eye", "left=myope_3d", "--eye", "left=normal_mean"], "--eye: given twice for view 'left'"),
        (["--rx", "left=-1.00 DS", "--focal-length-mm", "50", "--fstop", "2"], "--rx needs an eye"),
        (["--eye", "myope_3d", "--rx", "left=-1 x 90"], "--rx: '-1 x 90' is not a prescription"),
    ],
)
def test_per_view_mistakes_are_refused_by_name(tmp_path, capsys, flags, message):
    assert main(["render", str(STEREO), "-o", str(tmp_path / "x.exr"), *EYES, *flags]) == 2
    assert message in capsys.readouterr().err and not (tmp_path / "x.exr").exists()


def test_per_view_eyes_on_a_frame_without_views_are_refused(tmp_path, capsys):
    alone = _alone(tmp_path, STEREO, "")
    assert main(["render", str(alone), "-o", str(tmp_path / "x.exr"), *EYES, "--eye", "left=myope_3d"]) == 2
    assert "it has no views" in capsys.readouterr().err


def test_a_usd_shot_naming_two_eyes_gives_each_view_the_eye_of_its_side(tmp_path):
    import sys

    from tests.test_api import ROOT

    sys.path.insert(0, str(ROOT / "example_shots"))
    import make_example

    stage = make_example.monovision(tmp_path, 192, 108)  # right eye OD plano, left eye OS plano add +1.50
    assert main(["render", str(stage), "-o", str(tmp_path / "pair.exr"), "-q"]) == 0
    for view, prim in (("right", "/Eyes/Right"), ("left", "/Eyes/Left")):
        alone = tmp_path / f"{view}.exr"
        assert main(["render", str(stage), "-o", str(alone), "--eye-prim", prim, "--views", view, "-q"]) == 0
        prefix = "" if view == "right" else "left."
        np.testing.assert_array_equal(
            _channels(tmp_path / "pair.exr", None, "RGBA", prefix), _channels(alone, None, "RGBA", prefix)
        )
    spec = oiio.ImageInput.open(str(tmp_path / "pair.exr")).spec()
    assert "add +1.50" in spec.getattribute("rays:view:left") and "add" not in spec.getattribute("rays:view:right")


def test_a_stereo_rig_of_two_cameras_each_carrying_its_eye_and_prescription(tmp_path):
    from pxr import Sdf, Usd

    from rays_vfx.io.usd.author import author_camera

    stage = Usd.Stage.CreateNew(str(tmp_path / "rig.usda"))
    for name, side, rx in (("Left", "OS", "+1.50 DS"), ("Right", "OD", "-0.50 -0.75 x 90")):
        camera = author_camera(
            stage,
            f"/Rig/{name}",
            focal_length_mm=35,
            horizontal_aperture_mm=36,
            vertical_aperture_mm=27.4,
            f_number=0,
            focus_distance_m=2,
        )
        camera.ApplyAPI("RaysEyeAPI")
        camera.GetAttribute("rays:eye:preset").Set("aberration_free")
        camera.GetAttribute("rays:eye:pupilDiameterMm").Set(4.0)
        camera.GetAttribute("rays:eye:side").Set(side)
        camera.GetAttribute("rays:eye:rx").Set(rx)
        camera.GetAttribute("rays:eye:accommodationDiopters").Set(0.5)
    shot = stage.DefinePrim("/Shot", "Scope")
    shot.ApplyAPI("RaysShotAPI")
    shot.GetRelationship("rays:shot:camera").SetTargets([Sdf.Path("/Rig/Left"), Sdf.Path("/Rig/Right")])
    shot.GetAttribute("rays:shot:depthUnitM").Set(0.1)
    stage.GetRootLayer().Save()
    usd = ["--usd", str(tmp_path / "rig.usda"), "--frames", "1", "-q"]
    assert main(["render", str(STEREO), "-o", str(tmp_path / "pair.exr"), *usd]) == 0
    for view, prefix, prim in (("left", "left.", "/Rig/Left"), ("right", "", "/Rig/Right")):
        alone = ["--camera", prim, "--eye-prim", prim, "--views", view]
        assert main(["render", str(STEREO), "-o", str(tmp_path / f"{view}.exr"), *usd, *alone]) == 0
        np.testing.assert_array_equal(
            _channels(tmp_path / "pair.exr", None, "RGBA", prefix),
            _channels(tmp_path / f"{view}.exr", None, "RGBA", prefix),
        )
    spec = oiio.ImageInput.open(str(tmp_path / "pair.exr")).spec()
    assert "+1.50 DS" in spec.getattribute("rays:view:left") and "-0.75 x 90" in spec.getattribute("rays:view:right")
