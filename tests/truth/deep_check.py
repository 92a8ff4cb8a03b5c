"""Score rays_vfx's deep path against Cycles: pack blender_deep.py's per-object passes into a deep EXR and defocus
it with ``rays-vfx render``; the flat pinhole + depth frame is scored beside it. An explicit check, not a test:

    BPY_PYTHON tests/truth/blender_deep.py /tmp/deep --width 640 --height 360 --samples 2048
    .venv/bin/python tests/truth/deep_check.py /tmp/deep

Prints PSNR (sRGB-encoded, overall / within 12 px of occlusion edges) of the deep and flat renders against the
thin-lens truth, and of the deep image's own front-to-back composite against the pinhole render (how faithfully
the passes were packed).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import OpenEXR
from scipy import ndimage

from rays_vfx.cli import main as rays_vfx
from rays_vfx.io.exr import read_parts, write_rgba_z
from rays_vfx.io.quality import occlusion_edge_mask, psnr_srgb

#: Coverage below which an object contributes no sample to a pixel.
MIN_ALPHA = 1e-4


def _pixels(path: Path) -> np.ndarray:
    return read_parts(path)[0].pixels


def object_samples(raw: Path, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Object k's premultiplied RGBA (H, W, 4) and depth (H, W): where its anti-aliased edge covers a pixel whose
    centre it misses, the depth of its nearest hit pixel (0 where it covers nothing)."""
    rgba = _pixels(raw / f"object.{k}.color.exr")[..., :4]
    depth = _pixels(raw / f"object.{k}.depth.exr")[..., 0]
    hit = depth > 0
    covered = rgba[..., 3] > MIN_ALPHA
    if not hit.any():
        return rgba, np.zeros_like(depth)
    _, (rows, cols) = ndimage.distance_transform_edt(~hit, return_indices=True)
    return rgba, np.where(covered, depth[rows, cols], 0).astype(np.float32)


def write_deep_scene(raw: Path, count: int, out: Path) -> np.ndarray:
    """Pack the objects' passes into a deep scanline EXR (one sample per covering object per pixel); returns
    its front-to-back composite (H, W, 4)."""
    layers = [object_samples(raw, k) for k in range(count)]
    height, width = layers[0][1].shape
    rgba = np.stack([layer[0] for layer in layers])  # (K, H, W, 4)
    depth = np.stack([layer[1] for layer in layers])  # (K, H, W)
    present = (rgba[..., 3] > MIN_ALPHA) & (depth > 0)
    cells = {name: np.empty((height, width), dtype=object) for name in ("R", "G", "B", "A", "Z", "ZBack")}
    composite = np.zeros((height, width, 4), np.float32)
    for y in range(height):
        for x in range(width):
            ks = np.flatnonzero(present[:, y, x])
            ks = ks[np.argsort(depth[ks, y, x])]
            values = rgba[ks, y, x]
            for c, name in enumerate("RGBA"):
                cells[name][y, x] = np.ascontiguousarray(values[:, c], dtype=np.float16)
            cells["Z"][y, x] = depth[ks, y, x].astype(np.float32)
            cells["ZBack"][y, x] = depth[ks, y, x].astype(np.float32)
            transmit = 1.0
            for value in values:
                composite[y, x] += transmit * value
                transmit *= 1 - value[3]
    header = {"compression": OpenEXR.ZIPS_COMPRESSION, "type": OpenEXR.deepscanline}
    OpenEXR.File(header, cells).write(str(out))
    return composite


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("raw", type=Path, help="blender_deep.py's output folder")
    args = parser.parse_args()
    meta = json.loads((args.raw / "deep_scene.json").read_text())
    flags = {
        "--focal-length-mm": "focal_length_mm",
        "--fstop": "f_number",
        "--focus-distance-m": "focus_distance_m",
        "--sensor-width-mm": "sensor_width_mm",
    }
    flags |= {"--blades": "blades", "--blade-rotation-deg": "blade_rotation_deg"}
    lens = [item for flag, key in flags.items() if key in meta for item in (flag, str(meta[key]))]
    composite = write_deep_scene(args.raw, len(meta["objects"]), args.raw / "scene.deep.exr")
    pinhole = _pixels(args.raw / "pinhole.exr")[..., :4]
    depth = _pixels(args.raw / "depth.exr")[..., 0]
    write_rgba_z(args.raw / "scene.flat.exr", pinhole, np.where(depth > 0, depth, np.inf).astype(np.float32), {})
    for kind in ("deep", "flat"):
        assert (
            rays_vfx(
                [
                    "render",
                    str(args.raw / f"scene.{kind}.exr"),
                    "-o",
                    str(args.raw / f"out.{kind}.exr"),
                    "--overwrite",
                    *lens,
                ]
            )
            == 0
        )
    truth = _pixels(args.raw / "truth.exr")[..., :4]
    edges = occlusion_edge_mask(np.where(depth > 0, depth, np.inf), within_px=12)
    print(f"{meta['width']}x{meta['height']}, {meta['samples']} spp truth, objects: {', '.join(meta['objects'])}")
    print(f"deep composite against pinhole: {psnr_srgb(composite, pinhole):.1f} dB")
    for kind in ("deep", "flat"):
        ours = _pixels(args.raw / f"out.{kind}.exr")[..., :4]
        print(f"{kind}: {psnr_srgb(ours, truth):.2f} dB overall, {psnr_srgb(ours, truth, edges):.2f} dB at edges")


if __name__ == "__main__":
    main()
