"""The public Python API (rays_vfx.defocus, rays_vfx.render and the names beside them): the same pixels as the
command line to the bit, the flags' own checks under the keywords' names, nothing changed in the host process,
and the README's examples run as written."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

import rays_vfx
from rays_vfx.cli import main
from rays_vfx.io.deep import read_deep, write_deep
from rays_vfx.io.exr import read_parts, write_rgba_z
from tests.conftest import camera_stage

ROOT = Path(__file__).resolve().parents[1]
H, W = 90, 140
LENS = {"focal_length_mm": 50.0, "fstop": 1.4, "focus_distance_m": 2.0, "sensor_width_mm": 36.0, "blades": 6}


def _flags(keywords: dict) -> list[str]:
    """The command line's flags for API keywords (the naming rule the API documents)."""
    out = []
    for key, value in keywords.items():
        out += [f"--{key.replace('_', '-')}"] + ([] if value is True else [str(value)])
    return out


def _frame() -> tuple[np.ndarray, np.ndarray]:
    """A textured card at 1.2 m over a textured wall at 6 m, an HDR light, an AOV with a NaN and an ID channel."""
    rng = np.random.default_rng(7)
    rgba = np.ones((H, W, 6), np.float32)
    rgba[..., :3] = rng.random((H, W, 3), dtype=np.float32)
    rgba[40:44, 100:104, :3] = 80.0
    rgba[..., 4] = rng.random((H, W), dtype=np.float32)
    rgba[5, 7, 4] = np.nan
    rgba[..., 5] = np.arange(W, dtype=np.float32)[None, :] % 7
    depth = np.full((H, W), 6.0, np.float32)
    depth[20:70, 30:80] = 1.2
    return rgba, depth


def _write(path: Path, rgba: np.ndarray, depth: np.ndarray, names: tuple[str, ...]) -> Path:
    """A float EXR with the channels ``names`` (Z after the colour), as a host would write the arrays."""
    spec = oiio.ImageSpec(W, H, len(names), "float")
    spec.channelnames = names
    colour = 4 if "A" in names else 3
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    assert out.write_image(np.concatenate([rgba[..., :colour], depth[..., None], rgba[..., colour:]], axis=-1))
    assert out.close()
    return path


def _cli_pixels(tmp_path: Path, source: Path, keywords: dict, *extra: str, names: tuple[str, ...] = ()) -> np.ndarray:
    """The command line's output of ``source``: its channels ``names`` in that order (default: all, as stored)."""
    target = tmp_path / f"cli_{source.stem}.exr"
    assert main(["render", str(source), "-o", str(target), "-q", *_flags(keywords), *extra]) == 0
    (part,) = read_parts(target)
    order = [part.channel_names.index(n) for n in names] if names else list(range(len(part.channel_names)))
    return part.pixels[..., order]


def test_an_array_through_a_lens_is_the_command_line_to_the_bit(tmp_path):
    rgba, depth = _frame()
    names = ("R", "G", "B", "A", "Z", "diffuse.R", "object_id")
    source = _write(tmp_path / "plate.exr", rgba, depth, names)
    out = rays_vfx.defocus(rgba, depth, aov_names=["diffuse.R", "object_id"], **LENS)
    expected = _cli_pixels(tmp_path, source, LENS, names=tuple(n for n in names if n != "Z"))
    assert out.dtype == np.float32 and out.shape == rgba.shape
    np.testing.assert_array_equal(out, expected)
    assert np.isfinite(out).all() and out[5, 7, 4] != 0  # the NaN AOV value was blurred as 0, like the file's
    np.testing.assert_array_equal(out[..., 5], rgba[..., 5])  # an ID passes through
    assert np.abs(out[..., :3] - rgba[..., :3]).max() > 1  # and the blur is real: the light spread


