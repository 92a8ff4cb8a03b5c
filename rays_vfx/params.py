"""Every user-facing parameter, declared once: name, unit, default, range, documentation, and where it appears
(command-line flag, USD attribute, EXR header key). The command line's flags, the nodes' plugs, the USD reader's
checks and the header writer derive from these declarations; values are checked here wherever they enter
(flags, USD, graph files), before anything is allocated.

This module imports nothing heavy: the command line builds its parser from it in milliseconds.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from rays_vfx.errors import InputError

#: USD's fStop that means a pinhole camera: no depth of field, the frame passes through (UsdGeom.Camera), and
#: how the output's header and log say so.
PINHOLE_F_STOP = 0.0
PINHOLE_NOTE = "fStop = 0: no depth of field"

#: DPSF methods of eyes (the registry itself is rays_vfx.dpsf.METHODS; a test keeps the two equal).
DPSF_METHODS = ("ray", "wave")


@dataclass(frozen=True)
class Param:
    """One parameter. ``minimum``/``maximum`` bound numbers (``open_minimum``: the minimum itself is refused);
    ``allow_inf`` admits +inf (an eye accommodated to infinity). ``usd`` and ``header`` name the USD attribute
    and the EXR header key that carry it, where one does."""

    name: str
    flag: str
    kind: type
    default: Any
    unit: str
    doc: str
    minimum: float | None = None
    maximum: float | None = None
    open_minimum: bool = False
    allow_inf: bool = False
    choices: tuple[str, ...] | None = None
    #: Values inside the range that are still refused (an aperture of 1 or 2 blades).
    excluded: tuple[float, ...] = ()
    usd: str | None = None
    header: str | None = None
    #: A flag that may be given once per view of a stereo frame, as VIEW=VALUE (a bare value: every view).
    per_view: bool = False

    def check(self, value: Any, where: str | None = None) -> Any:
        """``value`` converted to the parameter's type and checked against its range; an error names ``where``
        (default: the flag)."""
        where = where or self.flag
        if self.kind is bool:
            if not isinstance(value, bool):
                raise InputError(f"{where}: expected true or false, got {value!r}")
            return value
        if self.kind is str:
            if not isinstance(value, str):
                raise InputError(f"{where}: expected text, got {value!r}")
            if self.choices is not None and value not in self.choices:
                raise InputError(f"{where}: must be one of {', '.join(self.choices)}, got {value!r}")
            return value
        return self._check_number(value, where)

    def _check_number(self, value: Any, where: str) -> float | int:
        if isinstance(value, bool) or not isinstance(value, int | float):
            try:
                value = float(value) if self.kind is float else int(str(value).strip())
            except (TypeError, ValueError, OverflowError):
                kind = "a number" if self.kind is float else "a whole number"
                raise InputError(f"{where}: expected {kind}, got {value!r}") from None
        if self.kind is int and isinstance(value, float):
            if not (math.isfinite(value) and value == int(value)):
                raise InputError(f"{where}: expected a whole number, got {value!r}")
            value = int(value)
        number = self.kind(value)
        if self.kind is float and not math.isfinite(number) and not (self.allow_inf and number == math.inf):
            raise InputError(f"{where}: must be a finite number{self._range_text()}, got {value!r}")
        low_ok = self.minimum is None or (number > self.minimum if self.open_minimum else number >= self.minimum)
        high_ok = self.maximum is None or number <= self.maximum or (self.allow_inf and number == math.inf)
        if not (low_ok and high_ok) or number in self.excluded:
            raise InputError(f"{where}: must be{self._range_text()}, got {value!r}")
        if self.kind is float and number != 0 and abs(number) < 1e-30:  # denormals and their neighbours
            raise InputError(f"{where}: {value!r} is too small to be meant{self._range_text()}")
        return number

    def _range_text(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        if self.excluded:
            refused = ", ".join(f"{v:g}" for v in self.excluded)
            return f" in [{self.minimum:g}, {self.maximum:g}]{unit} but not {refused}"
        if self.minimum is not None and self.maximum is not None:
            low = "(" if self.open_minimum else "["
            return f" in {low}{self.minimum:g}, {self.maximum:g}]{unit}"
        if self.minimum is not None:
            return f" {'>' if self.open_minimum else '>='} {self.minimum:g}{unit}"
        return ""

    def help_text(self) -> str:
        """The flag's help: documentation, unit and range (argparse adds the default)."""
        extra = self._range_text().strip()
        per_view = "; VIEW=VALUE for one view of a stereo frame, repeated per view" if self.per_view else ""
        return f"{self.doc}{f' ({extra})' if extra else ''}{per_view}"

    def usd_doc(self) -> str:
        """The documentation of its USD attribute: the documentation and range, and that the flag wins."""
        extra = self._range_text().strip()
        text = f"{self.doc}{f' ({extra})' if extra else ''}"
        return f"{text[:1].upper()}{text[1:]}. {self.flag} wins over it."

    def argparse_type(self) -> Callable[[str], Any]:
        """A converter for argparse: the same check, reported as argparse's one-line error."""

        def convert(text: str) -> Any:
            try:
                return self.check(text, self.flag)
            except InputError as error:
                raise argparse.ArgumentTypeError(str(error).removeprefix(f"{self.flag}: ")) from None

        convert.__name__ = self.kind.__name__
        return convert

    def add_to(self, parser: argparse._ActionsContainer, *, default: Any = ..., required: bool = False) -> None:
        """Add this parameter's flag to ``parser`` (``default`` overrides the declared one, None: unset)."""
        value = self.default if default is ... else default
        if self.kind is bool:
            parser.add_argument(self.flag, dest=self.name, action="store_true", help=self.doc)
            return
        text = self.help_text()
        if value is None and self.default is not None:  # unset unless given (a USD stage may say): say the default
            text += f" (default: {self.default})"
        kwargs: dict[str, Any] = {"dest": self.name, "help": text, "required": required}
        if self.per_view:
            kwargs["action"] = "append"
        kwargs["type"] = self.argparse_type()  # the same check, and message, wherever the value comes from
        if self.choices is not None:
            kwargs["choices"] = self.choices
        else:
            kwargs["metavar"] = self.unit.upper().replace(" ", "_") or self.kind.__name__.upper()
        parser.add_argument(self.flag, default=value, **kwargs)


