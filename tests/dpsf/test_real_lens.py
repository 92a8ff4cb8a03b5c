"""Real lenses through the eye's ray path: closed forms and independent references (the thin lens's disc, the
analytic two-disc intersection of cat-eye vignetting, geometric spherical aberration's caustic, the 180° flip of
an aperture image between the two sides of focus) and point sources through the command line."""

from __future__ import annotations

import json
import math

import numpy as np
import OpenImageIO as oiio
import pytest

from rays_vfx.cli import main
from rays_vfx.dpsf.real_lens import real_lens_kernels
from rays_vfx.dpsf.thin_lens import thin_lens_bank
from rays_vfx.io.exr import read_parts
from rays_vfx.optics.lens import ThinLens
from rays_vfx.optics.real_lens import RealLens
from rays_vfx.optics.wavefront import Wavefront
from tests.conftest import rgbaz

LENS = ThinLens(50.0, 2.0, 3.0, 36.0)
WIDTH = 400  # px: 50 mm f/2 on 36 mm film gives 13.9 px of blur diameter per diopter of defocus


def moments(image: np.ndarray) -> tuple[float, float, np.ndarray]:
    """(centre row, centre column, 2×2 covariance) of an intensity image."""
    y, x = np.indices(image.shape)
    total = image.sum()
    cy, cx = (image * y).sum() / total, (image * x).sum() / total
    dy, dx = y - cy, x - cx
    cov = np.array(
        [[(image * dy * dy).sum(), (image * dy * dx).sum()], [(image * dx * dy).sum(), (image * dx * dx).sum()]]
    )
    return cy, cx, cov / total


