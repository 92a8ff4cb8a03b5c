"""Blade rotation: rays_vfx's ``--blade-rotation-deg`` is Blender/Cycles' ``aperture_rotation``. Cycles renders of
a point light 0.6 m in front of an 85 mm f/1.4 lens focused at 3 m (tests/truth/blender_blades.py, 200 px)
against rays_vfx's kernel of the same blur: the best-matching rotation is the one Cycles was given."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rays_vfx.dpsf.thin_lens import aperture_kernel
from rays_vfx.io.exr import read_parts
from rays_vfx.optics.lens import ThinLens

DATA = Path(__file__).parent / "data"
CASES = sorted(DATA.glob("blades*_rot*.exr"))


def _centred(image: np.ndarray, size: int) -> np.ndarray:
    y, x = np.indices(image.shape)
    total = image.sum()
    cy, cx = int(round((image * y).sum() / total)), int(round((image * x).sum() / total))
    return image[cy - size // 2 : cy + size // 2 + 1, cx - size // 2 : cx + size // 2 + 1]


@pytest.mark.parametrize("path", CASES, ids=[p.stem for p in CASES])
def test_blade_rotation_is_cycles_aperture_rotation(path):
    blades = int(path.stem.split("_")[0].removeprefix("blades"))
    rotation = float(path.stem.split("_rot")[1])
    (part,) = read_parts(path)
    cycles = part.pixels[..., :3].mean(axis=-1).astype(np.float64)
    diameter = ThinLens(85.0, 1.4, 3.0, 36.0).coc_diameter_px(0.6, 200)
    period = 360.0 / blades

    def match(ours_deg: float) -> float:
        kernel = aperture_kernel(diameter, blades=blades, rotation_deg=ours_deg)
        return float(np.corrcoef(_centred(cycles, kernel.shape[0]).ravel(), kernel.ravel())[0, 1])

    candidates = np.arange(0.0, period, 1.0)
    best = candidates[int(np.argmax([match(c) for c in candidates]))]
    offset = (best - rotation + period / 2) % period - period / 2  # wrapped into (−period/2, period/2]
    assert abs(offset) <= 3.0, (blades, rotation, best)
    assert match(rotation) > match(rotation + period / 2) + 0.02  # the half-period turn is worse (barely at 8)
