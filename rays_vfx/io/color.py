"""Colour management with OpenColorIO: defocus in scene-linear light; EXR stays scene-linear, other formats
are display-referred through a display/view.

* Config: ``--ocio CONFIG``, else ``$OCIO``, else the built-in ``ocio://studio-config-latest``.
* Input colorspace, the first rule that applies (``rays-vfx info`` says which one decided):
  1. ``--input-colorspace``;
  2. the file's colour tag (``oiio:ColorSpace``, OpenImageIO's and Nuke's);
  3. the file's ``chromaticities`` matched to the config's linear colourspace with those primaries (Rec.709,
     AP1, AP0, Rec.2020, P3-D65);
  4. the OpenEXR default: an untagged EXR without chromaticities has Rec.709 primaries and D65 white
     (OpenEXR, "Chromaticities" in the TechnicalIntroduction), which is what Blender, Nuke and most renderers
     write, so it is linear Rec.709;
  5. the config's ``scene_linear`` role, only where the config has no linear Rec.709 space.
  A frame not in a scene-linear colorspace is converted to the role before the blur (the blur is linear light's
  physics); a scene-linear one is blurred as it is (a 3×3 change of primaries commutes with convolution).
* Output: EXR is written scene-linear in the input's colorspace (or the role's, for display-encoded input),
  tagged ``oiio:ColorSpace`` and, for known primaries, ``chromaticities``; PNG/JPEG/TIFF/DPX get the
  display/view transform (the config's default display and its default view unless given) and are tagged with
  the display colourspace.

Every processor is built when the ColorPipeline is made, before frame 1: an unknown config, colorspace, display or
view fails at once, naming it.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import PyOpenColorIO as OCIO

from rays_vfx.errors import InputError, MissingFileError
from rays_vfx.io.exr import set_attribute, write_parts

BUILTIN_CONFIG = "ocio://studio-config-latest"
SCENE_LINEAR_SUFFIXES = (".exr",)


@dataclass(frozen=True)
class ColorOptions:
    """What the user said (None: decide from the environment, the file and the config)."""

    config: str | None = None
    input_colorspace: str | None = None
    display: str | None = None
    view: str | None = None


def load_config(name: str | None) -> tuple[OCIO.Config, str]:
    """The OCIO config named, or $OCIO, or the built-in studio config; with the name it was found by."""
    return _config(name or os.environ.get("OCIO") or BUILTIN_CONFIG, "" if name else " ($OCIO)")


@functools.lru_cache(maxsize=16)
def _config(source: str, origin: str) -> tuple[OCIO.Config, str]:
    """The config at ``source``, loaded once a process (a job's colour pipeline and its hash both ask for it:
    20-40 ms a load); ``origin`` says where the name came from, for the error."""
    if not source.startswith("ocio://") and not Path(source).is_file():
        raise MissingFileError(f"OCIO config {source!r}{origin}: no such file")
    try:
        return OCIO.Config.CreateFromFile(source), source
    except (OCIO.Exception, OCIO.ExceptionMissingFile) as error:
        raise InputError(f"OCIO config {source!r} cannot be loaded: {' '.join(str(error).split())}") from None


#: CIE xy chromaticities (R, G, B, white) of linear colourspaces, with the alias OCIO's studio and CG configs
#: give them (ocio://studio-config-latest; ACES interop IDs).
PRIMARIES = {
    "lin_rec709": (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290),
    "lin_ap1": (0.713, 0.293, 0.165, 0.830, 0.128, 0.044, 0.32168, 0.33767),
    "lin_ap0": (0.7347, 0.2653, 0.0, 1.0, 0.0001, -0.077, 0.32168, 0.33767),
    "lin_rec2020": (0.708, 0.292, 0.170, 0.797, 0.131, 0.046, 0.3127, 0.3290),
    "lin_p3d65": (0.680, 0.320, 0.265, 0.690, 0.150, 0.060, 0.3127, 0.3290),
}
#: How far (in x or y) a file's chromaticities may be from the table's and still match.
CHROMATICITY_TOLERANCE = 2e-3


def header_colour(spec) -> tuple[str | None, tuple[float, ...] | None]:
    """(colour tag, chromaticities) of an image header (OpenImageIO ImageSpec), each None if absent."""
    tag = spec.getattribute("oiio:ColorSpace")
    chromaticities = spec.getattribute("chromaticities")
    return (str(tag) if tag else None), (tuple(float(c) for c in chromaticities) if chromaticities else None)


def _primaries_alias(chromaticities: tuple[float, ...]) -> str | None:
    if len(chromaticities) != 8:
        return None
    for alias, known in PRIMARIES.items():
        if max(abs(a - b) for a, b in zip(chromaticities, known, strict=True)) <= CHROMATICITY_TOLERANCE:
            return alias
    return None


class ColorPipeline:
    """The processors one job needs, built up front."""

    def __init__(
        self,
        options: ColorOptions,
        *,
        file_colorspace: str | None,
        output_path: Path | str,
        chromaticities: tuple[float, ...] | None = None,
    ) -> None:
        self.config, self.config_name = load_config(options.config)
        role = self.config.getColorSpace(OCIO.ROLE_SCENE_LINEAR)
        if role is None:
            raise InputError(f"OCIO config {self.config_name!r} has no scene_linear role")
        self.working = role.getName()
        name, self.input_rule = self._input_rule(options.input_colorspace, file_colorspace, chromaticities)
        self.input = self._colorspace(name, "input colorspace")
        input_space = self.config.getColorSpace(self.input)
        linear = input_space.getEncoding() == "scene-linear" or self.input == self.working
        self.to_linear = None if linear else self._processor(self.input, self.working)
        self.linear_space = self.input if linear else self.working
        suffix = check_output_format(output_path)
        self.display_referred = suffix not in SCENE_LINEAR_SUFFIXES
        self.display = self.view = None
        self.to_display = None
        if not self.display_referred and (options.display or options.view):  # checked, not silently ignored
            display = options.display or self.config.getDefaultDisplay()
            if display not in self.config.getDisplays():
                raise InputError(f"OCIO display {display!r} is not in {self.config_name}")
            if options.view and options.view not in self.config.getViews(display):
                raise InputError(f"OCIO view {options.view!r} is not a view of display {display!r}")
        if self.display_referred:
            self.display = options.display or self.config.getDefaultDisplay()
            if self.display not in self.config.getDisplays():
                raise InputError(f"OCIO display {self.display!r} is not in {self.config_name}")
            self.view = options.view or self.config.getDefaultView(self.display)
            if self.view not in self.config.getViews(self.display):
                raise InputError(f"OCIO view {self.view!r} is not a view of display {self.display!r}")
            try:
                processor = self.config.getProcessor(
                    self.linear_space, self.display, self.view, OCIO.TRANSFORM_DIR_FORWARD
                )
                self.to_display = processor.getDefaultCPUProcessor()
            except (OCIO.Exception, OCIO.ExceptionMissingFile) as error:
                message = " ".join(str(error).split())
                raise InputError(
                    f"OCIO: no transform {self.linear_space} → {self.display}/{self.view}: {message}"
                ) from None

    def _input_rule(
        self, flag: str | None, tag: str | None, chromaticities: tuple[float, ...] | None
    ) -> tuple[str, str]:
        """(colourspace, the rule that chose it): see the module docstring."""
        if flag:
            return flag, "--input-colorspace"
        if tag:
            return tag, "the file's colour tag (oiio:ColorSpace)"
        if chromaticities is not None:
            alias = _primaries_alias(chromaticities)
            if alias is None or self.config.getColorSpace(alias) is None:
                raise InputError(
                    f"the file's chromaticities {tuple(round(c, 4) for c in chromaticities)} match no linear "
                    f"colourspace of {self.config_name}: give --input-colorspace"
                )
            return alias, "the file's chromaticities"
        if self.config.getColorSpace("lin_rec709") is not None:
            return "lin_rec709", "the OpenEXR default (no tag, no chromaticities: linear Rec.709)"
        return self.working, "the config's scene_linear role"

    def _colorspace(self, name: str, what: str) -> str:
        space = self.config.getColorSpace(name)
        if space is None:
            raise InputError(f"OCIO {what} {name!r} is not in {self.config_name} (give --input-colorspace)")
        return space.getName()

    def _processor(self, source: str, target: str):
        try:
            return self.config.getProcessor(source, target).getDefaultCPUProcessor()
        except (OCIO.Exception, OCIO.ExceptionMissingFile) as error:  # a missing LUT file, a broken transform
            message = " ".join(str(error).split())
            raise InputError(f"OCIO: no transform {source} → {target} in {self.config_name}: {message}") from None

    def linearise(self, rgba: np.ndarray) -> np.ndarray:
        """Premultiplied RGBA in the input colorspace → scene-linear (unchanged if it already is)."""
        if self.to_linear is None:
            return rgba
        return _apply_unpremultiplied(self.to_linear, rgba)

    def for_display(self, rgba: np.ndarray) -> np.ndarray:
        """Scene-linear premultiplied RGBA → display-referred, straight (unassociated) alpha."""
        return _apply_unpremultiplied(self.to_display, rgba, keep_straight=True)

    def write(
        self,
        path: Path | str,
        rgba: np.ndarray,
        attributes: dict[str, str | float | int],
        write_exr: Callable[..., None],
    ) -> None:
        """Write a scene-linear premultiplied result: display-referred through the view, or as EXR through
        ``write_exr(attributes=...)`` (tagged with the scene-linear colorspace)."""
        if self.display_referred:
            space = self.config.getDisplayViewColorSpaceName(self.display, self.view) or self.display
            write_display(path, self.for_display(rgba), attributes | {"oiio:ColorSpace": space})
        else:
            write_exr(attributes=attributes | self.linear_tags())

    def linear_tags(self) -> dict:
        """Header attributes of a scene-linear EXR output: the colourspace's name and, for known primaries,
        the OpenEXR ``chromaticities`` (float[8]) every reader understands."""
        tags: dict = {"oiio:ColorSpace": self.linear_space}
        for alias, known in PRIMARIES.items():
            space = self.config.getColorSpace(alias)
            if space is not None and space.getName() == self.linear_space:
                tags["chromaticities"] = known
        return tags

    def describe(self) -> str:
        out = f"display {self.display} / view {self.view}" if self.display_referred else f"EXR in {self.linear_space}"
        return f"OCIO {self.config_name}: input {self.input}, blur in {self.linear_space}, {out}"


def _apply_unpremultiplied(processor, rgba: np.ndarray, *, keep_straight: bool = False) -> np.ndarray:
    """Apply a colour processor to the colour of premultiplied RGBA (divided by alpha where alpha > 0)."""
    alpha = rgba[..., 3:4]
    straight = np.where(alpha > 0, rgba[..., :3] / np.maximum(alpha, 1e-12), rgba[..., :3])
    image = np.ascontiguousarray(np.concatenate([straight, alpha], axis=-1), dtype=np.float32)
    processor.applyRGBA(image)
    if not keep_straight:
        image[..., :3] *= alpha
    return image


#: Pixel format of display-referred outputs by extension (OpenImageIO chooses the writer from the extension).
_DISPLAY_FORMATS = {".png": oiio.UINT8, ".jpg": oiio.UINT8, ".jpeg": oiio.UINT8, ".tif": oiio.UINT16,
                    ".tiff": oiio.UINT16, ".dpx": oiio.UINT16}  # fmt: skip


def write_display(path: Path | str, straight_rgba: np.ndarray, attributes: dict[str, str | float | int]) -> None:
    """Write a display-referred image (straight alpha) atomically; JPEG and DPX get RGB only."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _DISPLAY_FORMATS:
        raise InputError(f"{path}: unsupported output format {suffix!r} (use .exr, .png, .jpg, .tif or .dpx)")
    channels = 3 if suffix in (".jpg", ".jpeg", ".dpx") else 4
    height, width = straight_rgba.shape[:2]
    spec = oiio.ImageSpec(width, height, channels, _DISPLAY_FORMATS[suffix])
    spec.attribute("oiio:UnassociatedAlpha", 1)
    if suffix == ".dpx":
        spec.attribute("oiio:BitsPerSample", 10)
    for key, value in attributes.items():
        set_attribute(spec, key, value)
    write_parts(path, [spec], [np.clip(straight_rgba[..., :channels], 0, 1)])


