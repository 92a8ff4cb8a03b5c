"""Traced visibility on every interface: the flag, the USD shot's attributes, a saved graph and the Python API give
the same frame, the header says how it was rendered, and what it cannot take is refused by name."""

import shutil
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from rays_vfx.cli import main
from rays_vfx.io.exr import read_parts

DEEP = Path(__file__).parents[1] / "truth" / "data" / "occluder.deep.exr"
FLAT = Path(__file__).parents[1] / "truth" / "data" / "occluder.input.exr"
LENS = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "3", "--sensor-width-mm", "36"]


def _pixels(path: Path) -> np.ndarray:
    return read_parts(path)[0].pixels


def _header(path: Path, key: str):
    inp = oiio.ImageInput.open(str(path))
    try:
        return inp.spec().getattribute(key)
    finally:
        inp.close()


@pytest.fixture(scope="module")
def traced_frame(tmp_path_factory):
    folder = tmp_path_factory.mktemp("traced")
    out = folder / "traced.exr"
    assert (
        main(
            [
                "render",
                str(DEEP),
                "-o",
                str(out),
                *LENS,
                "--visibility",
                "traced",
                "--trace-rays",
                "64",
                "--save-graph",
                str(folder / "graph.json"),
                "-q",
            ]
        )
        == 0
    )
    return folder, out


def test_the_flag_traces_and_the_header_says_so(traced_frame, tmp_path):
    folder, out = traced_frame
    assert _header(out, "rays:visibility") == "traced" and _header(out, "rays:traceRays") == "64"
    fast = tmp_path / "fast.exr"
    assert main(["render", str(DEEP), "-o", str(fast), *LENS, "-q"]) == 0
    assert _header(fast, "rays:visibility") is None
    assert not np.array_equal(_pixels(out), _pixels(fast))


def test_a_saved_graph_and_the_python_api_give_the_same_frame(traced_frame, tmp_path):
    import rays_vfx
    from rays_vfx.io.deep import read_deep

    folder, out = traced_frame
    again = tmp_path / "again.exr"
    graph = (folder / "graph.json").read_text().replace(str(out), str(again))
    (tmp_path / "graph.json").write_text(graph)
    assert main(["run", str(tmp_path / "graph.json"), "-q"]) == 0
    np.testing.assert_array_equal(_pixels(again), _pixels(out))
    arrays = rays_vfx.defocus(
        read_deep(DEEP),
        focal_length_mm=50,
        fstop=1.4,
        focus_distance_m=3,
        sensor_width_mm=36,
        visibility="traced",
        trace_rays=64,
    )
    np.testing.assert_allclose(arrays, _pixels(out)[..., :4], rtol=1e-3, atol=2e-3)  # (the file is half floats)


def test_a_usd_shot_asks_for_traced_visibility_and_a_flag_still_wins(tmp_path):
    from pxr import Usd

    from tests.conftest import shot_stage

    plain = Usd.Stage.Open(str(shot_stage(tmp_path / "plain.usda", {})))
    assert plain.GetPrimAtPath("/Shot").GetAttribute("rays:shot:visibility").Get() == "fast"  # the declared default
    shot_stage(tmp_path / "shot.usda", {"rays:shot:visibility": "traced", "rays:shot:traceRays": 64})
    usd = ["--usd", str(tmp_path / "shot.usda"), "--frames", "1", "-q"]
    assert main(["render", str(DEEP), "-o", str(tmp_path / "shot.exr"), *usd]) == 0
    assert _header(tmp_path / "shot.exr", "rays:traceRays") == "64"
    flags = ["--visibility", "traced", "--trace-rays", "64"]
    assert main(["render", str(DEEP), "-o", str(tmp_path / "flags.exr"), *usd, *flags]) == 0
    np.testing.assert_array_equal(_pixels(tmp_path / "shot.exr"), _pixels(tmp_path / "flags.exr"))
    assert main(["render", str(DEEP), "-o", str(tmp_path / "flag.exr"), *usd, "--visibility", "fast"]) == 0
    assert _header(tmp_path / "flag.exr", "rays:visibility") is None
    few = shot_stage(tmp_path / "few.usda", {"rays:shot:visibility": "traced", "rays:shot:traceRays": 4})
    assert main(["render", str(DEEP), "-o", str(tmp_path / "bad.exr"), "--usd", str(few), "--frames", "1"]) == 2


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        ([], "flat plate"),
        (["--holdout", str(DEEP)], "holdout"),
        (["--trace-rays", "8"], "--trace-rays"),
        (["--visibility", "exact"], "--visibility"),
    ],
    ids=["flat", "holdout", "few-rays", "unknown"],
)
def test_what_traced_visibility_cannot_take_is_refused_by_name(tmp_path, capsys, extra, named):
    source = FLAT if named == "flat plate" else DEEP
    visibility = [] if "--visibility" in extra else ["--visibility", "traced"]
    shutil.copy(source, tmp_path / source.name)
    before = (tmp_path / source.name).read_bytes()
    code = main(["render", str(tmp_path / source.name), "-o", str(tmp_path / "out.exr"), *LENS, *visibility, *extra])
    assert code == 2
    message = capsys.readouterr().err.strip().splitlines()[-1]
    assert named in message, message
    assert not (tmp_path / "out.exr").exists() and (tmp_path / source.name).read_bytes() == before
