"""Physics of the layered renderer against closed forms and a brute-force scatter reference."""

import math

import numpy as np
import pytest
from scipy import ndimage

from rays_vfx.dpsf.bank import uniform_planes
from rays_vfx.dpsf.thin_lens import aperture_kernel, plane_step_diopters, thin_lens_bank
from rays_vfx.optics.lens import ThinLens
from rays_vfx.renderer.composite import RenderSettings, defocus
from rays_vfx.renderer.fill import pull_push_fill

LENS = ThinLens(focal_length_mm=50.0, f_number=1.4, focus_distance_m=3.0, sensor_width_mm=36.0)
W, H = 160, 120
NAIVE = RenderSettings.naive()
#: Bound on the disagreement with the brute-force scatter reference, in linear units of a signal ≤ 1: what is
#: left is the fill's extrapolation of hidden texture and the blur's linear interpolation between planes.
SCATTER_RMS_TOL = 6e-3
SCATTER_MAX_TOL = 8e-2
#: Stated bound of the reduced-resolution path against full resolution (relative RMS over the frame).
REDUCED_RMS_TOL = 3e-3


def bank_for(depth_m: np.ndarray, lens: ThinLens = LENS, step_px: float = 1.0, width: int = W):
    """Planes over the depths in ``depth_m`` for a ``width``-pixel frame."""
    with np.errstate(divide="ignore"):
        d = 1.0 / depth_m
    step = plane_step_diopters(lens, width, step_px)
    planes = uniform_planes(float(d.min()), float(d.max()), step, anchor_diopters=lens.focus_diopters, max_planes=512)
    return thin_lens_bank(lens, width, planes)


def blob_rms_diameter(channel: np.ndarray) -> float:
    """Diameter of the uniform disc with the same second moment as ``channel`` (pixel area removed)."""
    y, x = np.indices(channel.shape)
    e = channel.sum()
    cy, cx = (channel * y).sum() / e, (channel * x).sum() / e
    r2 = (channel * ((y - cy) ** 2 + (x - cx) ** 2)).sum() / e - 1 / 6
    return 2 * math.sqrt(2 * max(r2, 0.0))


@pytest.mark.parametrize("depth_m", [0.8, 1.5, 2.0, 6.0, 40.0])
@pytest.mark.parametrize("settings", [RenderSettings(), NAIVE], ids=["fast", "naive"])
def test_point_source_becomes_a_disc_of_the_predicted_diameter(depth_m, settings):
    rgba = np.zeros((H, W, 4), np.float32)
    rgba[..., 3] = 0  # empty (transparent) surroundings
    depth = np.full((H, W), np.inf, np.float32)
    rgba[60, 80] = (100.0, 100.0, 100.0, 1.0)
    depth[60, 80] = depth_m
    out = defocus(rgba, depth, bank_for(np.array([[depth_m]])), settings)
    expected = float(LENS.coc_diameter_px(depth_m, W))
    assert blob_rms_diameter(out[..., 0]) == pytest.approx(expected, abs=0.5)
    assert out[..., 0].sum() == pytest.approx(100.0, rel=1e-4)  # energy conserved
    assert out[..., 3].sum() == pytest.approx(1.0, rel=1e-4)


def test_in_focus_content_is_unchanged():
    rng = np.random.default_rng(0)
    rgba = np.concatenate([rng.random((H, W, 3)), np.ones((H, W, 1))], -1).astype(np.float32)
    depth = np.full((H, W), 3.0, np.float32)
    assert np.array_equal(defocus(rgba, depth, bank_for(depth)), rgba)
    # a blurred card in front leaves the in-focus wall untouched beyond its blur radius
    depth[40:80, 20:50] = 1.0
    bank = bank_for(depth)
    out = defocus(rgba, depth, bank)
    # (+1: a wall pixel on the card's edge whose colour fits a mix of card and wall is split, and the card's
    # share of it is blurred from there; see rays_vfx.renderer.edges)
    radius = math.ceil(LENS.coc_diameter_px(1.0, W) / 2) + 2
    far = ndimage.distance_transform_edt(depth != 1.0) > radius
    assert np.allclose(out[far], rgba[far], atol=1e-6)


#: Relative light lost or gained by a tilted surface at its silhouette, where the blurred parts of its
#: depth intervals are composited with "over" (a single-depth surface conserves energy to 1e-4, see above).
TILTED_ENERGY_RTOL = 5e-3


@pytest.mark.parametrize("depth_m", [1.0, 7.0])
def test_energy_is_conserved(depth_m):
    rng = np.random.default_rng(1)
    rgba = np.zeros((H, W, 4), np.float32)
    depth = np.full((H, W), np.inf, np.float32)
    rgba[40:80, 50:110, :3] = rng.random((40, 60, 3))
    rgba[40:80, 50:110, 3] = 1
    depth[40:80, 50:110] = np.linspace(depth_m, depth_m * 1.5, 60)
    out = defocus(rgba, depth, bank_for(depth[40:80, 50:110]))
    assert np.allclose(out.sum(axis=(0, 1)), rgba.sum(axis=(0, 1)), rtol=TILTED_ENERGY_RTOL)


