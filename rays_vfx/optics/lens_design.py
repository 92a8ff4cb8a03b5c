"""A lens design's aberrations across its field: what a traced prescription (rays_vfx.io.lens_design) gives the
renderer, in the same terms as a measured wavefront.

For each of a few field angles (0 … the design's largest) and each colour channel's wavelength, the design's
wavefront over its entrance pupil as Zernike coefficients (µm, OSA/ANSI, over the full entrance pupil), and the
pupil's vignetting mask (where real rays pass every aperture: the design's own cat-eye). Defocus is the lens's
focus setting, not its design: the green channel's c(2,0) (best focus, least RMS) is taken out of every channel,
so the channels keep their longitudinal chromatic aberration relative to green.

A design is scaled to the camera it stands in for: every length (pupil, wavefront) by f_camera / f_design, and
its field of view fitted to the frame's diagonal (the design's largest field at the frame's corners).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rays_vfx.optics.wavefront import Wavefront


@dataclass(frozen=True, eq=False)
class LensDesign:
    """A traced design: ``field_deg`` ascending from 0; ``wavefronts[f][c]`` per field and channel (R, G, B);
    ``masks[f]`` (n, n) booleans on the normalised pupil grid spanning ±``mask_extent``, indexed [x, y]."""

    name: str
    efl_mm: float
    epd_mm: float
    field_deg: tuple[float, ...]
    wavelengths_nm: tuple[float, float, float]
    wavefronts: tuple[tuple[Wavefront, ...], ...]
    masks: tuple[np.ndarray, ...]
    mask_extent: float

    @property
    def f_number(self) -> float:
        return self.efl_mm / self.epd_mm

    def sample(self, fraction: float) -> tuple[tuple[dict[tuple[int, int], float], ...], np.ndarray]:
        """(per-channel Zernike coefficients in µm over the design's entrance pupil, vignetting mask) at
        ``fraction`` of the largest field (0 … 1): coefficients interpolated linearly between the traced fields,
        the mask of the nearer one."""
        angle = min(max(fraction, 0.0), 1.0) * self.field_deg[-1]
        upper = int(np.searchsorted(self.field_deg, angle, side="left"))
        upper = min(max(upper, 1), len(self.field_deg) - 1)
        lower = upper - 1
        span = self.field_deg[upper] - self.field_deg[lower]
        t = 0.0 if span == 0 else (angle - self.field_deg[lower]) / span
        channels = []
        for a, b in zip(self.wavefronts[lower], self.wavefronts[upper], strict=True):
            keys = set(a.coefficients_um) | set(b.coefficients_um)
            channels.append(
                {k: (1 - t) * a.coefficients_um.get(k, 0.0) + t * b.coefficients_um.get(k, 0.0) for k in keys}
            )
        return tuple(channels), self.masks[lower if t < 0.5 else upper]

    def mask_lookup(self, mask: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Whether design pupil points (u, v) (normalised, design frame: +v along the traced field) pass; the
        mask is indexed [u, v], as rayoptics lays out its ray grid."""
        n = mask.shape[0]
        iu = np.rint((u + self.mask_extent) / (2 * self.mask_extent) * (n - 1)).astype(int)
        iv = np.rint((v + self.mask_extent) / (2 * self.mask_extent) * (n - 1)).astype(int)
        ok = (iu >= 0) & (iu < n) & (iv >= 0) & (iv < n)
        out = np.zeros(np.shape(u), dtype=bool)
        out[ok] = mask[iu[ok], iv[ok]]
        return out


def to_design_frame(u: np.ndarray, v: np.ndarray, at: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Pupil coordinates of a point at frame position ``at`` turned into the design's frame, where the traced
    field lies along +v in object space: the image is inverted, so the object field of an image point is
    opposite its direction from the centre."""
    angle = math.atan2(at[1], at[0]) if at != (0.0, 0.0) else math.pi / 2
    radial = (math.cos(angle), math.sin(angle))
    return -(u * -radial[1] + v * radial[0]), -(u * radial[0] + v * radial[1])
