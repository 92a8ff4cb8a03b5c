"""The rays_vfx USD schema plugin folder (plugInfo.json + generatedSchema.usda, generated from schema.usda).

Other applications find it through ``PXR_PLUGINPATH_NAME=<this folder>`` (the folder, or its plugInfo.json).
rays_vfx registers it itself when :mod:`rays_vfx.io.usd.schemas` is imported.
"""

from pathlib import Path

PLUGIN_DIR = Path(__file__).resolve().parent