def pipeline_for(options: ColorOptions, header, output_path: Path | str) -> ColorPipeline:
    """The colour processors for an input whose (colour part's) header is ``header`` (None: untagged), written to
    ``output_path`` (its suffix decides scene-linear or display-referred); cached, so every frame of a job shares
    one set of processors."""
    tag, chromaticities = header_colour(header) if header is not None else (None, None)
    return _pipeline(options, tag, chromaticities, Path(output_path).suffix.lower())


@functools.lru_cache(maxsize=32)
def _pipeline(options: ColorOptions, tag, chromaticities, suffix: str) -> ColorPipeline:
    return ColorPipeline(options, file_colorspace=tag, chromaticities=chromaticities, output_path=f"x{suffix}")


@functools.lru_cache(maxsize=16)
def config_identity(name: str | None) -> str:
    """The content identity (OCIO cache ID) of the config ``name`` resolves to (None: $OCIO or the built-in)."""
    config, source = load_config(name)
    return f"{source}:{config.getCacheID()}"


def describe_input_colorspace(header, config: str | None = None) -> str:
    """Which colourspace an input with ``header`` is read in, and the rule that decided (for ``info``)."""
    pipeline = pipeline_for(ColorOptions(config=config), header, "x.exr")
    return f"{pipeline.input} (by {pipeline.input_rule}; config {pipeline.config_name})"


def check_output_format(path: Path | str) -> str:
    """The output's suffix (lower case), if rays_vfx writes that format; else an error naming the file."""
    suffix = Path(path).suffix.lower()
    if suffix not in SCENE_LINEAR_SUFFIXES and suffix not in _DISPLAY_FORMATS:
        raise InputError(f"{path}: unsupported output format {suffix!r} (use .exr, .png, .jpg, .tif or .dpx)")
    return suffix
