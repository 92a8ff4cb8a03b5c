"""Aberrometer data → Wavefront: Zernike tables (JSON, CSV), Shack-Hartmann spot data (JSON), and presets.

JSON Zernike table (the entry format of ``rays_vfx/data/eyes.json``, one entry per file; a ``terms`` field, the
data's conditions of use, is logged whenever the file is read)::

    {"ordering": "OSA/ANSI", "pupil_diameter_mm": 6.0, "wavelength_nm": 555, "units": "um",
     "coefficients": {"2,0": 0.12, "2,-2": -0.03, ...}}        # keys "n,m" or OSA/ANSI j ("4")

``ordering`` may also be "Noll" (1-based j). CSV: ``# key: value`` header lines for the same fields, then rows
``n,m,coefficient_um`` or ``j,coefficient_um``.

Shack-Hartmann JSON::

    {"kind": "shack_hartmann", "pupil_diameter_mm": 6.0, "lenslet_pitch_mm": 0.3,
     "lenslet_focal_length_mm": 7.0, "max_order": 6, "wavelength_nm": 840,
     "lenslets": [[x_mm, y_mm, dx_um, dy_um], ...]}            # spot displacements; or "slopes_mrad": [[x, y, sx, sy]]

The spot displacement d (µm) behind a lenslet of focal length f (mm) is a wavefront slope d/f (µm/mm = mrad).
"""

from __future__ import annotations

import csv
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from rays_vfx import params
from rays_vfx.errors import InputError, MissingFileError
from rays_vfx.io.documents import read_json
from rays_vfx.io.presets import presets as all_presets
from rays_vfx.optics.wavefront import MAX_ZERNIKE_ORDER, Wavefront, fit_slopes
from rays_vfx.optics.zernike import nm_from_ansi, nm_from_noll

_UNITS_UM = {"um", "µm", "micrometres", "micrometers", "microns"}

log = logging.getLogger(__name__)


def load_wavefront(spec: str | Path) -> tuple[Wavefront, str]:
    """A preset name or a file (JSON Zernike table, CSV table, Shack-Hartmann JSON) → (Wavefront, description)."""
    presets = all_presets()
    if str(spec) in presets:
        entry = presets[str(spec)]
        return _from_entry(entry, f"preset '{spec}'"), f"preset {spec}: {entry['condition']} ({entry['source']})"
    path = Path(spec)
    if not path.is_file():
        raise MissingFileError(f"{path}: no such eye file (and not a preset: {', '.join(sorted(presets))})")
    if path.suffix.lower() == ".csv":
        return _from_entry(_read_csv(path), str(path)), str(path)
    entry = read_json(path, "JSON wavefront file")
    if not isinstance(entry, dict):
        raise InputError(f"{path}: expected a JSON object")
    if isinstance(entry.get("terms"), str):  # data with conditions of use (an optional data set's eyes)
        log.warning("%s: %s", path, entry["terms"])
    if entry.get("kind") == "shack_hartmann":
        wavefront, residual = _from_shack_hartmann(entry, str(path))
        return wavefront, f"{path} (Shack-Hartmann fit, RMS slope residual {residual:.3g} mrad)"
    return _from_entry(entry, str(path)), str(path)


#: How each numeric field of a wavefront or Shack-Hartmann file is checked (declarations in rays_vfx.params).
_FIELDS = {"pupil_diameter_mm": "wavefront_pupil_mm", "wavelength_nm": "measurement_wavelength_nm"}
_LENSLET_FOCAL_MM = (0.01, 1000.0)


def _number(entry: dict[str, Any], key: str, where: str, *, required: bool = True) -> float | None:
    value = entry.get(key)
    if value is None:
        if required:
            raise InputError(f"{where}: missing '{key}'")
        return None
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise InputError(f"{where}: '{key}' must be a number, got {value!r}")
    if key in _FIELDS:
        return float(params.check(_FIELDS[key], value, f"{where}: '{key}'"))
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{where}: '{key}' must be a number, got {value!r}") from None
    low, high = _LENSLET_FOCAL_MM
    if not (math.isfinite(number) and low <= number <= high):
        raise InputError(f"{where}: '{key}' must be in [{low:g}, {high:g}], got {value!r}")
    return number