@pytest.mark.parametrize("blades", [0, 6])
def test_constant_depth_equals_a_direct_convolution(blades):
    lens = ThinLens(50.0, 1.4, 3.0, 36.0, blades=blades, blade_rotation_deg=15)
    rng = np.random.default_rng(2)
    rgba = np.concatenate([rng.random((H, W, 3)) * 4, np.ones((H, W, 1))], -1).astype(np.float32)
    depth = np.full((H, W), 1.3, np.float32)
    bank = bank_for(depth, lens)
    assert len(bank.diopters) == 1
    kernel = aperture_kernel(float(lens.coc_diameter_px(1.3, W)), blades=blades, rotation_deg=15)
    expected = np.stack(
        [ndimage.convolve(rgba[..., c].astype(np.float64), kernel, mode="nearest") for c in range(4)], -1
    )
    for settings in (RenderSettings(), NAIVE):
        assert np.allclose(defocus(rgba, depth, bank, settings), expected, atol=1e-4)


def test_blurred_foreground_over_uniform_background_mixes_without_fringes():
    # Closed form: over a uniform background the thin-lens image is A·c_fg + (1 − A)·c_bg, with A the
    # foreground mask blurred by the foreground's disc, whatever the background's blur.
    c_fg, c_bg = np.array([0.9, 0.2, 0.1]), np.array([0.2, 0.4, 0.8])
    rgba = np.ones((H, W, 4), np.float32)
    rgba[..., :3] = c_bg
    depth = np.full((H, W), 8.0, np.float32)
    mask = np.zeros((H, W), bool)
    mask[30:90, 50:100] = True
    rgba[mask, :3] = c_fg
    depth[mask] = 1.2
    kernel = aperture_kernel(float(LENS.coc_diameter_px(1.2, W)))
    coverage = ndimage.convolve(mask.astype(np.float64), kernel, mode="constant")
    expected = coverage[..., None] * c_fg + (1 - coverage[..., None]) * c_bg
    out = defocus(rgba, depth, bank_for(depth))
    assert np.abs(out[..., :3] - expected).max() < 1e-3
    plain = defocus(rgba, depth, bank_for(depth), RenderSettings(fill_occluded=False))
    assert np.abs(plain[..., :3] - expected).max() > 0.05  # the plain layered blur does fringe


def scatter_reference(surfaces, lens, width):
    """Brute force over the whole scene, hidden parts included: every pixel of every surface spreads its light
    over its own exact thin-lens disc; light of one surface adds up; surfaces are composited far to near."""
    height = surfaces[0][0].shape[0]
    out = np.zeros((height, width, 4))
    for rgba, depth, mask in sorted(surfaces, key=lambda s: -float(np.mean(s[1][s[2]]))):
        layer = np.zeros((height, width, 4))
        for y, x in zip(*np.nonzero(mask), strict=True):
            kernel = aperture_kernel(float(lens.coc_diameter_px(depth[y, x], width))).astype(np.float64)
            r = kernel.shape[0] // 2
            y0, y1, x0, x1 = max(y - r, 0), min(y + r + 1, height), max(x - r, 0), min(x + r + 1, width)
            layer[y0:y1, x0:x1] += kernel[y0 - y + r : y1 - y + r, x0 - x + r : x1 - x + r, None] * rgba[y, x]
        out = layer + (1 - layer[..., 3:]) * out
    return out[..., :3] / out[..., 3:]


@pytest.mark.parametrize("settings", [RenderSettings(), NAIVE], ids=["fast", "naive"])
def test_agrees_with_brute_force_scatter_across_occlusion_edges(settings):
    height, width = 48, 64
    lens = ThinLens(50.0, 2.0, 2.0, 36.0 * width / W * 0.5)  # stronger blur in this small frame
    y, x = np.mgrid[0:height, 0:width] / 8.0
    ones = np.ones((height, width, 1))
    wall = np.concatenate(
        [
            0.5 + 0.4 * np.sin(x + 0.3 * y)[..., None],
            0.5 + 0.4 * np.cos(0.7 * y)[..., None],
            (0.4 + 0.3 * np.sin(x * y / 6))[..., None],
            ones,
        ],
        -1,
    )
    card = np.concatenate([0.4 + 0.3 * np.cos(0.5 * x)[..., None], 0.2 * ones, 0.1 * ones, ones], -1)
    full = np.ones((height, width), bool)
    in_focus, near = np.zeros_like(full), np.zeros_like(full)
    in_focus[12:36, 20:40] = True
    near[28:44, 32:52] = True  # overlaps the in-focus card and the wall
    surfaces = [
        (
            wall,
            np.repeat(np.linspace(5.0, 9.0, width)[None, :], height, 0),
            full,
        ),  # tilted: every column its blur
        (card, np.full((height, width), 2.0), in_focus),
        (wall[::-1, ::-1], np.full((height, width), 1.4), near),
    ]
    rgba, depth = surfaces[0][0].copy(), surfaces[0][1].copy()
    for surface_rgba, surface_depth, mask in surfaces[1:]:  # the pinhole view: the nearest surface wins
        rgba[mask], depth[mask] = surface_rgba[mask], surface_depth[mask]
    expected = scatter_reference(surfaces, lens, width)
    bank = bank_for(depth.astype(np.float32), lens, width=width)
    ours = defocus(rgba.astype(np.float32), depth.astype(np.float32), bank, settings)
    error = ours[..., :3] - expected
    rms, worst = float(np.sqrt((error**2).mean())), float(np.abs(error).max())
    assert rms < SCATTER_RMS_TOL and worst < SCATTER_MAX_TOL, (rms, worst)
    plain = defocus(rgba.astype(np.float32), depth.astype(np.float32), bank, RenderSettings(fill_occluded=False))
    assert np.sqrt(((plain[..., :3] - expected) ** 2).mean()) > 2 * rms  # what the occlusion fill buys


