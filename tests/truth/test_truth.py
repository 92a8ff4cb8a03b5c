"""rays_vfx against ray-traced truth (Cycles thin-lens depth of field; see make_truth.py), and against the peer:
Blender's compositor Defocus node on the same pinhole inputs. PSNR on sRGB-encoded values, overall and within
12 px of occlusion edges."""

import json
from pathlib import Path

import numpy as np
import pytest

from rays_vfx.io.exr import read_parts
from rays_vfx.io.flat import read_flat
from rays_vfx.optics.lens import ThinLens
from rays_vfx.pipeline.frame import DepthOptions, PlaneOptions, frame_bank, frame_depth_m
from rays_vfx.quality import occlusion_edge_mask, psnr_srgb
from rays_vfx.render.composite import RenderSettings, defocus

DATA = Path(__file__).parent / "data"
SCENES = json.loads((DATA / "scenes.json").read_text())
#: PSNR floors (dB, overall / edges) per scene: measured 2026-12-13 (occluder 43.1 / 39.9, near_focus
#: 46.1 / 43.4; Blender's Defocus 34.6 / 30.6 and 42.0 / 41.2) less 1 dB.
FLOORS_DB = {"occluder": (42.1, 38.9), "near_focus": (45.1, 42.4)}
#: How far ahead of Blender's Defocus node rays_vfx must stay (dB), overall and at edges.
LEAD_OVER_BLENDER_DB = {"occluder": (3.0, 3.0), "near_focus": (1.0, 1.0)}


def _image(path: Path) -> np.ndarray:
    return read_parts(path)[0].pixels


@pytest.mark.parametrize("scene", sorted(SCENES))
def test_beats_blender_defocus_against_cycles_truth(scene):
    meta = SCENES[scene]
    lens = ThinLens(meta["focal_length_mm"], meta["f_number"], meta["focus_distance_m"], meta["sensor_width_mm"])
    frame = read_flat(DATA / f"{scene}.input.exr")
    depth = frame_depth_m(frame, lens, DepthOptions())
    bank = frame_bank(lens, depth, frame.rgba[..., 3], PlaneOptions())
    ours = defocus(frame.rgba, depth, bank, RenderSettings())
    truth = _image(DATA / f"{scene}.truth.exr")
    blender = _image(DATA / f"{scene}.blender_defocus.exr")
    edges = occlusion_edge_mask(depth, within_px=12)
    assert 0.05 < edges.mean() < 0.6  # the edge region is a real part of the frame
    scores = (psnr_srgb(ours, truth), psnr_srgb(ours, truth, edges))
    peer = (psnr_srgb(blender, truth), psnr_srgb(blender, truth, edges))
    assert peer == pytest.approx(tuple(meta["blender_defocus_psnr_db"].values()), abs=0.05)
    floors, lead = FLOORS_DB[scene], LEAD_OVER_BLENDER_DB[scene]
    assert scores[0] >= floors[0] and scores[1] >= floors[1], scores
    assert scores[0] >= peer[0] + lead[0] and scores[1] >= peer[1] + lead[1], (scores, peer)


RACK = json.loads((DATA / "rack.json").read_text())
#: Rack-focus floors (dB, overall / edges): measured 2026-12-13 at frames 1/24/48 (43.1/40.2, 43.3/40.5, 43.1/39.9)
#: less 1 dB; the issue's bar is 34 dB.
RACK_FLOORS_DB = (42.0, 38.8)


def test_rack_focus_from_blenders_own_usd_export(tmp_path):
    """A real DCC export: Blender 5.0.1's USD exporter (metre stage, focalLength 0.5, Bezier-eased focusDistance
    samples) driving a still Blender-style multilayer EXR, against Cycles at the start, middle and end."""
    from rays_vfx.cli import main
    from rays_vfx.io.values import depth_to_metres

    frames = ",".join(str(f) for f in RACK["frames"])
    out = tmp_path / "rack.####.exr"
    assert main(["render", "--usd", str(DATA / "rack.usda"), str(DATA / "rack.input.exr"), "-o", str(out),
                 "--frames", frames]) == 0  # fmt: skip
    still = read_flat(DATA / "rack.input.exr")
    assert still.layout.depth.name == "ViewLayer.Depth.Z"
    edges = occlusion_edge_mask(depth_to_metres(still.depth_raw, still.rgba[..., 3], unit_m=1, path=still.path))
    for frame in RACK["frames"]:
        ours = read_flat(tmp_path / f"rack.{frame:04d}.exr")
        truth = _image(DATA / f"rack.truth.{frame:04d}.exr")
        scores = (psnr_srgb(ours.rgba, truth), psnr_srgb(ours.rgba, truth, edges))
        assert scores[0] >= RACK_FLOORS_DB[0] and scores[1] >= RACK_FLOORS_DB[1], (frame, scores)
        assert psnr_srgb(still.rgba, truth) < scores[0] - 10  # the focus really moved the blur
