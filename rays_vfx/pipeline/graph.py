"""Graph files: nodes wired by name, run frame by frame, results cached by node hash.

A graph is JSON (schema label ``rays_vfx.Graph.1``)::

    {"schema": "rays_vfx.Graph.1",
     "nodes": {"read":    {"type": "Read", "params": {"path": "in.####.exr"}},
               "lens":    {"type": "Camera", "params": {"usd": "shot.usda"}},
               "bank":    {"type": "DPSFBank", "inputs": {"optics": "lens", "frame": "read"}},
               "defocus": {"type": "Defocus", "inputs": {"frame": "read", "bank": "bank"}},
               "write":   {"type": "Write", "params": {"path": "out.####.exr"},
                           "inputs": {"image": "defocus", "frame": "read", "optics": "lens"}}},
     "outputs": ["write"]}

Relative paths in parameters named ``path`` or ``usd`` are resolved against the graph file's folder.
"""

from __future__ import annotations

import graphlib
import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rays_vfx.errors import InputError
from rays_vfx.io.paths import refuse_overwriting_inputs
from rays_vfx.pipeline.node import Node, discover_nodes

SCHEMA = "rays_vfx.Graph.1"
#: Most nodes in one graph.
MAX_NODES = 10_000


@dataclass
class Graph:
    """Nodes by name, their wiring (plug → upstream node) and the nodes whose results are wanted."""

    nodes: dict[str, Node]
    wiring: dict[str, dict[str, str]]
    outputs: list[str]

    def order(self) -> list[str]:
        """Nodes upstream first (graphlib's topological sort); a cycle or a dangling input is an error naming the
        node."""
        for name, wiring in self.wiring.items():
            for plug, upstream in wiring.items():
                if upstream not in self.nodes:
                    raise InputError(f"graph: node '{name}' input '{plug}' names unknown node '{upstream}'")
        for name in self.outputs:
            if name not in self.nodes:
                raise InputError(f"graph: unknown output node '{name}'")
        needed, pending = set(), list(self.outputs)
        while pending:
            name = pending.pop()
            if name not in needed:
                needed.add(name)
                pending.extend(self.wiring.get(name, {}).values())
        sorter = graphlib.TopologicalSorter({n: set(self.wiring.get(n, {}).values()) for n in needed})
        try:
            return list(sorter.static_order())
        except graphlib.CycleError as error:
            raise InputError(f"graph: cycle through node '{error.args[1][0]}'") from None

    def check_outputs(self, frames: list[int]) -> None:
        """Refuse a graph whose nodes would write over a file its nodes read (at any of ``frames``)."""
        order = self.order()
        reads = [path for name in order for frame in frames for path in self.nodes[name].reads(frame)]
        writes = [path for name in order for frame in frames for path in self.nodes[name].writes(frame)]
        refuse_overwriting_inputs(reads, writes)

    def run(self, frames: list[int], cache: dict[str, Any] | None = None) -> Iterator[tuple[int, dict[str, Any]]]:
        """Evaluate the graph per frame; a node whose hash was seen before reuses its cached result."""
        cache = {} if cache is None else cache
        order = self.order()
        self.check_outputs(frames)
        for frame in frames:
            hashes: dict[str, str] = {}
            results: dict[str, Any] = {}
            for name in order:
                node = self.nodes[name]
                wiring = self.wiring.get(name, {})
                key = node.hash(frame, {plug: hashes[up] for plug, up in wiring.items()})
                hashes[name] = key
                if key not in cache:
                    cache[key] = node.compute({plug: results[up] for plug, up in wiring.items()}, frame)
                results[name] = cache[key]
            yield frame, {name: results[name] for name in self.outputs}


def load_graph(path: Path | str) -> Graph:
    """Read a graph file, constructing its nodes from the discovered node types."""
    path = Path(path)
    try:
        document = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"{path}: no such graph file") from None
    except ValueError as error:
        raise InputError(f"{path}: not a JSON graph: {error}") from None
    if not isinstance(document, dict) or document.get("schema") != SCHEMA:
        found = document.get("schema") if isinstance(document, dict) else document
        raise InputError(f"{path}: expected schema {SCHEMA!r}, got {found!r}")
    types = discover_nodes()
    nodes: dict[str, Node] = {}
    wiring: dict[str, dict[str, str]] = {}
    specs = document.get("nodes", {})
    if not isinstance(specs, dict) or not specs:
        raise InputError(f"{path}: 'nodes' must be an object of node name → node, got {type(specs).__name__}")
    if len(specs) > MAX_NODES:
        raise InputError(f"{path}: {len(specs)} nodes, more than {MAX_NODES}")
    for name, spec in specs.items():
        if not isinstance(spec, dict):
            raise InputError(f"{path}: node '{name}' must be an object with 'type', 'params', 'inputs'")
        node_type = types.get(spec.get("type"))
        if node_type is None:
            raise InputError(f"{path}: node '{name}' has unknown type {spec.get('type')!r}; known: {sorted(types)}")
        given, inputs = spec.get("params", {}), spec.get("inputs", {})
        if not isinstance(given, dict) or not isinstance(inputs, dict):
            raise InputError(f"{path}: node '{name}': 'params' and 'inputs' must be objects")
        params = {
            key: str(path.parent / value)
            if key in ("path", "usd") and isinstance(value, str) and value and not Path(value).is_absolute()
            else value
            for key, value in given.items()
        }
        try:
            nodes[name] = node_type(**params)
        except InputError as error:
            raise InputError(f"{path}: node '{name}': {error}") from None
        missing = set(node_type.inputs) - set(inputs)
        if missing:
            raise InputError(f"{path}: node '{name}' ({spec['type']}) needs inputs {sorted(missing)}")
        if not all(isinstance(v, str) for v in inputs.values()):
            raise InputError(f"{path}: node '{name}': each input names an upstream node")
        wiring[name] = dict(inputs)
    outputs = document.get("outputs") or list(nodes)[-1:]
    if not isinstance(outputs, list) or not all(isinstance(o, str) for o in outputs):
        raise InputError(f"{path}: 'outputs' must be a list of node names")
    graph = Graph(nodes, wiring, list(outputs))
    graph.order()
    return graph
