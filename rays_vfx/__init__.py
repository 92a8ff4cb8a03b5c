"""rays_vfx: physically based defocus of scene-linear images with depth, through a camera lens or a measured human
eye (Barsky et al., "RAYS: Render As You See": depth planes uniform in diopters, a bank of depth point-spread
functions, per-plane blur with occlusion handled).

The Python API (:mod:`rays_vfx.api`)::

    import rays_vfx
    out = rays_vfx.defocus(rgba, depth_m, focal_length_mm=50, fstop=2, focus_distance_m=3, sensor_width_mm=36)
    report = rays_vfx.render("plate.####.exr", "dof.####.exr", frames="1001-1010", usd="shot.usda")

Keywords are the command line's flags (``rays-vfx render --help``) with underscores. Importing the package
loads nothing heavy (each name is imported when first used) and changes nothing in the host process: limits,
thread policy and signal handling are applied only by the command line and the executors' worker processes.
"""

from __future__ import annotations

import importlib
import logging
from typing import TYPE_CHECKING, Any

#: Bumped whenever pixels change; resume also hashes the package's own source (rays_vfx.io.hashing).
__version__ = "0.2.0"

#: The public names and the modules they live in (imported on first use).
_PUBLIC = {
    "defocus": "rays_vfx.api",
    "render": "rays_vfx.api",
    "make_optics": "rays_vfx.api",
    "build_bank": "rays_vfx.api",
    "run_graph": "rays_vfx.api",
    "RenderReport": "rays_vfx.commands",
    "ThinLens": "rays_vfx.optics.lens",
    "RealLens": "rays_vfx.optics.real_lens",
    "Eye": "rays_vfx.optics.eye",
    "EyeView": "rays_vfx.optics.eye",
    "DpsfBank": "rays_vfx.dpsf.bank",
    "FieldBank": "rays_vfx.renderer.field",
    "save_bank": "rays_vfx.dpsf.bank_file:write_bank",
    "load_bank": "rays_vfx.dpsf.bank_file:read_bank",
    "DeepFrame": "rays_vfx.io.deep",
    "read_deep": "rays_vfx.io.deep",
    "Graph": "rays_vfx.pipeline.graph",
    "build_graph": "rays_vfx.pipeline.graph",
    "load_graph": "rays_vfx.pipeline.graph",
    "RaysError": "rays_vfx.errors",
    "InputError": "rays_vfx.errors",
    "MissingFileError": "rays_vfx.errors",
    "OutputError": "rays_vfx.errors",
    "ServiceError": "rays_vfx.errors",
    "NumericalError": "rays_vfx.errors",
}
__all__ = [  # the public surface (the names of _PUBLIC; tests/test_api.py holds them to it)
    "__version__",
    "defocus",
    "render",
    "make_optics",
    "build_bank",
    "run_graph",
    "RenderReport",
    "ThinLens",
    "RealLens",
    "Eye",
    "EyeView",
    "DpsfBank",
    "FieldBank",
    "save_bank",
    "load_bank",
    "DeepFrame",
    "read_deep",
    "Graph",
    "build_graph",
    "load_graph",
    "RaysError",
    "InputError",
    "MissingFileError",
    "OutputError",
    "ServiceError",
    "NumericalError",
]

logging.getLogger("rays_vfx").addHandler(logging.NullHandler())  # a host's logging decides what is shown


def __getattr__(name: str) -> Any:
    if name not in _PUBLIC:
        raise AttributeError(f"module 'rays_vfx' has no attribute {name!r}")
    module, _, attribute = _PUBLIC[name].partition(":")
    value = getattr(importlib.import_module(module), attribute or name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))


if TYPE_CHECKING:  # for type checkers and editors: the same names, imported eagerly
    from rays_vfx.api import build_bank, defocus, make_optics, render, run_graph
    from rays_vfx.commands import RenderReport
    from rays_vfx.dpsf.bank import DpsfBank
    from rays_vfx.dpsf.bank_file import read_bank as load_bank
    from rays_vfx.dpsf.bank_file import write_bank as save_bank
    from rays_vfx.errors import InputError, MissingFileError, NumericalError, OutputError, RaysError, ServiceError
    from rays_vfx.io.deep import DeepFrame, read_deep
    from rays_vfx.optics.eye import Eye, EyeView
    from rays_vfx.optics.lens import ThinLens
    from rays_vfx.optics.real_lens import RealLens
    from rays_vfx.pipeline.graph import Graph, build_graph, load_graph
    from rays_vfx.renderer.field import FieldBank