def _p(*args: Any, **kwargs: Any) -> Param:
    return Param(*args, **kwargs)


#: The thin lens (rays_vfx.optics.lens.ThinLens's fields; USD attributes of UsdGeom.Camera and RaysLensAPI).
LENS = (
    _p("focal_length_mm", "--focal-length-mm", float, 50.0, "mm", "focal length", 0.1, 100_000,
       usd="focalLength", header="rays:focalLengthMm"),
    _p("f_number", "--fstop", float, 2.8, "", "f-number N: aperture diameter = focal length / N", 0.5, 1e6,
       usd="fStop", header="rays:fNumber"),
    _p("focus_distance_m", "--focus-distance-m", float, 3.0, "m",
       "planar distance in focus (an eye's accommodation distance; inf allowed for eyes)", 0, 1e6,
       open_minimum=True, allow_inf=True, usd="focusDistance", header="rays:focusDistanceM"),
    _p("sensor_width_mm", "--sensor-width-mm", float, 36.0, "mm",
       "film-back width of the camera that rendered the frame", 0.1, 1000, usd="horizontalAperture",
       header="rays:sensorWidthMm"),
    _p("blades", "--blades", int, 0, "", "aperture blades (0: circular, else 3 or more)", 0, 64, excluded=(1, 2),
       usd="rays:lens:apertureBlades", header="rays:apertureBlades"),
    _p("blade_rotation_deg", "--blade-rotation-deg", float, 0.0, "deg",
       "rotation of the polygonal aperture, counter-clockwise", -3600, 3600, usd="rays:lens:bladeRotationDeg",
       header="rays:bladeRotationDeg"),
    _p("anamorphic_squeeze", "--anamorphic-squeeze", float, 1.0, "",
       "anamorphic squeeze: bokeh this many times taller than wide in the desqueezed frame", 1, 10,
       usd="rays:lens:anamorphicSqueeze", header="rays:anamorphicSqueeze"),
)  # fmt: skip