def test_an_eye_with_ray_distance_in_centimetres_is_the_command_line_to_the_bit(tmp_path):
    rgba, depth = _frame()
    source = _write(tmp_path / "rgb.exr", rgba[..., :3], depth * 100, ("R", "G", "B", "Z"))
    eye = {
        "eye": "myope_3d",
        "pupil_mm": 5.0,
        "fov_deg": 40.0,
        "focus_distance_m": 0.8,
        "depth_kind": "distance",
        "depth_unit_m": 0.01,
        "method": "wave",
        "wavelengths_nm": "550",
    }
    out = rays_vfx.defocus(rgba[..., :3], depth * 100, **eye)
    np.testing.assert_array_equal(out, _cli_pixels(tmp_path, source, eye, names=("R", "G", "B")))
    assert out.shape == (H, W, 3)


def test_a_deep_frame_and_a_holdout_are_the_command_line_to_the_bit(tmp_path):
    samples = [[(0.2, 0.3, 0.4, 1.0, 6.0, 6.0)] for _ in range(H * W)]
    for y in range(20, 60):
        for x in range(30, 70):
            samples[y * W + x] = [(0.5, 0.4, 0.1, 0.5, 1.2, 1.3), (0.2, 0.3, 0.4, 1.0, 6.0, 6.0)]
    write_deep(tmp_path / "deep.exr", H, W, samples, data_origin_px=(0, 0))
    deep = read_deep(tmp_path / "deep.exr")
    out = rays_vfx.defocus(deep, **LENS)  # float; the file's flat output is half
    np.testing.assert_array_equal(
        out.astype(np.float16).astype(np.float32),
        _cli_pixels(tmp_path, tmp_path / "deep.exr", LENS, names=("R", "G", "B", "A")),
    )

    rgba, depth = _frame()
    plate = _write(tmp_path / "plate.exr", rgba[..., :4], depth, ("R", "G", "B", "A", "Z"))
    alpha = np.zeros((H, W), np.float32)
    alpha[10:50, 90:120] = 1.0
    element = np.zeros((H, W, 4), np.float32)
    element[..., 3] = alpha
    write_rgba_z(tmp_path / "element.exr", element, np.where(alpha > 0, 3.0, np.inf).astype(np.float32), {})
    held = rays_vfx.defocus(rgba[..., :4], depth, holdout=(element, np.where(alpha > 0, 3.0, np.inf)), **LENS)
    cli = _cli_pixels(tmp_path, plate, LENS, "--holdout", str(tmp_path / "element.exr"), names=("R", "G", "B", "A"))
    np.testing.assert_array_equal(held, cli)
    assert np.abs(held[15:45, 95:115, :3]).max() < 1e-6  # the wall behind the element is held out


def test_a_usd_shot_renders_and_reports(tmp_path):

    rgba, depth = _frame()
    source = _write(tmp_path / "plate.exr", rgba[..., :4], depth, ("R", "G", "B", "A", "Z"))
    stage = camera_stage(
        tmp_path / "rack.usda",
        prim_path="/World/Cam",
        focal_length_mm=50.0,
        horizontal_aperture_mm=36.0,
        vertical_aperture_mm=20.25,
        f_number=1.4,
        focus_distance_m={1: 1.2, 3: 6.0},
    )
    stage.GetRootLayer().Save()
    seen = []
    report = rays_vfx.render(
        source,
        tmp_path / "out.####.exr",
        frames=[1, 2, 3],
        usd=tmp_path / "rack.usda",
        camera="/World/Cam",
        progress=lambda *a: seen.append(a),
    )
    assert [f[2:] for f in seen] == [(1, "rendered"), (2, "rendered"), (3, "rendered")] and seen[-1][:2] == (3, 3)
    assert report.written == [tmp_path / f"out.000{f}.exr" for f in (1, 2, 3)] and report.banks_built >= 1
    again = rays_vfx.render(source, tmp_path / "out.####.exr", frames="1-3", usd=tmp_path / "rack.usda")
    assert again.written == [] and {s for _, s in again.frames.values()} == {"up to date"}
    at_two = rays_vfx.defocus(rgba[..., :4], depth, usd=tmp_path / "rack.usda", frame=2)
    np.testing.assert_array_equal(at_two, read_parts(tmp_path / "out.0002.exr")[0].pixels[..., :4])


