"""Graphs: nodes wired by name, evaluated frame by frame, results shared by node hash. A graph is the one way
a frame is computed: ``rays-vfx render`` builds one (:mod:`rays_vfx.pipeline.render_graph`), ``--save-graph``
writes it, ``rays-vfx run`` reads it back, and the executors (:mod:`rays_vfx.pipeline.executors`) run it.

A graph file is JSON (schema label ``rays_vfx.Graph.2``)::

    {"schema": "rays_vfx.Graph.2",
     "nodes": {"read":    {"type": "Read", "params": {"path": "in.####.exr"}},
               "colour":  {"type": "ColorTransform", "inputs": {"plate": "read"}},
               "lens":    {"type": "Camera", "params": {"usd": "shot.usda", "camera": "/World/Cam"}},
               "bank":    {"type": "DPSFBank", "inputs": {"optics": "lens", "plate": "colour"}},
               "defocus": {"type": "Defocus", "inputs": {"plate": "colour", "bank": "bank", "optics": "lens"}},
               "write":   {"type": "Write", "params": {"path": "out.####.exr"},
                           "inputs": {"image": "defocus", "plate": "colour", "optics": "lens", "bank": "bank"}}},
     "outputs": ["write"]}

Relative paths in parameters named ``path`` or ``usd`` are resolved against the graph file's folder. Every
node's compute also receives its own hash as the input ``__hash__`` (a Write records it as ``rays:jobHash``).
"""

from __future__ import annotations

import graphlib
import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rays_vfx.compute.cache import ByteCache
from rays_vfx.errors import InputError
from rays_vfx.io.documents import read_json
from rays_vfx.io.paths import refuse_overwriting_inputs, write_text_atomically
from rays_vfx.pipeline.node import Node, discover_nodes
from rays_vfx.pipeline.stopwatch import timed

SCHEMA = "rays_vfx.Graph.2"
#: Most nodes in one graph.
MAX_NODES = 10_000


@dataclass
class Graph:
    """Nodes by name, their wiring (plug → upstream node) and the nodes whose results are wanted."""

    nodes: dict[str, Node]
    wiring: dict[str, dict[str, str]]
    outputs: list[str]
    #: Each node's registered type name (how it is written back to a file).
    types: dict[str, str] = field(default_factory=dict)
    #: The frames the graph was made for (a USD shot's range), as range text; empty if it does not say.
    frames: str = ""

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

    def frame_dependent(self) -> set[str]:
        """Nodes whose result changes with the frame: their own, or through anything upstream."""
        dependent: set[str] = set()
        for name in self.order():
            upstream = self.wiring.get(name, {}).values()
            if self.nodes[name].depends_on_frame() or any(u in dependent for u in upstream):
                dependent.add(name)
        return dependent

    def hashes(self, frame: int) -> dict[str, str]:
        """Every needed node's hash at ``frame``, upstream first."""
        hashes: dict[str, str] = {}
        for name in self.order():
            wiring = self.wiring.get(name, {})
            hashes[name] = self.nodes[name].hash(frame, {plug: hashes[up] for plug, up in wiring.items()})
        return hashes

    def evaluate(
        self, frame: int, hashes: dict[str, str], cache: ByteCache | None = None, ready: dict[str, Any] | None = None
    ) -> dict[str, Any]:
        """Every needed node's result at ``frame``; results of frame-independent nodes are kept in ``cache`` for
        the next frames (results that change each frame are not, so memory does not grow with a sequence);
        ``ready`` holds results already computed (a prefetched Read)."""
        results: dict[str, Any] = dict(ready or {})
        keep = set(self.order()) - self.frame_dependent() if cache is not None else set()
        for name in self.order():
            if name in results:
                continue
            key = hashes[name]
            wiring = self.wiring.get(name, {})
            inputs = {plug: results[up] for plug, up in wiring.items()} | {"__hash__": key}
            stage = self.types.get(name, name)

            def compute(node=self.nodes[name], inputs=inputs, stage=stage) -> Any:
                return timed(stage, lambda: node.compute(inputs, frame))()

            results[name] = cache.get(key, compute) if name in keep and cache is not None else compute()
        return results

    def prefetchable(self) -> list[str]:
        """Nodes an executor may compute ahead, for the next frame: prefetching, input-less, frame-dependent."""
        dependent = self.frame_dependent()
        return [n for n in self.order() if self.nodes[n].prefetch and not self.wiring.get(n) and n in dependent]

    def prefetch(self, frame: int) -> dict[str, tuple[str, Any]]:
        """{node: (hash, result)} of the :meth:`prefetchable` nodes at ``frame`` (for another thread)."""
        out = {}
        for name in self.prefetchable():
            key = self.nodes[name].hash(frame, {})
            out[name] = (key, self.nodes[name].compute({"__hash__": key}, frame))
        return out

    def run(self, frames: list[int], cache: ByteCache | None = None) -> Iterator[tuple[int, dict[str, Any]]]:
        """Evaluate the graph per frame (no resume, writes done at once): (frame, {output node: result})."""
        self.check_outputs(frames)
        for frame in frames:
            results = self.evaluate(frame, self.hashes(frame), cache)
            yield frame, {name: results[name] for name in self.outputs}

    def document(self) -> dict[str, Any]:
        """The graph as a JSON-ready document (schema :data:`SCHEMA`); paths are written absolute."""
        nodes = {}
        for name, node in self.nodes.items():
            changed = {k: v for k, v in node.params.items() if v != node.plugs[k].default}
            for key in ("path", "usd"):
                if changed.get(key):
                    changed[key] = str(Path(changed[key]).absolute())
            entry: dict[str, Any] = {"type": self.types[name]}
            entry |= {"params": changed} if changed else {}
            entry |= {"inputs": dict(self.wiring[name])} if self.wiring.get(name) else {}
            nodes[name] = entry
        return {"schema": SCHEMA, "nodes": nodes, "outputs": list(self.outputs)} | (
            {"frames": self.frames} if self.frames else {}
        )

    def save(self, path: Path | str) -> None:
        """Write :meth:`document` as JSON (atomically)."""
        write_text_atomically(Path(path), json.dumps(self.document(), indent=2) + "\n")