#: What a real lens adds to the thin lens (rays_vfx.optics.real_lens).
REAL_LENS = (
    _p("lens_wavefront", "--lens-wavefront", str, None, "",
       "the lens's wavefront aberration: a wavefront file (Zernike µm over a stated pupil, as for eyes)",
       usd="rays:lens:wavefront", header="rays:lensWavefront"),
    _p("lens_design", "--lens-design", str, None, "",
       "a lens prescription (CODE V .seq, Zemax .zmx, ray-optics .roa) traced with rayoptics: its aberrations, "
       "colour and vignetting across the field", usd="rays:lens:design", header="rays:lensDesign"),
    _p("aperture_image", "--aperture-image", str, None, "",
       "an image of the aperture (EXR or PNG, grey or colour): the bokeh's shape", usd="rays:lens:bokehKernel",
       header="rays:apertureImage"),
    _p("cat_eye", "--cat-eye", float, 0.0, "",
       "optical vignetting: the barrel's disc moves this many pupil diameters at the frame's corner (0: none)",
       0, 1, usd="rays:lens:catEye", header="rays:catEye"),
    _p("lens_lca_d", "--lens-lca-d", float, 0.0, "D",
       "longitudinal chromatic aberration: blue focuses this much nearer than red (object space; green between)",
       -20, 20, usd="rays:lens:longitudinalCaDiopters", header="rays:lensLcaDiopters"),
    _p("lateral_ca", "--lateral-ca", float, 0.0, "",
       "lateral chromatic aberration: red's image scale over blue's, minus 1 (0.002: red 0.2 % larger)",
       -0.1, 0.1, usd="rays:lens:lateralCa", header="rays:lateralCa"),
)  # fmt: skip

#: An eye seeing the frame (rays_vfx.optics.eye and the RaysEyeAPI schema).
EYE = (
    _p("pupil_mm", "--pupil-mm", float, None, "mm", "simulation pupil diameter (default: the measured one)", 0.1,
       10, usd="rays:eye:pupilDiameterMm", header="rays:pupilDiameterMm"),
    _p("fov_deg", "--fov-deg", float, None, "deg", "horizontal field of view of the frame (with --eye)", 0.5, 170,
       header="rays:fovDeg"),
    _p("method", "--method", str, "ray", "", "DPSF method: ray optics (the RAYS paper) or wave optics",
       choices=DPSF_METHODS, usd="rays:eye:method", header="rays:method"),
    _p("wavelengths_nm", "--wavelengths-nm", str, "450,550,610", "nm",
       "wavelengths, comma-separated (one gives a monochromatic bank)", usd="rays:eye:wavelengthsNm",
       header="rays:wavelengthsNm"),
    _p("rx", "--rx", str, None, "",
       "a spectacle or contact-lens prescription worn in front of the eye, as written: '-2.00 -0.75 x 180' "
       "(minus or plus cylinder), '+1.50 DS', 'plano', with 'add +1.50' for the near prescription",
       usd="rays:eye:rx", header="rays:rx", per_view=True),
    _p("vertex_mm", "--vertex-mm", float, 12.0, "mm",
       "vertex distance: how far in front of the cornea the prescription's lens sits (0: a contact lens)", 0, 25,
       usd="rays:eye:vertexDistanceMm", header="rays:vertexDistanceMm"),
    _p("no_lca", "--no-lca", bool, False, "", "no longitudinal chromatic aberration"),
    _p("no_sce", "--no-sce", bool, False, "", "no Stiles-Crawford apodisation"),
)  # fmt: skip

#: One wavelength of a list (--wavelengths-nm, rays:eye:wavelengthsNm).
WAVELENGTH_NM = _p("wavelength_nm", "--wavelengths-nm", float, 555.0, "nm", "a wavelength", 380, 780)
#: Most wavelengths in one bank.
MAX_WAVELENGTHS = 31

#: The pupil a wavefront file's coefficients are stated over (an eye's, or a lens's entrance pupil).
WAVEFRONT_PUPIL_MM = _p(
    "wavefront_pupil_mm",
    "--wavefront-pupil-mm",
    float,
    6.0,
    "mm",
    "pupil diameter the coefficients are stated over",
    0.1,
    1000,
)

#: Eye attributes read from USD beside EYE's.
EYE_USD = (
    _p("measured_pupil_mm", "--measured-pupil-mm", float, 6.0, "mm", "measured pupil diameter", 0.1, 12,
       usd="rays:eye:measuredPupilDiameterMm"),
    _p("measurement_wavelength_nm", "--measurement-wavelength-nm", float, 555.0, "nm",
       "wavelength of the wavefront measurement", 380, 1100, usd="rays:eye:measurementWavelengthNm"),
    _p("accommodation_d", "--accommodation-d", float, 0.0, "D",
       "accommodation: where the eye is focused, in 1/m (time-sampled in USD, for changing focus)", 0, 30,
       usd="rays:eye:accommodationDiopters"),
    _p("stiles_crawford_rho", "--stiles-crawford-rho", float, 0.041, "1/mm2",
       "Stiles-Crawford rho: intensity weighted by 10^(-rho r^2) across the pupil (0: off)", 0, 1,
       usd="rays:eye:stilesCrawfordRho"),
)  # fmt: skip

