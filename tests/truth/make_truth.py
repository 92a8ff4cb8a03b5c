"""Regenerate the ray-traced truth suite in ``tests/truth/data`` (an explicit opt-in, never run by the tests).

Needs a second Python with Blender as a module (``python3.11 -m venv /tmp/bpy && /tmp/bpy/bin/pip install
bpy==5.0.1``; bpy pins an older numpy, so it cannot share the project's environment):

    .venv/bin/python tests/truth/make_truth.py --bpy-python /tmp/bpy/bin/python [--width 320 --height 180]

It renders every scene of ``blender_scenes.py`` with Cycles (the classic two at --width × --height, the hard
ones at 480×270), packs the pinhole colour and depth into one ``<scene>.input.exr`` (R G B A half + Z float),
keeps the thin-lens truth and Blender's Defocus result as half RGB, packs each scene's per-object passes into
``<scene>.deep.exr`` (blender_deep.py), and records each scene's lens and Blender's PSNR against the truth in
``scenes.json``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from rays_vfx.io.exr import write_parts
from rays_vfx.io.quality import occlusion_edge_mask, psnr_srgb

DATA = Path(__file__).parent / "data"
EDGE_PX = 12


def _read(path: Path) -> np.ndarray:
    buf = oiio.ImageBuf(str(path))
    pixels = buf.get_pixels(oiio.FLOAT)
    if buf.has_error or pixels is None:
        raise SystemExit(f"{path}: {buf.geterror()}")
    return np.asarray(pixels, dtype=np.float32)


def _spec(width: int, height: int, names: tuple[str, ...], formats: tuple) -> oiio.ImageSpec:
    spec = oiio.ImageSpec(width, height, len(names), oiio.HALF)
    spec.channelnames = names
    spec.channelformats = formats
    spec.attribute("compression", "zip")
    return spec


def pack(raw: Path, out: Path, scene: str, meta: dict) -> dict:
    pinhole = _read(raw / f"{scene}.pinhole.exr")
    depth = _read(raw / f"{scene}.depth.exr")[..., 0]
    truth = _read(raw / f"{scene}.truth.exr")
    blender = _read(raw / f"{scene}.blender_defocus.exr")
    height, width = depth.shape
    rgbaz = np.concatenate([pinhole[..., :4], depth[..., None]], axis=-1)
    write_parts(
        out / f"{scene}.input.exr",
        [_spec(width, height, ("R", "G", "B", "A", "Z"), (oiio.HALF,) * 4 + (oiio.FLOAT,))],
        [rgbaz],
    )
    for name, image in (("truth", truth), ("blender_defocus", blender)):
        write_parts(
            out / f"{scene}.{name}.exr",
            [_spec(width, height, ("R", "G", "B"), (oiio.HALF,) * 3)],
            [image[..., :3]],
        )
    edges = occlusion_edge_mask(depth, within_px=EDGE_PX)
    meta = dict(meta)
    meta["blender_defocus_psnr_db"] = {
        "overall": round(psnr_srgb(blender, truth), 2),
        "edges": round(psnr_srgb(blender, truth, edges), 2),
    }
    return meta


def pack_rack(raw: Path, out: Path, meta: dict) -> dict:
    """The rack-focus truth: the pinhole passes as one Blender-style multilayer EXR (ViewLayer.Combined.RGBA +
    ViewLayer.Depth.Z, the naming a real Blender render uses), the truth frames, and Blender's USD export."""
    pinhole = _read(raw / "rack.pinhole.exr")
    depth = _read(raw / "rack.depth.exr")[..., 0]
    height, width = depth.shape
    names = tuple(f"ViewLayer.Combined.{c}" for c in "RGBA") + ("ViewLayer.Depth.Z",)
    write_parts(
        out / "rack.input.exr",
        [_spec(width, height, names, (oiio.HALF,) * 4 + (oiio.FLOAT,))],
        [np.concatenate([pinhole[..., :4], depth[..., None]], axis=-1)],
    )
    for frame in meta["frames"]:
        truth = _read(raw / f"rack.truth.{frame:04d}.exr")
        write_parts(
            out / f"rack.truth.{frame:04d}.exr",
            [_spec(width, height, ("R", "G", "B"), (oiio.HALF,) * 3)],
            [truth[..., :3]],
        )
    (out / "rack.usda").write_text((raw / "rack.usda").read_text())
    return meta