def _from_entry(entry: dict[str, Any], where: str) -> Wavefront:
    pupil = _number(entry, "pupil_diameter_mm", where)
    wavelength = _number(entry, "wavelength_nm", where, required=False)
    units = str(entry.get("units", "um")).strip().lower()
    if units not in _UNITS_UM:
        raise InputError(f"{where}: coefficients must be in micrometres, got units '{entry.get('units')}'")
    ordering = str(entry.get("ordering", "")).replace(" ", "").upper()
    if ordering.startswith("OSA") or ordering.startswith("ANSI"):
        from_j = nm_from_ansi
    elif ordering == "NOLL":
        from_j = nm_from_noll
    else:
        raise InputError(f"{where}: 'ordering' must be 'OSA/ANSI' or 'Noll', got {entry.get('ordering')!r}")
    raw = entry.get("coefficients")
    if not isinstance(raw, dict):
        raise InputError(f"{where}: 'coefficients' must be an object of index → µm")
    coefficients: dict[tuple[int, int], float] = {}
    for key, value in raw.items():
        nm = _parse_index(str(key), from_j, where)
        try:
            coefficients[nm] = coefficients.get(nm, 0.0) + float(value)
        except (TypeError, ValueError):
            raise InputError(f"{where}: coefficient {key} is not a number: {value!r}") from None
    return Wavefront(coefficients, pupil, wavelength, source=where)  # type: ignore[arg-type]


def _parse_index(key: str, from_j, where: str) -> tuple[int, int]:
    try:
        if "," in key:
            n, m = (int(part) for part in key.split(","))
            return n, m
        return from_j(int(key))
    except (ValueError, InputError):
        raise InputError(f"{where}: bad Zernike index {key!r} (use 'n,m' or a single index)") from None


def _read_csv(path: Path) -> dict[str, Any]:
    entry: dict[str, Any] = {"coefficients": {}}
    rows = []
    for line in path.read_text().splitlines():
        stripped = line.strip()
        if stripped.startswith("#") and ":" in stripped:
            key, value = stripped[1:].split(":", 1)
            entry[key.strip()] = value.strip()
        elif stripped and not stripped.startswith("#"):
            rows.append(stripped)
    for row in csv.reader(rows):
        cells = [c.strip() for c in row]
        if not cells or not cells[-1] or cells[0].lower() in ("n", "j"):
            continue  # header
        index = ",".join(cells[:-1])
        entry["coefficients"][index] = cells[-1]
    return entry


def _from_shack_hartmann(entry: dict[str, Any], where: str) -> tuple[Wavefront, float]:
    pupil = _number(entry, "pupil_diameter_mm", where)
    order = entry.get("max_order", 6)
    if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order <= MAX_ZERNIKE_ORDER:
        raise InputError(f"{where}: 'max_order' must be a whole number in [1, {MAX_ZERNIKE_ORDER}], got {order!r}")
    key = "slopes_mrad" if "slopes_mrad" in entry else "lenslets"
    try:
        data = np.asarray(entry.get(key, []), dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{where}: '{key}' must be rows of four numbers [x_mm, y_mm, dx, dy]") from None
    scale = 1.0 if key == "slopes_mrad" else 1.0 / _number(entry, "lenslet_focal_length_mm", where)  # µm/mm = mrad
    if data.ndim != 2 or data.shape[1] != 4 or not np.all(np.isfinite(data)) or np.any(np.abs(data) > 1e6):
        raise InputError(f"{where}: lenslet data must be finite rows [x_mm, y_mm, dx, dy]")
    wavefront, residual = fit_slopes(
        data[:, 0],
        data[:, 1],
        data[:, 2] * scale,
        data[:, 3] * scale,
        pupil_diameter_mm=pupil,
        max_order=order,
        source=where,
    )
    wavelength = _number(entry, "wavelength_nm", where, required=False)
    return Wavefront(wavefront.coefficients_um, wavefront.pupil_diameter_mm, wavelength, where), residual
