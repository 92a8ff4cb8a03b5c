"""The traced rays are the bank's own: histogrammed at any plane's inverse depth, the rays of a thin lens (round,
bladed, anamorphic, a colour aperture image), an aberrated eye with chromatic aberration, and a real lens land
where the bank's kernel at that plane puts its energy."""

import math

import numpy as np
import pytest

from rays_vfx.dpsf import eye_bank
from rays_vfx.dpsf.aperture_rays import aperture_rays, hammersley, optics_rays
from rays_vfx.dpsf.real_lens import real_lens_bank
from rays_vfx.dpsf.thin_lens import thin_lens_bank
from rays_vfx.optics.eye import pixel_pitch_rad
from rays_vfx.optics.lens import ThinLens
from rays_vfx.optics.real_lens import RealLens
from rays_vfx.pipeline.shot import eye_view

WIDTH = 640
COUNT = 1 << 16


def landed(rays, diopters: float, size: int) -> np.ndarray:
    """(3, size, size) histogram of where ``rays`` from a point at ``diopters`` land, per channel weight."""
    half = size // 2
    where = np.floor(rays.landing(diopters) + 0.5).astype(int) + half
    inside = np.all((where >= 0) & (where < size), axis=1)
    out = np.zeros((3, size, size))
    for c in range(3):
        np.add.at(out[c], (where[inside, 1], where[inside, 0]), rays.weights[inside, c])
    return out / len(rays.weights)


def kernel_distance(bank, rays) -> float:
    """The largest L1 distance, over the bank's planes and channels, between the kernel and the rays' landings."""
    worst = 0.0
    for plane, kernel in zip(bank.diopters, bank.kernels, strict=True):
        channels = np.broadcast_to(kernel, (3, *kernel.shape[-2:])) if kernel.ndim == 2 else kernel
        got = landed(rays, plane, kernel.shape[-1])
        worst = max(worst, max(float(np.abs(got[c] - channels[c]).sum()) for c in range(3)))
    return worst


def test_hammersley_points_are_stratified():
    points = hammersley(256)
    for axis in (0, 1):
        counts = np.histogram(points[:, axis], bins=16, range=(0, 1))[0]
        assert np.all(counts == 16)


@pytest.mark.parametrize(
    "lens",
    [
        ThinLens(50.0, 1.4, 2.0, 36.0),
        ThinLens(50.0, 2.0, 2.0, 36.0, blades=5, blade_rotation_deg=12.0),
        ThinLens(50.0, 1.8, 2.0, 36.0, blades=6, anamorphic_squeeze=2.0),
    ],
    ids=["round", "five-blade", "anamorphic"],
)
def test_thin_lens_rays_land_as_its_kernels_on_both_sides_of_focus(lens):
    bank = thin_lens_bank(lens, WIDTH, np.linspace(0.1, 1.5, 8))
    rays = aperture_rays(bank, COUNT)
    assert np.all(rays.intercepts_px == 0)
    assert kernel_distance(bank, rays) < 0.06
    # a wrong turn behind focus (the aperture not flipped) is caught where the aperture is not symmetric
    if lens.blades == 5:
        flipped = type(rays)(
            rays.intercepts_px,
            np.abs(rays.slopes_px) * np.sign(rays.slopes_px[:, :1]),
            rays.weights,
            rays.focus_diopters,
        )
        assert kernel_distance(bank, flipped) > 0.3


def test_a_pinhole_bank_has_no_rays():
    bank = thin_lens_bank(ThinLens(50.0, 1.4, 2.0, 36.0), WIDTH, np.array([0.5]))
    assert aperture_rays(bank, 64) is None


def test_eye_rays_land_as_its_ray_optics_kernels_with_aberrations_and_chromatic_aberration():
    view = eye_view("keratoconus", fov_deg=20.0, focus_distance_m=2.0, pupil_mm=5.0, wavelengths_nm="450,550,610")
    pitch = pixel_pitch_rad(20.0, WIDTH)
    bank = eye_bank(view.eye, np.linspace(0.0, 1.5, 4), pitch, view.wavelengths_nm, method="ray")
    rays = optics_rays(view, bank, COUNT * 3, WIDTH)
    assert np.abs(rays.intercepts_px).max() > 2  # the aberrations: rays do not all meet at focus
    assert kernel_distance(bank, rays) < 0.12
    scaled = aperture_rays(bank, COUNT)  # a scaled kernel knows no aberration at focus
    assert kernel_distance(bank, scaled) > 2 * kernel_distance(bank, rays)


def test_real_lens_rays_land_as_its_kernels():
    lens = RealLens(ThinLens(50.0, 1.4, 2.0, 36.0, blades=7), lca_diopters=0.3)
    bank = real_lens_bank(lens, np.linspace(0.1, 1.2, 6), WIDTH)
    rays = optics_rays(lens, bank, COUNT * 3, WIDTH)
    assert kernel_distance(bank, rays) < 0.12
    assert math.isclose(rays.focus_diopters, 0.5)
