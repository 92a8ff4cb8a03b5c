"""The camera and lens a frame says it was shot with, in the standard attributes OpenEXR 3.2 added (OpenEXR
"Standard Attributes": ``focus`` in metres, ``aperture`` as an f-number, ``effectiveFocalLength``,
``pinholeFocalLength`` and ``nominalFocalLength`` in mm, ``sensorOverallDimensions`` in mm), read into the thin
lens's parameters and written back with the lens a render used.

OpenImageIO reads ``aperture`` as ``FNumber``; both names are accepted. Of the focal lengths, the effective one
(the lens's own, with focus breathing) is preferred, then the pinhole and the nominal one. ``tStop`` (light
transmission, not depth of field), ``entrancePupilOffset``, ``sensorPhotositePitch`` and ``sensorCenterOffset``
do not change the blur and are not read.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rays_vfx import params

#: Thin-lens parameter → the attributes that may carry it, in order of preference.
SOURCES: dict[str, tuple[str, ...]] = {
    "focal_length_mm": ("effectiveFocalLength", "pinholeFocalLength", "nominalFocalLength"),
    "f_number": ("aperture", "FNumber"),
    "focus_distance_m": ("focus",),
    "sensor_width_mm": ("sensorOverallDimensions",),
}


def lens_in_header(header: Any, where: str) -> dict[str, tuple[float, str]]:
    """The thin-lens parameters the header's standard attributes give: name → (value, attribute), each checked
    against its declaration (an error names the file and the attribute)."""
    found: dict[str, tuple[float, str]] = {}
    for name, attributes in SOURCES.items():
        for attribute in attributes:
            value = header.getattribute(attribute) if header is not None else None
            if value is None:
                continue
            if name == "sensor_width_mm" and not isinstance(value, int | float):  # (width, height)
                value = value[0]
            attribute = "aperture" if attribute == "FNumber" else attribute  # (OpenEXR's name for it)
            found[name] = (params.check(name, value, f"{where}: attribute {attribute}"), attribute)
            break
    return found


def describe(found: Mapping[str, tuple[float, str]]) -> str:
    """What :func:`lens_in_header` found, for ``info`` and the log."""
    return ", ".join(
        f"{params.param(name).flag} {value:g} (from {attribute})" for name, (value, attribute) in found.items()
    )


def lens_attributes(lens: Any, film_aspect: float) -> dict[str, float | tuple[float, float]]:
    """The standard attributes of the thin lens a frame was rendered with (``film_aspect``: height / width of
    its display window, for the sensor's height)."""
    return {
        "focus": float(lens.focus_distance_m),
        "aperture": float(lens.f_number),
        "effectiveFocalLength": float(lens.focal_length_mm),
        "sensorOverallDimensions": (float(lens.sensor_width_mm), float(lens.sensor_width_mm * film_aspect)),
    }
