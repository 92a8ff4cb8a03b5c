"""The batch-node protocol, after Gaffer's TaskNodes: typed plugs with defaults and documentation, a content hash
over everything that affects the output (the cache key and the task's identity), and an execute step per frame.

A node type is a class with ``plugs`` (name → :class:`Plug`), an ``inputs`` tuple (names of upstream results it
consumes) and ``compute(params, inputs, frame)``. Node types are found through the ``rays_vfx.nodes`` entry-point
group (built-ins are registered the same way as third-party nodes, see pyproject.toml) and through manifests:
JSON files ``{"nodes": {"Name": "module:Class"}}`` listed in ``$RAYS_NODE_MANIFESTS`` (path separator). Later
sources win: entry points, then manifests in order. A node that fails to load is logged and skipped.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import logging
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, ClassVar

from rays_vfx import params
from rays_vfx.errors import InputError, RaysError
from rays_vfx.io.documents import read_json

LOG = logging.getLogger("rays_vfx.nodes")
ENTRY_POINT_GROUP = "rays_vfx.nodes"


@dataclass(frozen=True)
class Plug:
    """A typed parameter: its type, default and documentation; ``check`` (value, where) → value validates it
    (a declared parameter's range). ``per_frame`` plugs make the hash frame-specific."""

    type: type
    default: Any
    doc: str
    per_frame: bool = False
    check: Callable[[Any, str], Any] | None = None

    @classmethod
    def declared(cls, name: str, **overrides: Any) -> Plug:
        """The plug of a parameter declared in :mod:`rays_vfx.params`: its type, default, documentation and
        range check."""
        declared = params.param(name)
        fields = {
            "type": declared.kind,
            "default": declared.default,
            "doc": declared.help_text(),
            "check": declared.check,
        } | overrides
        return cls(**fields)


class Node:
    """Base of batch nodes. Subclasses set ``plugs``, ``inputs`` and implement ``compute``."""

    plugs: ClassVar[dict[str, Plug]] = {}
    inputs: ClassVar[tuple[str, ...]] = ()
    #: Inputs a graph may leave unwired (the node's compute then finds them missing from its inputs).
    optional_inputs: ClassVar[tuple[str, ...]] = ()
    #: Whether the output depends on the frame number itself (Read of a sequence, Write, time-sampled optics).
    frame_dependent: ClassVar[bool] = True
    #: Plugs that do not change the output's content (a Write's path says where, not what).
    unhashed: ClassVar[frozenset[str]] = frozenset()
    #: Whether an executor may compute this node (one without inputs) for the next frame on a background thread
    #: while the current frame renders (a Read: decoding releases the GIL).
    prefetch: ClassVar[bool] = False

    def __init__(self, **params: Any) -> None:
        unknown = set(params) - set(self.plugs)
        if unknown:
            raise InputError(f"{type(self).__name__}: unknown parameter(s) {sorted(unknown)}")
        self.params = {name: params.get(name, plug.default) for name, plug in self.plugs.items()}
        for name, value in self.params.items():
            plug = self.plugs[name]
            where = f"{type(self).__name__}.{name}"
            if value is None and plug.default is not None:
                raise InputError(f"{where}: expected {plug.type.__name__}, got null")
            if value is not None and not isinstance(value, plug.type):
                if not (plug.type is float and isinstance(value, int) and not isinstance(value, bool)):
                    raise InputError(f"{where}: expected {plug.type.__name__}, got {value!r}")
                value = self.params[name] = float(value)
            if value is not None and plug.check is not None:
                self.params[name] = plug.check(value, where)

    def hash(self, frame: int, input_hashes: Mapping[str, str]) -> str:
        """Content hash of this node's output at ``frame``: type, parameters and upstream hashes; the frame only
        if the output depends on it."""
        digest = hashlib.sha1(type(self).__qualname__.encode())
        hashed = {k: v for k, v in self.params.items() if k not in self.unhashed}
        digest.update(json.dumps(hashed, sort_keys=True, default=str).encode())
        for name in sorted(input_hashes):
            digest.update(f"{name}={input_hashes[name]}".encode())
        if self.depends_on_frame():
            digest.update(str(frame).encode())
        return digest.hexdigest()

    def depends_on_frame(self) -> bool:
        """Whether the output changes with the frame number (by default ``frame_dependent``)."""
        return self.frame_dependent

    def reads(self, frame: int) -> list[Path]:
        """Files this node reads at ``frame`` (a graph refuses to write over any of them)."""
        return []

    def sequences(self) -> list[str]:
        """Frame patterns this node reads a file of at every frame (their folders are listed once per job)."""
        return []

    def writes(self, frame: int) -> list[Path]:
        """Files this node writes at ``frame``."""
        return []

    def compute(self, inputs: Mapping[str, Any], frame: int) -> Any:  # pragma: no cover - interface
        raise NotImplementedError


def discover_nodes() -> dict[str, type[Node]]:
    """Every node type available: entry points, then manifests; broken ones are logged and skipped."""
    found: dict[str, type[Node]] = {}
    for entry in entry_points(group=ENTRY_POINT_GROUP):
        _register(found, entry.name, entry.load, f"entry point {entry.value}")
    for manifest in filter(None, os.environ.get("RAYS_NODE_MANIFESTS", "").split(os.pathsep)):
        try:
            listed = read_json(manifest, "node manifest")["nodes"]
            if not isinstance(listed, dict):
                raise TypeError("'nodes' must be an object of node name → 'module:Class'")
        except (RaysError, KeyError, TypeError) as error:
            LOG.warning("node manifest %s skipped: %s", manifest, error)
            continue
        for name, target in listed.items():
            _register(found, name, lambda target=target: _import(target), f"manifest {manifest}")
    return found


def _import(target: str) -> type:
    module, _, attribute = target.partition(":")
    return getattr(importlib.import_module(module), attribute)


def _register(found: dict[str, type[Node]], name: str, load: Callable[[], Any], where: str) -> None:
    try:
        node_type = load()
        if not (isinstance(node_type, type) and issubclass(node_type, Node)):
            raise TypeError(f"{node_type!r} is not a rays_vfx Node")
    except Exception as error:  # a broken plugin must not take the host down
        LOG.warning("node %s from %s skipped: %s", name, where, error)
        return
    found[name] = node_type
