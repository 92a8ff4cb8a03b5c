"""rays_vfx against ray-traced truth (Cycles thin-lens depth of field; see make_truth.py), and against the peer:
Blender's compositor Defocus node on the same pinhole inputs. PSNR on sRGB-encoded values, overall and within
12 px of occlusion edges."""

import functools
import json
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from scipy import ndimage

from rays_vfx.io.deep import read_deep
from rays_vfx.io.exr import read_parts, write_parts
from rays_vfx.io.flat import read_flat
from rays_vfx.io.quality import occlusion_edge_mask, psnr_srgb, srgb_encode
from rays_vfx.pipeline.frame import DepthOptions, PlaneOptions, deep_bank, frame_bank, frame_depth_m
from rays_vfx.renderer.composite import RenderSettings, defocus
from rays_vfx.renderer.deep import defocus_deep
from tests.truth import scene_lens

DATA = Path(__file__).parent / "data"
SCENES = json.loads((DATA / "scenes.json").read_text())
#: PSNR floors (dB, overall / edges) per scene and input: measured 2026-12-22 less 1 dB (flat: fence 35.2 / 33.9,
#: hidden_light 37.3 / 37.2, lattice 39.3 / 38.0, near_focus 46.8 / 44.1, occluder 44.2 / 42.3, silhouette 43.3 /
#: 37.7, textured_edge 43.9 / 41.4; deep: 45.0 / 43.8, 37.8 / 41.2, 44.5 / 45.2, 47.6 / 45.8, 46.6 / 49.9,
#: 46.8 / 41.9, 46.4 / 52.8; deep traced: 46.0 / 44.7, 38.7 / 45.6, 46.0 / 46.6, 47.6 / 45.8, 46.2 / 48.0,
#: 48.5 / 43.9, 46.5 / 52.8). hidden_light's overall figure is held down by its bottom rows, where the truth sees
#: the floor going on below the frame (half its error in the last three rows, in every mode). Blender's Defocus
#: on the same flat input: 22.4 / 21.2, 33.9 / 27.5, 24.1 / 22.3, 42.0 / 41.2, 34.6 / 30.6, 33.0 / 27.4,
#: 33.8 / 28.5.
FLOORS_DB = {
    "flat": {
        "fence": (34.1, 32.8),
        "hidden_light": (36.2, 36.1),
        "lattice": (38.2, 37.0),
        "near_focus": (45.8, 43.1),
        "occluder": (43.2, 41.3),
        "silhouette": (42.3, 36.7),
        "textured_edge": (42.9, 40.4),
    },
    "deep": {
        "fence": (44.0, 42.8),
        "hidden_light": (36.7, 40.2),
        "lattice": (43.5, 44.2),
        "near_focus": (46.4, 44.4),
        "occluder": (45.6, 48.9),
        "silhouette": (45.8, 40.9),
        "textured_edge": (45.4, 51.8),
    },
    "traced": {
        "fence": (45.0, 43.7),
        "hidden_light": (37.7, 44.5),
        "lattice": (44.9, 45.5),
        "near_focus": (46.4, 44.5),
        "occluder": (45.2, 46.9),
        "silhouette": (47.6, 42.9),
        "textured_edge": (45.4, 51.7),
    },
}
#: How far ahead of Blender's Defocus node rays_vfx must stay on flat input (dB), overall and at edges.
LEAD_OVER_BLENDER_DB = {"fence": (3.0, 3.0), "hidden_light": (3.0, 3.0), "lattice": (3.0, 3.0),
                        "near_focus": (1.0, 1.0), "occluder": (3.0, 3.0), "silhouette": (3.0, 3.0),
                        "textured_edge": (3.0, 3.0)}  # fmt: skip
#: The scenes at 480×270, whose banks step finely enough for the traced rays to beat the per-interval blur (on the
#: 320×180 two, a plane step is 0.1-0.24 D and traced scores 0.1-2 dB below it at edges).
TRACED_WINS = ("fence", "hidden_light", "lattice", "silhouette", "textured_edge")
#: Where the fast path departs from the traced one, per scene: the RMS over the frame of the largest channel's
#: difference (sRGB), as measured 2026-12-22; a change to either path that moves it by a quarter shows here.
FAST_DEPARTURE = {"fence": 0.0046, "hidden_light": 0.0053, "lattice": 0.0053, "near_focus": 0.0013,
                  "occluder": 0.0022, "silhouette": 0.0041, "textured_edge": 0.0026}  # fmt: skip


def _image(path: Path) -> np.ndarray:
    return read_parts(path)[0].pixels


@functools.cache
def _rendered(scene: str, kind: str) -> np.ndarray:
    """rays_vfx's render of ``scene`` from its ``kind`` input: flat (pinhole + Z), deep, or deep traced."""
    meta = SCENES[scene]
    lens = scene_lens(meta)
    if kind == "flat":
        frame = read_flat(DATA / f"{scene}.input.exr")
        depth = frame_depth_m(frame, lens, DepthOptions())
        return defocus(frame.rgba, depth, frame_bank(lens, depth, frame.rgba[..., 3], PlaneOptions()))
    deep = read_deep(DATA / f"{scene}.deep.exr")
    settings = RenderSettings(visibility="traced" if kind == "traced" else "fast")
    return defocus_deep(deep, deep_bank(lens, deep, PlaneOptions()), settings)