#: The hard scenes (thin lattice at large blur, HDR lights beside silhouettes, polygonal apertures, a floor at
#: every depth), rendered at 480×270 and also packed as deep input; the classic two are packed deep too.
HARD_SCENES = ("lattice", "silhouette", "fence", "textured_edge", "hidden_light")
HARD_SIZE = (480, 270)
DEEP_SCENES = ("occluder", "near_focus", *HARD_SCENES)


def pack_deep(bpy_python: str, raw: Path, out: Path, scene: str, size: tuple[int, int], samples: int) -> None:
    """``<scene>.deep.exr``: the scene rendered once per object (blender_deep.py), one sample per covering object
    per pixel (half RGBA, float Z), checked against the pinhole render of the whole scene."""
    from deep_check import write_deep_scene

    folder = raw / f"deep_{scene}"
    subprocess.run(
        [
            bpy_python,
            str(Path(__file__).parent / "blender_deep.py"),
            str(folder),
            "--scene",
            scene,
            "--width",
            str(size[0]),
            "--height",
            str(size[1]),
            "--samples",
            str(samples),
        ],
        check=True,
    )
    objects = json.loads((folder / "deep_scene.json").read_text())["objects"]
    composite = write_deep_scene(folder, len(objects), out / f"{scene}.deep.exr")
    agreement = psnr_srgb(composite, _read(folder / "pinhole.exr"))
    if agreement < 50:
        raise SystemExit(f"{scene}: the deep passes match the pinhole render to only {agreement:.1f} dB")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bpy-python", required=True, help="a Python interpreter with bpy==5.0.1")
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=180)
    parser.add_argument("--samples", type=int, default=4096)
    parser.add_argument("--out", type=Path, default=DATA, help="where to write (default tests/truth/data)")
    parser.add_argument("--rack-only", action="store_true", help="only (re)make the rack-focus truth")
    parser.add_argument("--hard-only", help="only (re)make these hard scenes (comma-separated), kept beside the rest")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    hard = args.hard_only.split(",") if args.hard_only else list(HARD_SCENES)
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp)
        made, rack = {}, None
        if not args.hard_only:
            scenes = "" if args.rack_only else ",".join(["occluder", "near_focus"])
            _render_scenes(args.bpy_python, raw, (args.width, args.height), args.samples, scenes, rack=True)
            made = json.loads((raw / "blender_scenes.json").read_text())
            rack = pack_rack(raw, args.out, made.pop("rack"))
        if not args.rack_only:
            _render_scenes(args.bpy_python, raw, HARD_SIZE, args.samples, ",".join(hard), rack=False)
            made |= json.loads((raw / "blender_scenes.json").read_text())
            for scene in DEEP_SCENES if not args.hard_only else hard:
                size = HARD_SIZE if scene in HARD_SCENES else (args.width, args.height)
                pack_deep(args.bpy_python, raw, args.out, scene, size, args.samples)
        kept = args.rack_only or args.hard_only
        packed = json.loads((args.out / "scenes.json").read_text()) if kept else {}
        packed |= {name: pack(raw, args.out, name, meta) for name, meta in made.items()}
    if rack is not None:
        (args.out / "rack.json").write_text(json.dumps(rack, indent=2) + "\n")
    (args.out / "scenes.json").write_text(json.dumps(packed, indent=2) + "\n")
    print(json.dumps(packed, indent=2))


def _render_scenes(bpy_python: str, raw: Path, size: tuple[int, int], samples: int, scenes: str, rack: bool) -> None:
    """blender_scenes.py for ``scenes`` (comma-separated; and the rack focus) into ``raw``."""
    command = [
        bpy_python,
        str(Path(__file__).parent / "blender_scenes.py"),
        str(raw),
        "--width",
        str(size[0]),
        "--height",
        str(size[1]),
        "--samples",
        str(samples),
        "--scenes",
        scenes,
    ]
    subprocess.run(command + (["--rack-focus"] if rack else []), check=True)


if __name__ == "__main__":
    main()
