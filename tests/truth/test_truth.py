"""rays_vfx against ray-traced truth (Cycles thin-lens depth of field; see make_truth.py), and against the peer:
Blender's compositor Defocus node on the same pinhole inputs. PSNR on sRGB-encoded values, overall and within
12 px of occlusion edges."""

import functools
import json
from pathlib import Path

import numpy as np
import pytest

from rays_vfx.io.deep import read_deep
from rays_vfx.io.exr import read_parts
from rays_vfx.io.flat import read_flat
from rays_vfx.optics.lens import ThinLens
from rays_vfx.pipeline.frame import DepthOptions, PlaneOptions, deep_bank, frame_bank, frame_depth_m
from rays_vfx.quality import occlusion_edge_mask, psnr_srgb
from rays_vfx.renderer.composite import defocus
from rays_vfx.renderer.deep import defocus_deep

DATA = Path(__file__).parent / "data"
SCENES = json.loads((DATA / "scenes.json").read_text())
#: PSNR floors (dB, overall / edges) per scene and input: measured 2026-12-15 less 1 dB (flat: fence 35.2 / 33.9,
#: lattice 39.3 / 38.0, near_focus 46.8 / 44.1, occluder 44.2 / 42.3, silhouette 43.3 / 37.7; deep: 45.0 / 43.8,
#: 44.5 / 45.2, 47.4 / 45.4, 46.6 / 49.9, 46.8 / 41.9). Blender's Defocus on the same flat input: 22.4 / 21.2,
#: 24.1 / 22.3, 42.0 / 41.2, 34.6 / 30.6, 33.0 / 27.4.
FLOORS_DB = {
    "flat": {"fence": (34.1, 32.8), "lattice": (38.2, 37.0), "near_focus": (45.8, 43.1), "occluder": (43.2, 41.3),
             "silhouette": (42.3, 36.7)},
    "deep": {"fence": (44.0, 42.8), "lattice": (43.5, 44.2), "near_focus": (46.4, 44.4), "occluder": (45.6, 48.9),
             "silhouette": (45.8, 40.9)},
}  # fmt: skip
#: How far ahead of Blender's Defocus node rays_vfx must stay on flat input (dB), overall and at edges.
LEAD_OVER_BLENDER_DB = {"fence": (3.0, 3.0), "lattice": (3.0, 3.0), "near_focus": (1.0, 1.0), "occluder": (3.0, 3.0),
                        "silhouette": (3.0, 3.0)}  # fmt: skip


def _image(path: Path) -> np.ndarray:
    return read_parts(path)[0].pixels


def _lens(meta: dict) -> ThinLens:
    return ThinLens(meta["focal_length_mm"], meta["f_number"], meta["focus_distance_m"], meta["sensor_width_mm"],
                    meta.get("blades", 0), meta.get("blade_rotation_deg", 0.0))  # fmt: skip


@functools.cache
def _scores(scene: str, kind: str) -> tuple[tuple[float, float], tuple[float, float]]:
    """(rays_vfx, Blender's Defocus) PSNR (overall, edges) of ``scene`` from its ``kind`` (flat/deep) input."""
    meta = SCENES[scene]
    lens = _lens(meta)
    frame = read_flat(DATA / f"{scene}.input.exr")
    depth = frame_depth_m(frame, lens, DepthOptions())
    if kind == "flat":
        ours = defocus(frame.rgba, depth, frame_bank(lens, depth, frame.rgba[..., 3], PlaneOptions()))
    else:
        deep = read_deep(DATA / f"{scene}.deep.exr")
        ours = defocus_deep(deep, deep_bank(lens, deep, PlaneOptions()))
    truth = _image(DATA / f"{scene}.truth.exr")
    blender = _image(DATA / f"{scene}.blender_defocus.exr")
    edges = occlusion_edge_mask(depth, within_px=12)
    assert 0.05 < edges.mean() < 0.8  # the edge region is a real part of the frame
    return (psnr_srgb(ours, truth), psnr_srgb(ours, truth, edges)), (
        psnr_srgb(blender, truth),
        psnr_srgb(blender, truth, edges),
    )


@pytest.mark.parametrize("kind", ["flat", "deep"])
@pytest.mark.parametrize("scene", sorted(SCENES))
def test_against_cycles_truth(scene, kind):
    """Thin lattice at 46 px blur and a fence at 55 px over sharp checkered subjects, string lights behind them,
    HDR lights behind and beside silhouettes, five- and six-blade apertures, floors spanning every depth, a
    blurred post over fine texture; flat (pinhole + Z) and deep (one sample per object per pixel) input, against
    Cycles' thin lens."""
    scores, peer = _scores(scene, kind)
    assert peer == pytest.approx(tuple(SCENES[scene]["blender_defocus_psnr_db"].values()), abs=0.05)
    floors = FLOORS_DB[kind][scene]
    assert scores[0] >= floors[0] and scores[1] >= floors[1], scores
    if kind == "flat":
        lead = LEAD_OVER_BLENDER_DB[scene]
        assert scores[0] >= peer[0] + lead[0] and scores[1] >= peer[1] + lead[1], (scores, peer)


@pytest.mark.parametrize("scene", sorted(SCENES))
def test_deep_input_beats_flat_input(scene):
    """The deep file holds every surface, so it must render closer to the truth than the flat frame, overall and
    near depth edges (where a flat frame has to guess what its nearer surfaces hide)."""
    (deep, deep_edges), _ = _scores(scene, "deep")
    (flat, flat_edges), _ = _scores(scene, "flat")
    assert deep > flat and deep_edges > flat_edges, ((deep, deep_edges), (flat, flat_edges))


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
