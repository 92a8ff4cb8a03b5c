"""Eyes shared by the DPSF tests."""

import math

from rays_vfx.optics.eye import Eye
from rays_vfx.optics.wavefront import Wavefront

PERFECT = Wavefront({}, 7.0, 555.0, source="aberration-free")
ABERRATED = Wavefront(
    {(2, 0): 0.15, (2, 2): -0.1, (3, 1): 0.12, (3, -3): 0.05, (4, 0): 0.06}, 6.0, 550.0, source="test eye"
)


def plain_eye(wavefront: Wavefront = PERFECT, pupil_mm: float = 4.0, focus_m: float = math.inf) -> Eye:
    """Monochromatic optics only: no chromatic aberration, no Stiles–Crawford."""
    return Eye(wavefront, pupil_mm, focus_m, chromatic_aberration=False, stiles_crawford=False)


def rms_diameter(kernel, pitch_rad: float, area_px2: float = 1 / 6) -> float:
    """Diameter (rad) of the uniform disc with the kernel's second moment, less the pixel's own area term."""
    import numpy as np

    h = kernel.shape[-1] // 2
    yy, xx = np.mgrid[-h : h + 1, -h : h + 1]
    r2 = float((kernel * (xx**2 + yy**2)).sum() / kernel.sum()) - area_px2
    return 2 * math.sqrt(2 * max(r2, 0.0)) * pitch_rad
