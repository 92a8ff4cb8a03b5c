"""The eye presets shipped in ``rays_vfx/data/eyes.json`` (JSON only, cheap to import: the command line lists
them in its help)."""

from __future__ import annotations

import functools
import json
from importlib import resources
from typing import Any


@functools.cache
def presets() -> dict[str, dict[str, Any]]:
    """Preset name → its wavefront entry (with source and licence note)."""
    return json.loads(resources.files("rays_vfx").joinpath("data/eyes.json").read_text())["presets"]


def preset_names() -> list[str]:
    return sorted(presets())
