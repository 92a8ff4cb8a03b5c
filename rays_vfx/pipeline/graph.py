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

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rays_vfx.errors import InputError
from rays_vfx.pipeline.node import Node, discover_nodes

SCHEMA = "rays_vfx.Graph.1"


@dataclass
class Graph:
    """Nodes by name, their wiring (plug → upstream node) and the nodes whose results are wanted."""

    nodes: dict[str, Node]
    wiring: dict[str, dict[str, str]]
    outputs: list[str]

    def order(self) -> list[str]:
        """Nodes upstream first; a cycle or a dangling input is an error naming the node."""
        done: list[str] = []
        visiting: set[str] = set()

        def visit(name: str) -> None:
            if name in done:
                return
            if name in visiting:
                raise InputError(f"graph: cycle through node '{name}'")
            if name not in self.nodes:
                raise InputError(f"graph: unknown node '{name}'")
            visiting.add(name)
            for upstream in self.wiring.get(name, {}).values():
                visit(upstream)
            visiting.discard(name)
            done.append(name)

        for name in self.outputs:
            visit(name)
        return done

    def run(self, frames: list[int], cache: dict[str, Any] | None = None) -> Iterator[tuple[int, dict[str, Any]]]:
        """Evaluate the graph per frame; a node whose hash was seen before reuses its cached result."""
        cache = {} if cache is None else cache
        order = self.order()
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
    for name, spec in document.get("nodes", {}).items():
        node_type = types.get(spec.get("type"))
        if node_type is None:
            raise InputError(f"{path}: node '{name}' has unknown type {spec.get('type')!r}; known: {sorted(types)}")
        params = {
            key: str(path.parent / value)
            if key in ("path", "usd") and value and not Path(value).is_absolute()
            else value
            for key, value in spec.get("params", {}).items()
        }
        nodes[name] = node_type(**params)
        inputs = spec.get("inputs", {})
        missing = set(node_type.inputs) - set(inputs)
        if missing:
            raise InputError(f"{path}: node '{name}' ({spec['type']}) needs inputs {sorted(missing)}")
        wiring[name] = dict(inputs)
    outputs = document.get("outputs") or list(nodes)[-1:]
    graph = Graph(nodes, wiring, list(outputs))
    graph.order()
    return graph
