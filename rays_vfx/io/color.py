"""Colour management with OpenColorIO: defocus in scene-linear light; EXR stays scene-linear, other formats
are display-referred through a display/view.

* Config: ``--ocio CONFIG``, else ``$OCIO``, else the built-in ``ocio://studio-config-latest``.
* Input colorspace: ``--input-colorspace``, else the EXR's ``oiio:ColorSpace`` attribute, else the config's
  ``scene_linear`` role. A frame not in a scene-linear colorspace is converted to the role before the blur (the
  blur is linear light's physics); a scene-linear one is blurred as it is (a 3×3 change of primaries commutes
  with convolution).
* Output: EXR is written scene-linear in the input's colorspace (or the role's, for display-encoded input) and
  tagged ``oiio:ColorSpace``; PNG/JPEG/TIFF/DPX get the display/view transform (the config's default display and
  its default view unless given).

Every processor is built when the ColorPipeline is made, before frame 1: an unknown config, colorspace, display or
view fails at once, naming it.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import PyOpenColorIO as OCIO

from rays_vfx.errors import InputError
from rays_vfx.io.exr import write_parts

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
    source = name or os.environ.get("OCIO") or BUILTIN_CONFIG
    try:
        return OCIO.Config.CreateFromFile(source), source
    except (OCIO.Exception, OCIO.ExceptionMissingFile) as error:
        raise InputError(f"OCIO config {source!r} cannot be loaded: {str(error).strip()}") from None


class ColorPipeline:
    """The processors one job needs, built up front."""

    def __init__(self, options: ColorOptions, *, file_colorspace: str | None, output_path: Path | str) -> None:
        self.config, self.config_name = load_config(options.config)
        role = self.config.getColorSpace(OCIO.ROLE_SCENE_LINEAR)
        if role is None:
            raise InputError(f"OCIO config {self.config_name!r} has no scene_linear role")
        self.working = role.getName()
        self.input = self._colorspace(options.input_colorspace or file_colorspace or self.working, "input colorspace")
        input_space = self.config.getColorSpace(self.input)
        linear = input_space.getEncoding() == "scene-linear" or self.input == self.working
        self.to_linear = None if linear else self._processor(self.input, self.working)
        self.linear_space = self.input if linear else self.working
        self.display_referred = Path(output_path).suffix.lower() not in SCENE_LINEAR_SUFFIXES
        self.display = self.view = None
        self.to_display = None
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
            except OCIO.Exception as error:
                raise InputError(
                    f"OCIO: no transform {self.linear_space} → {self.display}/{self.view}: {error}"
                ) from None
            self.to_display = processor.getDefaultCPUProcessor()

    def _colorspace(self, name: str, what: str) -> str:
        space = self.config.getColorSpace(name)
        if space is None:
            raise InputError(f"OCIO {what} {name!r} is not in {self.config_name} (give --input-colorspace)")
        return space.getName()

    def _processor(self, source: str, target: str):
        return self.config.getProcessor(source, target).getDefaultCPUProcessor()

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
            write_display(path, self.for_display(rgba), attributes)
        else:
            write_exr(attributes=attributes | {"oiio:ColorSpace": self.linear_space})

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
        spec.attribute(key, value)
    write_parts(path, [spec], [np.clip(straight_rgba[..., :channels], 0, 1)])