@pytest.mark.parametrize(
    ("keywords", "flags"),
    [
        ({"fstop": 0.1}, ["--fstop", "0.1"]),
        ({"blades": 2}, ["--blades", "2"]),
        ({"focus_distance_m": float("nan")}, ["--focus-distance-m", "nan"]),
        ({"depth_kind": "log"}, ["--depth-kind", "log"]),
        ({"aovs": "blur"}, ["--aovs", "blur"]),
        ({"no_fill": "yes"}, None),
        ({"eye": "myope_3d"}, ["--eye", "myope_3d"]),  # no field of view
    ],
)
def test_a_bad_value_raises_the_flags_error_under_its_keyword(tmp_path, capsys, keywords, flags):
    rgba, depth = _frame()
    (keyword,) = keywords
    with pytest.raises(rays_vfx.InputError) as raised:
        rays_vfx.defocus(rgba[..., :4], depth, **(dict(LENS) | keywords))
    message = str(raised.value)
    if flags is None:  # a switch: no text to compare with
        assert message.startswith(f"{keyword}: expected true or false")
        return
    source = _write(tmp_path / "plate.exr", rgba[..., :4], depth, ("R", "G", "B", "A", "Z"))
    lens = _flags({k: v for k, v in LENS.items() if k not in keywords})
    code = main(["render", str(source), "-o", str(tmp_path / "o.exr"), *lens, *flags])
    error = capsys.readouterr().err.strip()
    assert code == 2 == raised.value.exit_code
    flag_text = re.sub(r"^rays-vfx: error: (render: )?(argument )?", "", error)
    assert message.replace(keyword, flags[0], 1).replace("'", "") in flag_text.replace("'", "") or (
        keyword == "eye" and "fov" in message and "fov" in error
    )


def test_a_keyword_that_is_no_flag_is_refused_by_name():
    rgba, depth = _frame()
    with pytest.raises(rays_vfx.InputError, match=r"^f_stop: no such keyword; the keywords are .*\bfstop\b"):
        rays_vfx.defocus(rgba[..., :4], depth, f_stop=2)
    with pytest.raises(rays_vfx.InputError, match="^frames: applies to files"):
        rays_vfx.defocus(rgba[..., :4], depth, frames="1-2", **LENS)
    with pytest.raises(rays_vfx.InputError, match=r"^depth: expected \(H, W\)"):
        rays_vfx.defocus(rgba[..., :4], depth[:10], **LENS)
    with pytest.raises(rays_vfx.MissingFileError, match="nothere"):
        rays_vfx.render("nothere.####.exr", "out.####.exr", frames="1-3", **LENS)


#: Run in a fresh interpreter, as a host would: the state a host owns, before and after the API's calls.
HOST = """
import logging, os, signal, sys, threading
import numpy as np, OpenImageIO as oiio, cv2, numba
import rays_vfx

def state():
    return {
        "signals": {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)},
        "mask": signal.pthread_sigmask(signal.SIG_BLOCK, []),
        "environment": dict(os.environ),
        "numba threads": numba.get_num_threads(),
        "cv2 threads": cv2.getNumThreads(),
        "oiio": [oiio.get_int_attribute(k) for k in ("limits:channels", "limits:resolution", "threads",
                                                      "try_all_readers")],
        "recursion": sys.getrecursionlimit(),
        "hooks": (sys.excepthook, threading.excepthook),
        "logging": (logging.getLogger().level, list(logging.getLogger().handlers)),
    }

before = state()
rgba = np.ones((64, 96, 4), np.float32)
depth = np.full((64, 96), 5.0, np.float32)
depth[:, :40] = 1.0
lens = dict(focal_length_mm=50, fstop=1.4, focus_distance_m=2, sensor_width_mm=36)
rays_vfx.defocus(rgba, depth, **lens)
rays_vfx.render(sys.argv[1], sys.argv[2], **lens)
try:
    rays_vfx.defocus(rgba, depth, **(lens | {"fstop": -1}))
except rays_vfx.InputError:
    pass
after = state()
assert after == before, {k: (before[k], after[k]) for k in before if before[k] != after[k]}
sys.stdout.write("same")
"""


