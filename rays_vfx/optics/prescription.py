"""A spectacle or contact-lens prescription in front of an eye: sphere, cylinder, axis and an optional add, as an
optometrist writes them, turned into the second-order Zernike terms the lens adds to the eye's wavefront.

Notation: "S C x A" (``-2.00 -0.75 x 180``), minus- or plus-cylinder form alike, "plano" or "pl" for 0 sphere,
"DS" for a sphere alone; ``add +1.50`` makes it the near prescription (sphere + add: a reading lens, or the near
eye of a monovision fitting). The axis is in degrees, 0-180, counter-clockwise from the patient's horizontal
seen by the examiner (TABO), as the wavefront's x axis is.

Power vectors (Thibos, Wheeler & Horner 1997, Optom. Vis. Sci. 74:367): a sphero-cylinder S, C × A is
M = S + C/2, J0 = −(C/2)·cos 2A, J45 = −(C/2)·sin 2A; back, C = −2·√(J0² + J45²), S = M − C/2,
A = ½·atan2(J45, J0) (+90° for the plus-cylinder form). Transposing (S + C, −C × A + 90) leaves M, J0 and J45 as
they are, which is why either form is accepted.

A lens worn ``vertex_mm`` in front of the cornea acts there with the effective power F/(1 − d·F) in each
principal meridian (d in metres: the vertex formula), so the meridians S and S + C are each carried to the
cornea and the result converted to a power vector again.

The lens corrects the refraction it equals: the eye's power vector (:meth:`Wavefront.power_vector`,
M = −4√3·c(2,0)/r² and J = −2√6·c(2,±2)/r²) is its refraction, and eye + lens is refracted by eye − lens. The
lens therefore adds c(2,0) = M·r²/(4√3), c(2,2) = J0·r²/(2√6), c(2,−2) = J45·r²/(2√6) at the wavefront's own
pupil radius r (mm; µm out): a pure second-order term has the same power over every concentric pupil, so the
simulation pupil's rescaling keeps it. Spectacle magnification is not modelled.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from rays_vfx import params
from rays_vfx.errors import InputError
from rays_vfx.optics.wavefront import PowerVector, Wavefront

_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)"
_RX = re.compile(
    rf"^\s*(?P<sphere>{_NUMBER}|plano|pl)\s*(?:DS|D)?"
    rf"(?:(?:\s+|\s*/\s*)(?P<cylinder>{_NUMBER})\s*(?:DC|D)?\s*[x×@]\s*(?P<axis>{_NUMBER}))?"
    rf"(?:\s*,?\s*add\s*(?P<add>{_NUMBER}))?\s*$",
    re.IGNORECASE,
)
#: The largest sphere or cylinder accepted, D (high myopia is about −20 D; an aphakic lens about +20 D).
MAX_POWER_D = 30.0
#: The largest add, D.
MAX_ADD_D = 4.0


@dataclass(frozen=True)
class Prescription:
    """Sphere and cylinder (D) at ``axis_deg``, an ``add_d`` for near (0: a distance prescription), worn
    ``vertex_mm`` in front of the cornea (0: a contact lens)."""

    sphere_d: float
    cylinder_d: float = 0.0
    axis_deg: float = 0.0
    add_d: float = 0.0
    vertex_mm: float = params.param("vertex_mm").default

    def __post_init__(self) -> None:
        for name, value, most in (
            ("sphere", self.sphere_d, MAX_POWER_D),
            ("cylinder", self.cylinder_d, MAX_POWER_D),
            ("add", self.add_d, MAX_ADD_D),
        ):
            if not (math.isfinite(value) and abs(value) <= most):
                raise InputError(f"--rx: {name} {value:+.2f} D is beyond ±{most:g} D")
        if self.add_d < 0:
            raise InputError(f"--rx: an add is positive, got {self.add_d:+.2f} D")
        if not (math.isfinite(self.axis_deg) and 0 <= self.axis_deg <= 180):
            raise InputError(f"--rx: axis {self.axis_deg:g}° is outside 0-180°")
        params.check("vertex_mm", self.vertex_mm, "--vertex-mm")

    def __str__(self) -> str:
        add = f" add {self.add_d:+.2f}" if self.add_d else ""
        cylinder = f" {self.cylinder_d:+.2f} x {self.axis_deg:g}" if self.cylinder_d else " DS"
        return f"{self.sphere_d:+.2f}{cylinder}{add} at {self.vertex_mm:g} mm"

    def lens_power_vector(self) -> PowerVector:
        """The lens's own power vector (D), its add included."""
        return power_vector(self.sphere_d + self.add_d, self.cylinder_d, self.axis_deg)

    def corneal_power_vector(self) -> PowerVector:
        """The lens's power vector at the cornea (D): each principal meridian through the vertex formula."""
        sphere = self.sphere_d + self.add_d
        d_m = self.vertex_mm / 1000.0
        meridians = [_effective(power, d_m) for power in (sphere, sphere + self.cylinder_d)]
        return power_vector(meridians[0], meridians[1] - meridians[0], self.axis_deg)

    def worn_by(self, wavefront: Wavefront) -> Wavefront:
        """``wavefront`` with this lens in front of it: its corneal power vector's Zernike terms added."""
        return self._added(wavefront, 1.0)

    def taken_off(self, wavefront: Wavefront) -> Wavefront:
        """The wavefront :meth:`worn_by` was given (the terms are linear in the lens's power vector)."""
        return self._added(wavefront, -1.0)

    def _added(self, wavefront: Wavefront, sign: float) -> Wavefront:
        lens = self.corneal_power_vector()
        r2 = wavefront.pupil_radius_mm**2
        added = {
            (2, 0): lens.M * r2 / (4 * math.sqrt(3)),
            (2, 2): lens.J0 * r2 / (2 * math.sqrt(6)),
            (2, -2): lens.J45 * r2 / (2 * math.sqrt(6)),
        }
        coefficients = dict(wavefront.coefficients_um)
        for term, value in added.items():
            coefficients[term] = coefficients.get(term, 0.0) + sign * value
        return Wavefront(coefficients, wavefront.pupil_diameter_mm, wavefront.wavelength_nm, wavefront.source)


