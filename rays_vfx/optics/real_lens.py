"""A real lens: a thin lens's focus and aperture with what real lenses do to out-of-focus light — a measured or
designed wavefront aberration, an aperture of any shape (a user's image), and optical vignetting (cat-eye).

The lens and the eye are the same physics (a pupil, a wavefront, a focus). A ray leaving the entrance pupil at
x (mm) for a point at inverse depth D, the lens focused at D_f, lands in the focus plane's image at the angle

    θ = x · (D − D_f) − ∇W(x)        (mrad; W the wavefront error in µm, OSA sign: see rays_vfx.optics.eye)

and the pinhole frame rendered with focal length f on a film back s wide, W_px pixels across, has
f·W_px/s pixels per radian — so the blur of an aberration-free circular pupil of diameter A = f/N is the thin
lens's c_px = A·f·|D − D_f|·W_px/s (rays_vfx.optics.lens), the disc the plain thin lens uses.

* Wavefront: Zernike coefficients in µm over a stated pupil (a lens-design report or an interferometer), the
  format of eye wavefront files, rescaled exactly to the lens's entrance pupil (stopping down; a pupil larger
  than the stated one is refused). Spherical aberration c(4,0) gives the classic asymmetry: rings bright at the
  edge of the bokeh on one side of focus and at its centre on the other.
* Aperture image: the pupil's transmission from an image (grey or colour: per-channel bokeh), scaled to the
  pupil's diameter. The image is what the bokeh of a point behind the focus plane shows (a heart-shaped stop
  gives upright hearts in the background); a point in front of the focus plane sees it rotated by 180°, because
  D − D_f changes sign. (The pupil itself holds the image turned by 180°: rays cross at the focus.)
* Chromatic aberration: longitudinal, a focus shift per colour channel (blue focusing ``lca_diopters`` nearer
  than red: per-channel kernels like the eye's LCA); lateral, a per-channel image scale about the optical
  centre (red ``1 + lateral_ca/2``, blue ``1 − lateral_ca/2``), applied to the rendered frame.
* Lens design: a traced prescription (rays_vfx.optics.lens_design) gives the wavefront per channel and the
  vignetted pupil at each field position: its own spherical aberration, coma, colour and cat-eye.
* Cat-eye (optical vignetting): the lens barrel clips the pupil by a second disc of the same diameter whose
  centre moves radially with the field position, by ``cat_eye`` × the pupil's diameter × the field radius (the
  distance from the frame's centre over its half-diagonal: 1 at the corners; 1 would close the corners).
  Bokeh stay round at the centre and become cat's eyes towards the corners, narrower along the radius than
  across it. The kernels then depend on where in the frame a point is (rays_vfx.renderer.field).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from rays_vfx import params
from rays_vfx.errors import InputError
from rays_vfx.optics.lens import ThinLens, blade_normals_rad
from rays_vfx.optics.lens_design import LensDesign, to_design_frame
from rays_vfx.optics.wavefront import Wavefront


@dataclass(frozen=True)
class RealLens:
    """``lens`` with an aberration ``wavefront`` (µm over its stated pupil; None: none), an ``aperture``
    transmission image ((h, w) or (h, w, 3) in [0, 1], None: the lens's disc or polygon; compared and hashed by
    ``aperture_name``, which carries its content's hash) and ``cat_eye``."""

    lens: ThinLens
    wavefront: Wavefront | None = None
    aperture: np.ndarray | None = field(default=None, compare=False, repr=False)
    aperture_name: str = ""
    cat_eye: float = params.default("cat_eye")
    lca_diopters: float = 0.0
    lateral_ca: float = params.default("lateral_ca")
    #: A traced lens design (rays_vfx.optics.lens_design): its own aberrations, colour and vignetting across the
    #: field, scaled to this lens; compared and hashed by ``design_name``.
    design: LensDesign | None = field(default=None, compare=False, repr=False)
    design_name: str = ""

    def __post_init__(self) -> None:
        params.check("cat_eye", self.cat_eye, "lens: cat_eye")
        params.check("lens_lca_d", self.lca_diopters, "lens: lca_diopters")
        params.check("lateral_ca", self.lateral_ca, "lens: lateral_ca")

    def channel_focus_shift_diopters(self) -> tuple[float, ...]:
        """Per-channel shift of the focus (R, G, B; diopters added to D − D_f): blue focuses ``lca_diopters``
        nearer than red, green halfway. One channel without chromatic aberration."""
        if self.lca_diopters == 0:
            return (0.0,)
        half = 0.5 * self.lca_diopters
        return (half, 0.0, -half)  # a nearer focus for blue: its D_f grows, so D − D_f falls

    def channel_scales(self) -> tuple[float, float, float]:
        """Per-channel image scale about the optical centre (R, G, B) of lateral chromatic aberration."""
        half = 0.5 * self.lateral_ca
        return (1.0 + half, 1.0, 1.0 - half)

    @property
    def pupil_diameter_mm(self) -> float:
        return self.lens.aperture_diameter_mm

    @cached_property
    def pupil_wavefront(self) -> Wavefront | None:
        """The wavefront over the entrance pupil, without piston and tilt (they move the image, not its blur)."""
        if self.wavefront is None:
            return None
        if self.pupil_diameter_mm > self.wavefront.pupil_diameter_mm * (1 + 1e-9):
            raise InputError(
                f"lens wavefront {self.wavefront.source}: stated over a {self.wavefront.pupil_diameter_mm:g} mm "
                f"pupil, but f/{self.lens.f_number:g} at {self.lens.focal_length_mm:g} mm opens to "
                f"{self.pupil_diameter_mm:.3g} mm (stop down, or give the wavefront over the full aperture)"
            )
        scaled = self.wavefront.rescaled(self.pupil_diameter_mm)
        shape = {nm: c for nm, c in scaled.coefficients_um.items() if nm[0] >= 2}
        return Wavefront(shape, scaled.pupil_diameter_mm, scaled.wavelength_nm, scaled.source)

    @property
    def field_dependent(self) -> bool:  # lateral CA moves whole channels: applied after the render
        return self.cat_eye > 0 or self.design is not None

    @property
    def design_scale(self) -> float:
        """f_lens / f_design: how much larger every length of this lens is than the design's."""
        return self.lens.focal_length_mm / self.design.efl_mm if self.design else 1.0

    def design_wavefronts(self, at: tuple[float, float]) -> tuple[Wavefront, ...]:
        """The design's per-channel wavefronts at frame position ``at``, scaled to this lens and rescaled to
        its entrance pupil, in the design's frame (see :func:`rays_vfx.optics.lens_design.to_design_frame`)."""
        assert self.design is not None
        scale = self.design_scale
        full = self.design.epd_mm * scale
        if self.pupil_diameter_mm > full * 1.02:  # 2 %: a design's f-number is rounded (f/2 is f/2.0001 here)
            raise InputError(
                f"lens design {self.design.name}: f/{self.design.f_number:.3g} at its widest; f/{self.lens.f_number:g} "
                f"opens wider (stop down to f/{self.design.f_number:.3g} or more)"
            )
        channels, _ = self.design.sample(math.hypot(*at))
        out = []
        for coefficients in channels:
            scaled = Wavefront({k: c * scale for k, c in coefficients.items()}, full, source=self.design.name)
            pupil = scaled.rescaled(min(self.pupil_diameter_mm, full))
            out.append(
                Wavefront(
                    {nm: c for nm, c in pupil.coefficients_um.items() if nm[0] >= 2},
                    pupil.pupil_diameter_mm,
                    source=self.design.name,
                )
            )
        return tuple(out)

    def pixels_per_mrad(self, width_px: int) -> float:
        """Pixels of the pinhole frame per milliradian: f·W_px/s / 1000."""
        return self.lens.focal_length_mm * width_px / self.lens.sensor_width_mm * 1e-3

    def transmission(self, x_mm: np.ndarray, y_mm: np.ndarray, at: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """Pupil transmission (channels, N) ∈ [0, 1] at pupil points (mm), for a point at frame position ``at``:
        (x right, y up) from the frame's centre in units of its half-diagonal (the corners are 1 away)."""
        radius = 0.5 * self.pupil_diameter_mm
        u, v = np.asarray(x_mm) / radius, np.asarray(y_mm) / radius  # the unit pupil
        inside = _aperture_mask(u, v, self.lens.blades, self.lens.blade_rotation_deg)
        if self.cat_eye > 0:
            fx, fy = at
            shift = 2.0 * self.cat_eye * math.hypot(fx, fy)  # in pupil radii: cat_eye pupil diameters at the corner
            direction = math.atan2(fy, fx)
            inside &= np.hypot(u - shift * math.cos(direction), v - shift * math.sin(direction)) <= 1.0
        if self.design is not None:  # the design's vignetting, at this lens's stop
            _, mask = self.design.sample(math.hypot(*at))
            stop = min(self.pupil_diameter_mm / (self.design.epd_mm * self.design_scale), 1.0)
            ud, vd = to_design_frame(u * stop, v * stop, at)
            inside &= self.design.mask_lookup(mask, ud, vd)
        weight = inside.astype(np.float64)[None]
        if self.aperture is not None:
            weight = weight * _image_lookup(self.aperture, -u, -v)  # see the module docstring
        return weight


def _aperture_mask(u: np.ndarray, v: np.ndarray, blades: int, rotation_deg: float) -> np.ndarray:
    """Inside the unit disc, or the regular polygon of ``blades`` inscribed in it, as a point in front of the
    focus plane shows it (rays_vfx.dpsf.thin_lens.blade_normals_rad: Cycles' convention)."""
    if blades == 0:
        return u * u + v * v <= 1.0
    apothem = math.cos(math.pi / blades)
    angles = blade_normals_rad(blades, rotation_deg)
    support = np.max(np.cos(angles)[:, None] * u[None] + np.sin(angles)[:, None] * v[None], axis=0)
    return support <= apothem


def _image_lookup(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear transmission (channels, N) of an aperture image spanning the unit pupil's square [−1, 1]²
    (rows downward, +v up)."""
    planes = image if image.ndim == 3 else image[..., None]
    height, width = planes.shape[:2]
    col = (u + 1) * 0.5 * (width - 1)
    row = (1 - v) * 0.5 * (height - 1)
    c0 = np.clip(np.floor(col).astype(int), 0, width - 2)
    r0 = np.clip(np.floor(row).astype(int), 0, height - 2)
    fc, fr = np.clip(col - c0, 0, 1), np.clip(row - r0, 0, 1)
    out = []
    for k in range(planes.shape[2]):
        p = planes[..., k]
        top = p[r0, c0] * (1 - fc) + p[r0, c0 + 1] * fc
        bottom = p[r0 + 1, c0] * (1 - fc) + p[r0 + 1, c0 + 1] * fc
        out.append(top * (1 - fr) + bottom * fr)
    return np.stack(out)