def test_the_api_changes_nothing_in_the_host_and_prints_nothing(tmp_path):
    rgba, depth = _frame()
    source = _write(tmp_path / "p.exr", rgba[..., :4], depth, ("R", "G", "B", "A", "Z"))
    done = subprocess.run(
        [sys.executable, "-c", HOST, str(source), str(tmp_path / "o.exr")],
        capture_output=True,
        text=True,
        env=os.environ | {"RAYS_COMPILE_AHEAD": "0"},
    )
    assert (done.returncode, done.stdout, done.stderr) == (0, "same", "")
    assert (tmp_path / "o.exr").is_file()


def test_importing_the_package_loads_nothing_heavy():
    heavy = "('numpy', 'numba', 'OpenImageIO', 'pxr', 'dask')"
    code = f"import sys, rays_vfx; print(sorted(m for m in {heavy} if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


#: The public surface: a change to it is a change to the API, made on purpose here.
SURFACE = [
    "__version__",
    "defocus",
    "render",
    "make_optics",
    "build_bank",
    "run_graph",
    "RenderReport",
    "ThinLens",
    "RealLens",
    "Eye",
    "EyeView",
    "DpsfBank",
    "FieldBank",
    "save_bank",
    "load_bank",
    "DeepFrame",
    "read_deep",
    "Graph",
    "build_graph",
    "load_graph",
    "RaysError",
    "InputError",
    "MissingFileError",
    "OutputError",
    "ServiceError",
    "NumericalError",
]


def test_the_public_surface_is_what_it_says():
    assert rays_vfx.__all__ == SURFACE == ["__version__", *rays_vfx._PUBLIC]
    for name in SURFACE:
        assert getattr(rays_vfx, name) is not None
        if callable(getattr(rays_vfx, name)) and name not in ("__version__",):
            assert getattr(rays_vfx, name).__doc__, name
    assert callable(rays_vfx.render) and not isinstance(rays_vfx.render, type(rays_vfx))  # not the renderer package
    assert (Path(rays_vfx.__file__).parent / "py.typed").is_file()
    with pytest.raises(AttributeError):
        rays_vfx.nothing_here  # noqa: B018


def test_optics_and_banks_from_keywords_save_and_load(tmp_path):
    lens = rays_vfx.make_optics(**LENS)
    assert isinstance(lens, rays_vfx.ThinLens | rays_vfx.RealLens) and lens.f_number == 1.4
    eye = rays_vfx.make_optics(eye="normal_mean", fov_deg=40, focus_distance_m=2, pupil_mm=4)
    assert isinstance(eye, rays_vfx.EyeView) and eye.eye.pupil_diameter_mm == 4
    _, depth = _frame()
    bank = rays_vfx.build_bank(lens, depth)
    rays_vfx.save_bank(bank, tmp_path / "bank.exr")
    loaded = rays_vfx.load_bank(tmp_path / "bank.exr")
    np.testing.assert_allclose(loaded.diopters, bank.diopters)
    assert len(loaded.kernels) == len(bank.kernels)
    for ours, theirs in zip(bank.kernels, loaded.kernels, strict=True):
        np.testing.assert_allclose(theirs, ours, atol=1e-6)


def _readme_examples() -> list[str]:
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Python\n", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```python\n(.*?)```", section, re.S)


def test_the_readme_python_examples_run(tmp_path, monkeypatch):
    examples = _readme_examples()
    assert len(examples) >= 3
    shutil.copytree(ROOT / "example_shots" / "room", tmp_path / "example_shots" / "room")
    sys.path.insert(0, str(ROOT / "example_shots"))
    import make_example

    make_example.monovision(tmp_path / "example_shots")  # what ./run_example.sh makes first
    monkeypatch.chdir(tmp_path)
    for example in examples:
        exec(compile(example, "README.md", "exec"), {})  # noqa: S102
    assert (tmp_path / "renders" / "python" / "keratoconus.exr").is_file()
    assert (tmp_path / "renders" / "python" / "monovision.exr").is_file()