def _effective(power_d: float, vertex_m: float) -> float:
    """The power at the cornea of a meridian of ``power_d`` worn ``vertex_m`` in front of it."""
    denominator = 1 - vertex_m * power_d
    if denominator <= 0.05:
        raise InputError(f"--rx: a {power_d:+.2f} D meridian at {vertex_m * 1000:g} mm focuses at the cornea")
    return power_d / denominator


def power_vector(sphere_d: float, cylinder_d: float, axis_deg: float) -> PowerVector:
    """The power vector (D) of a sphero-cylinder (Thibos, Wheeler & Horner 1997)."""
    angle = math.radians(2 * axis_deg)
    return PowerVector(sphere_d + cylinder_d / 2, -cylinder_d / 2 * math.cos(angle), -cylinder_d / 2 * math.sin(angle))


def sphero_cylinder(vector: PowerVector, *, minus_cylinder: bool = True) -> tuple[float, float, float]:
    """(sphere, cylinder, axis°) of a power vector, in minus- (default) or plus-cylinder form; axis in
    [0, 180), 0 for a sphere."""
    cylinder = -2 * math.hypot(vector.J0, vector.J45)
    sphere = vector.M - cylinder / 2
    axis = 0.5 * math.degrees(math.atan2(vector.J45, vector.J0)) if cylinder else 0.0
    if not minus_cylinder and cylinder:
        sphere, cylinder, axis = sphere + cylinder, -cylinder, axis + 90
    return sphere, cylinder, round(axis % 180, 9) % 180


def parse_rx(text: str, *, vertex_mm: float | None = None, where: str = "--rx") -> Prescription:
    """A prescription from its written form ("-2.00 -0.75 x 180", "+1.00 DS add +1.50", "plano")."""
    match = _RX.match(text or "")
    if match is None:
        raise InputError(
            f"{where}: {text!r} is not a prescription (write it as '-2.00 -0.75 x 180', '+1.50 DS', "
            "'plano', with 'add +1.50' for near)"
        )
    sphere = match["sphere"].lower()
    kwargs = {"vertex_mm": vertex_mm} if vertex_mm is not None else {}
    try:
        return Prescription(
            0.0 if sphere in ("plano", "pl") else float(sphere),
            float(match["cylinder"] or 0),
            float(match["axis"] or 0),
            float(match["add"] or 0),
            **kwargs,
        )
    except InputError as error:
        raise InputError(str(error).replace("--rx", where, 1)) from None