def test_an_aberration_free_real_lens_is_the_thin_lens_disc():
    planes = np.array([1 / 3 - 1.5, 1 / 3 + 2.0])
    disc = thin_lens_bank(LENS, WIDTH, planes).kernels
    rays = real_lens_kernels(RealLens(LENS), planes, WIDTH)
    for a, b in zip(disc, rays, strict=True):
        size = max(a.shape[-1], b.shape[-1])
        pa, pb = (np.pad(k, (size - k.shape[-1]) // 2) for k in (a, b))
        assert 0.5 * np.abs(pa - pb).sum() < 0.04  # the same disc, up to the edge's anti-aliasing


def spherical(c40_um: float, pupil_mm: float = 25.0) -> Wavefront:
    return Wavefront({(4, 0): c40_um}, pupil_mm, 550.0, source="c40")


def ring_to_centre(kernel: np.ndarray) -> float:
    """Mean intensity of the outer annulus (0.75–0.95 of the blur radius) over the inner disc (< 0.3)."""
    cy, cx, cov = moments(kernel)
    y, x = np.indices(kernel.shape)
    r = np.hypot(y - cy, x - cx)
    radius = r[kernel > 0.02 * kernel.max()].max()
    ring = kernel[(r > 0.75 * radius) & (r < 0.95 * radius)].mean()
    return float(ring / kernel[r < 0.3 * radius].mean())


def test_spherical_aberration_rings_the_near_side_and_fills_the_far_side():
    """Geometric optics of W = c√5(6ρ⁴ − 6ρ² + 1), c > 0 (OSA sign): a ray at pupil radius r lands at
    ρ' = r·ΔD − dW/dr, and the ray density falls as dρ'/dr grows. At the rim dρ'/dr = ΔD − 60k against ΔD + 12k
    at the centre (k = c√5/R²): nearer than focus (ΔD > 0) the rim is bright, farther (ΔD < 0) the centre is."""
    lens = RealLens(ThinLens(50.0, 2.0, 3.0, 36.0), spherical(8.0))
    near, far = real_lens_kernels(lens, [1 / 3 + 3.0, 1 / 3 - 3.0], WIDTH)
    assert ring_to_centre(near) > 1.5 * ring_to_centre(far)
    assert ring_to_centre(near) > 1.0 > ring_to_centre(far)
    plain = real_lens_kernels(RealLens(ThinLens(50.0, 2.0, 3.0, 36.0)), [1 / 3 + 3.0, 1 / 3 - 3.0], WIDTH)
    assert ring_to_centre(plain[0]) == pytest.approx(ring_to_centre(plain[1]), rel=0.1)


def two_disc_intersection(shift: float, size: int = 801) -> tuple[float, float]:
    """Standard deviations (along, across the shift) of the intersection of the unit disc and the unit disc
    shifted by ``shift`` along x."""
    u = np.linspace(-1, 1, size)
    x, y = np.meshgrid(u, u)
    inside = ((x * x + y * y) <= 1) & (((x - shift) ** 2 + y * y) <= 1)
    return float(np.std(x[inside])), float(np.std(y[inside]))


@pytest.mark.parametrize("amount", [0.2, 0.5, 0.8])
def test_cat_eye_is_the_intersection_of_two_discs_and_round_at_the_centre(amount):
    lens = RealLens(ThinLens(50.0, 1.4, 3.0, 36.0), cat_eye=amount)
    plane = [1 / 3 - 2.0]  # far: the landing pattern is the pupil's image, turned by 180°
    (centre,) = real_lens_kernels(lens, plane, WIDTH, (0.0, 0.0))
    (corner,) = real_lens_kernels(lens, plane, WIDTH, (math.sqrt(0.5), math.sqrt(0.5)))  # a corner, up-right
    _, _, cov = moments(centre)
    assert math.sqrt(cov[0, 0] / cov[1, 1]) == pytest.approx(1.0, abs=0.03)
    _, _, cov = moments(corner)
    diagonal = np.array([1.0, -1.0]) / math.sqrt(2)  # (row, col) of the field's radial direction (up-right)
    across = np.array([1.0, 1.0]) / math.sqrt(2)
    radial_sd, tangential_sd = math.sqrt(diagonal @ cov @ diagonal), math.sqrt(across @ cov @ across)
    along, transverse = two_disc_intersection(2 * amount)  # the barrel moves cat_eye pupil diameters at a corner
    assert radial_sd / tangential_sd == pytest.approx(along / transverse, rel=0.05)


def test_an_aperture_image_flips_by_180_degrees_between_the_sides_of_focus():
    triangle = np.zeros((64, 64))
    rows, cols = np.indices(triangle.shape)
    triangle[(rows > 10) & (cols > 16 + (64 - rows) * 0.2) & (cols < 48 - (64 - rows) * 0.2)] = 1.0  # a wedge
    triangle[:, :8] = 0
    lens = RealLens(LENS, aperture=triangle, aperture_name="wedge")
    near, far = real_lens_kernels(lens, [1 / 3 + 4.0, 1 / 3 - 4.0], WIDTH)

    def correlation(kernel: np.ndarray, image: np.ndarray) -> float:
        buf = oiio.ImageBuf(np.ascontiguousarray(image, dtype=np.float32))
        resized = oiio.ImageBufAlgo.resize(buf, roi=oiio.ROI(0, kernel.shape[1], 0, kernel.shape[0]))
        a, b = kernel.ravel(), resized.get_pixels(oiio.FLOAT)[..., 0].ravel()
        return float(np.corrcoef(a, b)[0, 1])

    assert correlation(far, triangle) > 0.9 and correlation(near, triangle[::-1, ::-1]) > 0.9
    assert correlation(far, triangle[::-1, ::-1]) < correlation(far, triangle) - 0.2


def test_lens_wavefronts_wider_than_their_stated_pupil_are_refused():
    from rays_vfx.errors import InputError

    with pytest.raises(InputError, match="stated over a 20 mm pupil"):
        real_lens_kernels(RealLens(ThinLens(50.0, 2.0, 3.0, 36.0), spherical(1.0, 20.0)), [0.5], WIDTH)


def point_frame(write_exr, at: tuple[int, int], depth_m: float, size: tuple[int, int] = (240, 360)):
    rgba = np.zeros((*size, 4), np.float32)
    depth = np.full(size, np.inf, np.float32)
    rgba[at], depth[at] = (1, 1, 1, 1), depth_m
    return write_exr("point.exr", rgbaz(rgba, depth))


def render_point(write_exr, tmp_path, at, depth_m, flags, name) -> np.ndarray:
    plate = point_frame(write_exr, at, depth_m)
    out = tmp_path / f"{name}.exr"
    assert (
        main(
            [
                "render",
                str(plate),
                "-o",
                str(out),
                "--focal-length-mm",
                "50",
                "--fstop",
                "2",
                "--focus-distance-m",
                "3",
                "--sensor-width-mm",
                "12",
                *flags,
            ]
        )
        == 0
    )
    (part,) = read_parts(out)
    return part.pixels[..., 0].astype(np.float64)


def test_spherical_aberration_through_the_command_line(write_exr, tmp_path):
    sa = tmp_path / "sa.json"
    sa.write_text(
        json.dumps(
            {"ordering": "OSA/ANSI", "pupil_diameter_mm": 25, "wavelength_nm": 550, "coefficients": {"4,0": 8.0}}
        )
    )
    near = render_point(write_exr, tmp_path, (120, 180), 1.2, ["--lens-wavefront", str(sa)], "near")
    far = render_point(write_exr, tmp_path, (120, 180), 12.0, ["--lens-wavefront", str(sa)], "far")
    assert ring_to_centre(near) > 1.5 * ring_to_centre(far)


def test_cat_eye_through_the_command_line(write_exr, tmp_path):
    flags = ["--cat-eye", "0.5", "--fstop", "1.4"]
    centre = render_point(write_exr, tmp_path, (120, 180), 1.2, flags, "centre")
    corner = render_point(write_exr, tmp_path, (24, 330), 1.2, flags, "corner")
    _, _, cov = moments(centre)
    assert math.sqrt(cov[0, 0] / cov[1, 1]) == pytest.approx(1.0, abs=0.05)
    cy, cx, cov = moments(corner)
    radial = np.array([cy - 119.5, cx - 179.5])  # (row, column) from the frame's centre
    radial /= np.linalg.norm(radial)
    across = np.array([radial[1], -radial[0]])
    assert math.sqrt(radial @ cov @ radial) / math.sqrt(across @ cov @ across) <= 0.85


def test_a_usd_lens_carries_cat_eye_aperture_image_and_wavefront(tmp_path, write_exr):
    from pxr import Sdf, Usd

    from rays_vfx.io.usd.author import author_camera

    sa = tmp_path / "sa.json"
    sa.write_text(json.dumps({"ordering": "OSA/ANSI", "pupil_diameter_mm": 30, "coefficients": {"4,0": 2.0}}))
    mask = np.ones((32, 32, 3), np.float32)
    mask[:, :, 2] = 0.5
    buf = oiio.ImageBuf(mask)
    buf.write(str(tmp_path / "iris.exr"))
    stage = Usd.Stage.CreateNew(str(tmp_path / "lens.usda"))
    camera = author_camera(
        stage,
        "/World/Cam",
        focal_length_mm=50,
        horizontal_aperture_mm=36,
        vertical_aperture_mm=24,
        f_number=2.0,
        focus_distance_m=3.0,
    )
    camera.ApplyAPI("RaysLensAPI")
    camera.GetAttribute("rays:lens:catEye").Set(0.4)
    camera.GetAttribute("rays:lens:bokehKernel").Set(Sdf.AssetPath("./iris.exr"))
    camera.GetAttribute("rays:lens:wavefront").Set(Sdf.AssetPath("./sa.json"))
    stage.GetRootLayer().Save()
    plate = point_frame(write_exr, (100, 200), 1.5)
    out = tmp_path / "o.exr"
    assert main(["render", "--usd", str(tmp_path / "lens.usda"), str(plate), "-o", str(out), "--frames", "1"]) == 0
    (part,) = read_parts(out)
    assert part.spec.getattribute("rays:catEye") == pytest.approx(0.4)
    assert "iris.exr" in part.spec.getattribute("rays:apertureImage")
    assert part.spec.getattribute("rays:lensWavefront").endswith("sa.json")
    assert "real_lens" in part.spec.getattribute("rays:method")


def test_every_real_lens_parameter_reaches_the_kernels_and_the_camera_hash(tmp_path):
    from rays_vfx import params
    from rays_vfx.pipeline.node import discover_nodes

    sa = tmp_path / "sa.json"
    sa.write_text(json.dumps({"ordering": "OSA/ANSI", "pupil_diameter_mm": 30, "coefficients": {"4,0": 2.0}}))
    oiio.ImageBuf(np.tri(16, dtype=np.float32)[..., None].repeat(3, axis=2)).write(str(tmp_path / "tri.png"))
    changed = {
        "lens_wavefront": str(sa),
        "aperture_image": str(tmp_path / "tri.png"),
        "cat_eye": 0.5,
        "lens_lca_d": 0.5,
    }
    assert set(changed) | {"lateral_ca", "lens_design"} == {p.name for p in params.REAL_LENS}  # design: its own test
    lateral = discover_nodes()["Camera"](lateral_ca=0.01)  # acts on the rendered frame, not the kernels
    assert lateral.compute({}, 1).optics.channel_scales() != (1.0, 1.0, 1.0)
    assert lateral.hash(1, {}) != discover_nodes()["Camera"]().hash(1, {})
    camera = discover_nodes()["Camera"]
    base = camera().hash(1, {})
    plain = real_lens_kernels(RealLens(LENS), [1.5], WIDTH, (0.7, 0.7))[0]
    for name, value in changed.items():
        optics = camera(**{name: value}).compute({}, 1).optics
        kernel = real_lens_kernels(optics, [1.5], WIDTH, (0.7, 0.7))[0]
        assert kernel.shape != plain.shape or not np.allclose(kernel, plain), f"{name} does not reach the kernels"
        assert camera(**{name: value}).hash(1, {}) != base, f"{name} does not reach the hash"


def test_longitudinal_chromatic_aberration_gives_each_channel_its_own_focus():
    lens = RealLens(ThinLens(50.0, 2.0, 3.0, 36.0), lca_diopters=0.6)
    (kernel,) = real_lens_kernels(lens, [1 / 3 + 1.0], WIDTH)  # 1 D nearer than focus
    k_px = ThinLens(50.0, 2.0, 3.0, 36.0).coc_px_per_diopter(WIDTH)
    for channel, defocus in zip(range(3), (1.0 + 0.3, 1.0, 1.0 - 0.3), strict=True):
        _, _, cov = moments(kernel[channel])
        diameter = 4 * math.sqrt(0.5 * (cov[0, 0] + cov[1, 1]) - 1 / 12)  # a uniform disc: σ² = r²/4 per axis
        assert diameter == pytest.approx(k_px * defocus, rel=0.05)  # blue (nearer focus) blurs least here


def test_lateral_chromatic_aberration_scales_red_and_blue_about_the_centre(write_exr, tmp_path):
    at = (40, 300)
    flags = ["--lateral-ca", "0.02"]
    image = render_point(write_exr, tmp_path, at, 3.0, flags, "lateral")  # in focus: only the scale acts
    (part,) = read_parts(tmp_path / "lateral.exr")
    red, blue = part.pixels[..., 0].astype(np.float64), part.pixels[..., 2].astype(np.float64)
    (ry, rx, _), (by, bx, _) = moments(red), moments(blue)
    centre = np.array([120.0, 180.0])
    offset = np.array([at[0] + 0.5, at[1] + 0.5]) - centre
    assert np.array([ry + 0.5, rx + 0.5]) - centre == pytest.approx(offset * 1.01, abs=0.05)
    assert np.array([by + 0.5, bx + 0.5]) - centre == pytest.approx(offset * 0.99, abs=0.05)
    assert image.sum() == pytest.approx(1.0, rel=0.05)
