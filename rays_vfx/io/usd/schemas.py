"""The rays USD schemas (``usd_schemas/``: RaysEyeAPI, RaysLensAPI, RaysShotAPI), registered when this module is
imported. Registration after USD's schema registry has been built silently does nothing, so reading never depends
on it: applied schemas are read from the prims' ``apiSchemas`` and unauthored attributes take the schema's own
defaults, read from ``generatedSchema.usda``."""

from __future__ import annotations

import functools

from pxr import Plug, Sdf, Usd

from rays_vfx.errors import InputError
from rays_vfx.usd_schemas import PLUGIN_DIR

RAYS_SCHEMAS = ("RaysEyeAPI", "RaysLensAPI", "RaysShotAPI")


def register_schemas() -> bool:
    """Register the rays schemas with USD; returns whether USD knows them. Registration only takes effect
    before USD's schema registry is first built (the first stage opened or created); reading does not depend on
    it (:func:`has_api` and :func:`schema_default` fall back on the schema files themselves)."""
    Plug.Registry().RegisterPlugins(str(PLUGIN_DIR))
    return Usd.SchemaRegistry().FindAppliedAPIPrimDefinition("RaysEyeAPI") is not None


register_schemas()  # where this module is imported before any stage, USD itself knows the schemas


@functools.cache
def _schema_defaults() -> dict[str, object]:
    """Attribute name → fallback value of every rays schema attribute, from generatedSchema.usda."""
    layer = Sdf.Layer.FindOrOpen(str(PLUGIN_DIR / "generatedSchema.usda"))
    defaults: dict[str, object] = {}
    for prim in layer.rootPrims:
        for attribute in prim.attributes:
            defaults[attribute.name] = attribute.default
    return defaults


def applied_schemas(prim: Usd.Prim) -> list[str]:
    """API schema names applied to ``prim``, as authored (whether or not USD has them registered)."""
    listed = prim.GetMetadata("apiSchemas")
    authored = list(listed.ApplyOperations([])) if listed else []
    return list(dict.fromkeys([*prim.GetAppliedSchemas(), *authored]))


def has_api(prim: Usd.Prim, schema: str) -> bool:
    return schema in applied_schemas(prim)


def _check_applied_schemas(prim: Usd.Prim, stage_path: str) -> None:
    """A prim naming an API schema that is not registered is an error (USD would silently ignore it)."""
    registry = Usd.SchemaRegistry()
    for name in applied_schemas(prim):
        if name not in RAYS_SCHEMAS and registry.FindAppliedAPIPrimDefinition(name.split(":")[0]) is None:
            raise InputError(f"{stage_path}: prim {prim.GetPath()} applies unregistered schema '{name}'")