#: How to read the depth pass.
DEPTH = (
    _p("depth_kind", "--depth-kind", str, "planar", "",
       "planar Z along the view axis, distance from the camera centre, or inverse: 1/Z, 0 at infinity (Nuke's "
       "ScanlineRender, game engines)", choices=("planar", "distance", "inverse"), usd="rays:shot:depthKind"),
    _p("depth_unit_m", "--depth-unit-m", float, 1.0, "m", "metres per depth unit (0.01 for a centimetre Z pass)",
       1e-9, 1e6, usd="rays:shot:depthUnitM"),
)  # fmt: skip

#: What the renderer takes beside the plate.
DEFOCUS = (
    _p("holdout", "--holdout", str, None, "",
       "deep EXR (or flat RGBA + Z) of an element composited later: what lies behind it is held out, "
       "pixel-sharp, where it covers the frame (a frame pattern follows the frames)", header="rays:holdout"),
    _p("aovs", "--aovs", str, "defocus", "",
       "other channels: defocused like the beauty (IDs/cryptomatte untouched), or all passed through untouched",
       choices=("defocus", "passthrough")),
)  # fmt: skip

#: Visibility through the aperture for deep input.
VISIBILITY = (
    _p("visibility", "--visibility", str, "fast", "",
       "deep input: visibility through the aperture by per-depth-interval blur (fast), or each pixel's aperture "
       "rays traced through the deep samples where an edge makes it uncertain (traced)", choices=("fast", "traced"),
       usd="rays:shot:visibility", header="rays:visibility"),
    _p("trace_rays", "--trace-rays", int, 256, "", "aperture rays per traced pixel (--visibility traced)", 16, 4096,
       usd="rays:shot:traceRays", header="rays:traceRays"),
)  # fmt: skip

#: Depth planes.
PLANES = (
    _p("coc_step_px", "--coc-step-px", float, 1.5, "px",
       "lens: largest change of blur diameter between neighbouring depth planes", 0.1, 100),
    _p("plane_step_d", "--plane-step-d", float, 0.25, "D", "eye: plane spacing in diopters", 0.01, 10),
    _p("max_planes", "--max-planes", int, 256, "", "cap on the number of planes (spacing grows past it)", 1, 1024),
)  # fmt: skip

#: The dpsf command's plane span and frame width.
BANK = (
    _p("near_d", "--near-d", float, 4.0, "D", "nearest plane", 0, 100),
    _p("far_d", "--far-d", float, 0.0, "D", "farthest plane (0 = infinity)", 0, 100),
    _p("width_px", "--width-px", int, None, "px", "image width: sets the pixel pitch", 1, 32768),
)  # fmt: skip

#: The contact-sheet command.
SHEET = (_p("columns", "--columns", int, 8, "", "thumbnails per row", 1, 64),)

ALL = LENS + REAL_LENS + EYE + (WAVEFRONT_PUPIL_MM,) + EYE_USD + DEPTH + DEFOCUS + VISIBILITY + PLANES + BANK + SHEET
BY_NAME: dict[str, Param] = {p.name: p for p in ALL}


def param(name: str) -> Param:
    return BY_NAME[name]


def default(name: str) -> Any:
    """The declared default of parameter ``name`` (what a dataclass field or keyword of the same name takes)."""
    return BY_NAME[name].default


def check(name: str, value: Any, where: str | None = None) -> Any:
    """Check ``value`` against the declaration of ``name``."""
    return BY_NAME[name].check(value, where)


def wavelengths(values: str | Iterable[Any], where: str = "--wavelengths-nm") -> tuple[float, ...]:
    """Wavelengths (nm) from a comma-separated text or a sequence, each checked, at most MAX_WAVELENGTHS."""
    items = values.split(",") if isinstance(values, str) else list(values)
    if not items or len(items) > MAX_WAVELENGTHS:
        raise InputError(f"{where}: give 1 to {MAX_WAVELENGTHS} wavelengths, got {len(items)}")
    return tuple(float(WAVELENGTH_NM.check(item.strip() if isinstance(item, str) else item, where)) for item in items)