@functools.cache
def _edges(scene: str) -> np.ndarray:
    frame = read_flat(DATA / f"{scene}.input.exr")
    edges = occlusion_edge_mask(frame_depth_m(frame, scene_lens(SCENES[scene]), DepthOptions()), within_px=12)
    assert 0.05 < edges.mean() < 0.8  # the edge region is a real part of the frame
    return edges


@functools.cache
def _scores(scene: str, kind: str) -> tuple[tuple[float, float], tuple[float, float]]:
    """(rays_vfx, Blender's Defocus) PSNR (overall, edges) of ``scene`` from its ``kind`` input."""
    ours, edges = _rendered(scene, kind), _edges(scene)
    truth = _image(DATA / f"{scene}.truth.exr")
    blender = _image(DATA / f"{scene}.blender_defocus.exr")
    return (psnr_srgb(ours, truth), psnr_srgb(ours, truth, edges)), (
        psnr_srgb(blender, truth),
        psnr_srgb(blender, truth, edges),
    )


@pytest.mark.parametrize("kind", ["flat", "deep", "traced"])
@pytest.mark.parametrize("scene", sorted(SCENES))
def test_against_cycles_truth(scene, kind):
    """Thin lattice at 46 px blur and a fence at 55 px over sharp checkered subjects, string lights behind them,
    HDR lights behind and beside silhouettes, five- and six-blade apertures, floors spanning every depth, a
    blurred post over fine texture, a foreground edge at 30 px blur over a finely textured card at 9 px, HDR
    lights wholly and partly hidden by a card near focus; flat (pinhole + Z), deep (one sample per object per
    pixel) and deep traced input, against Cycles' thin lens."""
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
    assert (
        main(
            [
                "render",
                "--usd",
                str(DATA / "rack.usda"),
                str(DATA / "rack.input.exr"),
                "-o",
                str(out),
                "--frames",
                frames,
            ]
        )
        == 0
    )
    still = read_flat(DATA / "rack.input.exr")
    assert still.layout.depth.name == "ViewLayer.Depth.Z"
    edges = occlusion_edge_mask(depth_to_metres(still.depth_raw, still.rgba[..., 3], unit_m=1, path=still.path))
    for frame in RACK["frames"]:
        ours = read_flat(tmp_path / f"rack.{frame:04d}.exr")
        truth = _image(DATA / f"rack.truth.{frame:04d}.exr")
        scores = (psnr_srgb(ours.rgba, truth), psnr_srgb(ours.rgba, truth, edges))
        assert scores[0] >= RACK_FLOORS_DB[0] and scores[1] >= RACK_FLOORS_DB[1], (frame, scores)
        assert psnr_srgb(still.rgba, truth) < scores[0] - 10  # the focus really moved the blur


@pytest.mark.parametrize("scene", TRACED_WINS)
def test_traced_visibility_beats_the_per_interval_blur_where_planes_are_fine(scene):
    """Tracing each pixel's rays through the samples scores at least the fast path's PSNR, overall and near depth
    edges (within 0.1 dB: textured_edge's edges are already within 0.05 dB of each other)."""
    (traced, traced_edges), _ = _scores(scene, "traced")
    (fast, fast_edges), _ = _scores(scene, "deep")
    assert traced >= fast - 0.1 and traced_edges >= fast_edges - 0.1, ((traced, traced_edges), (fast, fast_edges))


@pytest.mark.parametrize("scene", sorted(SCENES))
def test_where_the_fast_path_departs_from_the_traced_one(scene, tmp_path):
    """The fast path's error map: where the per-interval blur and the traced rays disagree on the same deep frame
    (near depth edges, and at the highlights traced apart). Its size is held to its recorded one; when it moves,
    the map is written out to show where."""
    fast, traced = _rendered(scene, "deep"), _rendered(scene, "traced")
    difference = np.abs(srgb_encode(fast[..., :3]) - srgb_encode(traced[..., :3])).max(axis=-1)
    rms = float(np.sqrt((difference**2).mean()))
    if abs(rms - FAST_DEPARTURE[scene]) > 0.25 * FAST_DEPARTURE[scene]:
        path = tmp_path / f"{scene}.departure.exr"
        write_parts(path, [oiio.ImageSpec(*difference.shape[::-1], 1, oiio.FLOAT)], [difference[..., None]])
        pytest.fail(
            f"{scene}: the fast path departs from the traced one by {rms:.5f} RMS, recorded "
            f"{FAST_DEPARTURE[scene]:.5f}; the map: {path}"
        )


def test_a_light_wholly_behind_a_card_does_not_show_through_it():
    """hidden_light: an HDR light (strength 80) wholly behind an opaque card near focus; inside the card every mode
    renders the card within 0.01 of the truth (no streak of the light through it)."""
    frame = read_flat(DATA / "hidden_light.input.exr")
    card = np.abs(frame_depth_m(frame, scene_lens(SCENES["hidden_light"]), DepthOptions()) - 1.9) < 0.01
    inside = ndimage.binary_erosion(card, iterations=4)
    truth = _image(DATA / "hidden_light.truth.exr")
    assert inside.sum() > 1000
    for kind in ("flat", "deep", "traced"):
        error = np.abs(_rendered("hidden_light", kind)[..., :3] - truth[..., :3])[inside].max()
        assert error < 0.01, (kind, error)