def build_graph(spec: dict[str, dict[str, Any]], outputs: list[str], where: str = "graph") -> Graph:
    """A graph from node specs {name: {"type", "params", "inputs"}}, constructing nodes from the discovered
    types; ``where`` names the graph in errors."""
    types = discover_nodes()
    nodes: dict[str, Node] = {}
    wiring: dict[str, dict[str, str]] = {}
    type_names: dict[str, str] = {}
    for name, entry in spec.items():
        if not isinstance(entry, dict):
            raise InputError(f"{where}: node '{name}' must be an object with 'type', 'params', 'inputs'")
        node_type = types.get(entry.get("type"))
        if node_type is None:
            raise InputError(f"{where}: node '{name}' has unknown type {entry.get('type')!r}; known: {sorted(types)}")
        given, inputs = entry.get("params", {}), entry.get("inputs", {})
        if not isinstance(given, dict) or not isinstance(inputs, dict):
            raise InputError(f"{where}: node '{name}': 'params' and 'inputs' must be objects")
        try:
            nodes[name] = node_type(**given)
        except InputError as error:
            raise InputError(f"{where}: node '{name}': {error}") from None
        missing = set(node_type.inputs) - set(inputs)
        if missing:
            raise InputError(f"{where}: node '{name}' ({entry['type']}) needs inputs {sorted(missing)}")
        unknown = set(inputs) - set(node_type.inputs) - set(node_type.optional_inputs)
        if unknown:
            known = sorted(node_type.inputs + node_type.optional_inputs)
            raise InputError(
                f"{where}: node '{name}' ({entry['type']}) has no input(s) {sorted(unknown)}; it takes {known}"
            )
        if not all(isinstance(v, str) for v in inputs.values()):
            raise InputError(f"{where}: node '{name}': each input names an upstream node")
        wiring[name] = dict(inputs)
        type_names[name] = str(entry["type"])
    graph = Graph(nodes, wiring, list(outputs), type_names)
    graph.order()
    return graph


def load_graph(path: Path | str) -> Graph:
    """Read a graph file, constructing its nodes from the discovered node types."""
    path = Path(path)
    return graph_from_document(read_json(path, "graph file"), str(path), path.parent)


def graph_from_document(document: Any, where: str, base: Path | None = None) -> Graph:
    """A graph from its JSON document; relative ``path``/``usd`` parameters are resolved against ``base``."""
    if not isinstance(document, dict) or document.get("schema") != SCHEMA:
        found = document.get("schema") if isinstance(document, dict) else document
        hint = " (save it again with rays-vfx render --save-graph)" if found == "rays_vfx.Graph.1" else ""
        raise InputError(f"{where}: expected schema {SCHEMA!r}, got {found!r}{hint}")
    specs = document.get("nodes", {})
    if not isinstance(specs, dict) or not specs:
        raise InputError(f"{where}: 'nodes' must be an object of node name → node, got {type(specs).__name__}")
    if len(specs) > MAX_NODES:
        raise InputError(f"{where}: {len(specs)} nodes, more than {MAX_NODES}")
    resolved = {}
    for name, entry in specs.items():
        if base is not None and isinstance(entry, dict) and isinstance(entry.get("params", {}), dict):
            given = entry.get("params", {})
            entry = entry | {
                "params": {
                    key: str(base / value)
                    if key in ("path", "usd") and isinstance(value, str) and value and not Path(value).is_absolute()
                    else value
                    for key, value in given.items()
                }
            }
        resolved[name] = entry
    outputs = document.get("outputs") or list(specs)[-1:]
    if not isinstance(outputs, list) or not all(isinstance(o, str) for o in outputs):
        raise InputError(f"{where}: 'outputs' must be a list of node names")
    frames = document.get("frames", "")
    if not isinstance(frames, str):
        raise InputError(f"{where}: 'frames' must be a frame range text, got {frames!r}")
    graph = build_graph(resolved, outputs, where)
    graph.frames = frames
    return graph