def test_pull_push_keeps_known_pixels_and_extends_the_nearest_values():
    values = np.zeros((16, 32, 2), np.float32)
    known = np.ones((16, 32), np.float32)
    values[:, :10] = (1.0, 1.0)  # present, value 1
    known[:, 10:22] = 0  # hidden band
    (filled,) = pull_push_fill([values * known[..., None]], known)
    assert np.array_equal(filled[:, :10], values[:, :10]) and np.array_equal(filled[:, 22:], values[:, 22:])
    assert filled[:, 10, 1].min() > 0.8 and filled[:, 21, 1].max() < 0.2  # nearest side dominates
    assert np.all(np.diff(filled[8, 9:23, 1]) <= 1e-6)  # monotone between the two sides


def test_fast_path_matches_the_naive_full_frame_path():
    from rays_vfx.io.synthetic import card_scene

    rgba, depth = card_scene(240, 135)
    bank = bank_for(depth, ThinLens(50.0, 1.4, 3.0, 36.0), width=240)
    fast = defocus(rgba, depth, bank)
    naive = defocus(rgba, depth, bank, NAIVE)
    relative_rms = np.sqrt(((fast - naive) ** 2).mean()) / np.sqrt((naive**2).mean())
    assert relative_rms < REDUCED_RMS_TOL


def test_reduced_resolution_stays_within_its_bound_of_full_resolution():
    from rays_vfx.io.synthetic import card_scene

    rgba, depth = card_scene(480, 270)
    lens = ThinLens(50.0, 1.0, 3.0, 36.0)  # blur up to ~32 px: several intervals go to 1/2 and 1/4 resolution
    bank = bank_for(depth, lens, width=480)
    assert RenderSettings().reduction(bank.max_radius_px) >= 2
    full = defocus(rgba, depth, bank, RenderSettings(reduced_min_radius_px=0))
    reduced = defocus(rgba, depth, bank)
    relative_rms = np.sqrt(((reduced - full) ** 2).mean() / (full**2).mean())
    assert relative_rms < REDUCED_RMS_TOL


def test_intervals_blurred_side_by_side_give_the_frame_one_after_another_gives(monkeypatch):
    """The cores share a frame's intervals, and what draws on its budgets (traced highlights, texture fills)
    runs in interval order on the calling thread: any lookahead, and any run, gives the same frame to the bit."""
    import threading

    from rays_vfx.io.synthetic import card_scene
    from rays_vfx.renderer import composite, highlights, holes

    rgba, depth = card_scene(320, 180, highlights=40)
    rgba[..., :3] *= 6.0  # HDR lights: traced at large blur, while the frame's ray steps last
    bank = bank_for(depth, ThinLens(85.0, 1.4, 2.0, 36.0, 6, 0.0), step_px=1.5, width=320)
    spent = []  # (budget, granted, on the calling thread)
    take, defer = holes.TextureBudget.take, highlights.HighlightRays.defer

    def spending(name, spend):
        def spend_and_note(*args, **kwargs):
            granted = spend(*args, **kwargs)
            spent.append((name, granted, threading.current_thread() is threading.main_thread()))
            return granted

        return spend_and_note

    monkeypatch.setattr(holes.TextureBudget, "take", spending("texture", take))
    monkeypatch.setattr(highlights.HighlightRays, "defer", spending("rays", defer))
    # budgets that run out part way through the frame: which interval spends them first decides the frame
    monkeypatch.setattr(holes.TextureBudget.__init__, "__defaults__", (50_000,))
    rays_defaults = highlights.HighlightRays.__init__.__defaults__
    monkeypatch.setattr(highlights.HighlightRays.__init__, "__defaults__", (4_000_000, *rays_defaults[1:]))
    frames = []
    for ahead in (1, 12, 12):
        monkeypatch.setattr(composite, "INTERVALS_AHEAD", ahead)
        frames.append(defocus(rgba, depth, bank))
    assert {(name, granted) for name, granted, _ in spent} == {(n, g) for n in ("texture", "rays") for g in (1, 0)}
    assert all(on_caller for _, _, on_caller in spent)
    assert np.array_equal(frames[0], frames[1]) and np.array_equal(frames[1], frames[2])
