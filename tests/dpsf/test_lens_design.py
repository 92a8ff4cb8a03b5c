"""A traced lens prescription (rayoptics) through the real-lens path: the fitted wavefront against the library's
own wavefront analysis, and the design's own cat-eye and colour."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rayoptics")

from rays_vfx.dpsf.real_lens import real_lens_kernels  # noqa: E402
from rays_vfx.io.lens_design import GRID_RAYS, read_lens_design  # noqa: E402
from rays_vfx.optics.lens import ThinLens  # noqa: E402
from rays_vfx.optics.real_lens import RealLens  # noqa: E402

DESIGN = Path(__file__).parents[2] / "example_shots" / "double_gauss" / "double_gauss_f2.seq"


@pytest.fixture(scope="module")
def design():
    return read_lens_design(DESIGN)


@pytest.mark.parametrize("field_index", [0, 2, 4])
def test_the_fitted_wavefront_is_the_librarys_own_wavefront_analysis(design, field_index):
    from rayoptics.environment import open_model
    from rayoptics.raytr.analyses import RayGrid
    from rayoptics.raytr.opticalspec import Field

    from rays_vfx.io.lens_design import _fit

    model = open_model(str(DESIGN))
    central_um = model["optical_spec"].spectral_region.central_wvl * 1e-3
    angle = design.field_deg[field_index]
    px, py, opd = RayGrid(model, f=Field(y=angle), wl=design.wavelengths_nm[1], foc=0.0, num_rays=GRID_RAYS).grid
    fitted = _fit(px, py, opd * central_um, design.epd_mm, "test")
    valid = np.isfinite(opd) & (px * px + py * py <= 1)
    theirs = opd[valid] * central_um
    radius = 0.5 * fitted.pupil_diameter_mm
    ours = -fitted.opd_um(px[valid] * radius, py[valid] * radius)  # W = −OPD
    residual = (theirs - theirs.mean()) - (ours - ours.mean())
    assert np.sqrt(np.mean(residual**2)) < 0.04 * np.sqrt(np.mean((theirs - theirs.mean()) ** 2))
    assert np.sqrt(np.mean((theirs - theirs.mean()) ** 2)) > 0.1  # a real lens: micrometres of aberration


def test_the_design_keeps_its_colour_but_not_its_focus(design):
    for row in design.wavefronts:
        red, green, blue = (w.coefficients_um.get((2, 0), 0.0) for w in row)
        assert green == 0.0 and red != blue  # the lens's focus is set by the user; the colours keep their LCA


def moments(kernel: np.ndarray) -> tuple[float, float]:
    k = kernel.mean(axis=0) if kernel.ndim == 3 else kernel
    y, x = np.indices(k.shape)
    total = k.sum()
    cy, cx = (k * y).sum() / total, (k * x).sum() / total
    return math.sqrt((k * (y - cy) ** 2).sum() / total), math.sqrt((k * (x - cx) ** 2).sum() / total)


def test_the_design_makes_its_own_cat_eye_and_colour(design):
    lens = RealLens(ThinLens(50.0, 2.0, 2.0, 36.0), design=design, design_name=design.name)
    (centre,) = real_lens_kernels(lens, [0.05], 640, (0.0, 0.0))
    (edge,) = real_lens_kernels(lens, [0.05], 640, (0.9, 0.0))
    rows, cols = moments(centre)
    assert rows == pytest.approx(cols, rel=0.03)  # round on axis
    rows, cols = moments(edge)
    assert cols < 0.8 * rows  # narrower along the radius (x here) than across it: vignetting
    assert centre.ndim == 3 and not np.allclose(centre[0], centre[2], atol=1e-3)  # each channel its own focus
    stopped = RealLens(ThinLens(50.0, 4.0, 2.0, 36.0), design=design, design_name=design.name)
    (small,) = real_lens_kernels(stopped, [0.05], 640, (0.9, 0.0))
    assert moments(small)[0] < rows  # stopping down shrinks the bokeh


def test_opening_wider_than_the_design_is_refused(design):
    from rays_vfx.errors import InputError

    lens = RealLens(ThinLens(50.0, 1.4, 2.0, 36.0), design=design, design_name=design.name)
    with pytest.raises(InputError, match="opens wider"):
        real_lens_kernels(lens, [0.05], 640, (0.0, 0.0))


def test_tracing_leaves_the_working_directory_as_it_was(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    from rays_vfx.io.lens_design import _trace

    _trace.cache_clear()
    read_lens_design(DESIGN)
    assert list(tmp_path.iterdir()) == []  # rayoptics' CODE V reader would leave cv_cmd_proc.log here
