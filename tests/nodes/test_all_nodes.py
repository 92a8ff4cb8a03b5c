"""Meta-tests over every discovered node (after Gaffer's GafferTest.TestCase): constructs with defaults, is
documented, and its hash changes when any plug changes; plus plugin discovery and a graph run."""

import json
import logging

import numpy as np
import pytest

from rays_vfx.cli import main
from rays_vfx.errors import RaysError
from rays_vfx.io.exr import read_parts
from rays_vfx.io.synthetic import card_scene
from rays_vfx.pipeline.node import Node, discover_nodes
from tests.conftest import rgbaz

BUILT_INS = ["Camera", "ColorTransform", "DPSFBank", "Defocus", "Eye", "Read", "Write"]
NODES = discover_nodes()


def test_built_in_nodes_are_found_through_the_entry_point_group():
    assert set(BUILT_INS) <= set(NODES)


@pytest.mark.parametrize("name", BUILT_INS)
def test_node_constructs_with_defaults_and_is_documented(name):
    node = NODES[name]()
    assert isinstance(node, Node) and set(node.params) == set(node.plugs)
    assert (type(node).__doc__ or "").strip(), f"{name} has no description"
    for plug_name, plug in node.plugs.items():
        assert plug.doc.strip(), f"{name}.{plug_name} is undocumented"


def _other_value(plug):
    if plug.type is bool:
        return not plug.default
    if plug.type in (int, float):
        for step in (1, 3, 0.5, 0.01):  # the first different value the plug's declared range accepts
            candidate = plug.type((plug.default or 0) + step)
            try:
                return plug.check(candidate, "test") if plug.check else candidate
            except RaysError:
                continue
    if plug.type is str and plug.check is not None:  # a declared choice or list: another valid value
        declared = getattr(plug.check, "__self__", None)
        for candidate in (*(getattr(declared, "choices", None) or ()), "550"):
            try:
                if candidate != plug.default:
                    return plug.check(candidate, "test")
            except RaysError:
                continue
    return f"{plug.default or ''}-changed"


@pytest.mark.parametrize("name", BUILT_INS)
def test_hash_changes_with_every_plug(name, write_exr):
    node_type = NODES[name]
    rgba, depth = card_scene(8, 8)
    defaults = {"path": str(write_exr("in.exr", rgbaz(rgba, depth)))} if name == "Read" else {}
    base = node_type(**defaults).hash(1, {"x": "upstream"})
    for plug_name, plug in node_type.plugs.items():
        if plug_name in node_type.unhashed:
            continue
        changed = node_type(**(defaults | {plug_name: _other_value(plug)}))
        try:
            assert changed.hash(1, {"x": "upstream"}) != base, f"{name}.{plug_name} does not reach the hash"
        except RaysError:  # the hash read the changed value (a stage or file that is not there): it reaches it
            continue
    assert node_type(**defaults).hash(1, {"x": "other upstream"}) != base


def test_broken_plugins_are_logged_and_skipped(tmp_path, monkeypatch, caplog):
    manifest = tmp_path / "manifest.json"
    manifest.write_text(
        json.dumps(
            {"nodes": {"Broken": "no_such_module:Node", "NotANode": "json:dumps", "Extra": "rays_vfx.nodes.read:Read"}}
        )
    )
    monkeypatch.setenv("RAYS_NODE_MANIFESTS", f"{manifest}:{tmp_path / 'missing.json'}")
    with caplog.at_level(logging.WARNING, logger="rays_vfx.nodes"):
        found = discover_nodes()
    assert "Extra" in found and "Broken" not in found and "NotANode" not in found
    assert set(BUILT_INS) <= set(found)
    assert "Broken" in caplog.text and "missing.json" in caplog.text


def test_a_graph_renders_like_the_command_line(write_exr, tmp_path, capsys):
    rgba, depth = card_scene(96, 54)
    still = write_exr("still.exr", rgbaz(rgba, depth))
    graph = {
        "schema": "rays_vfx.Graph.2",
        "nodes": {
            "read": {"type": "Read", "params": {"path": "still.exr"}},
            "lens": {"type": "Camera", "params": {"focal_length_mm": 50, "f_number": 1.4, "focus_distance_m": 3}},
            "bank": {"type": "DPSFBank", "inputs": {"optics": "lens", "plate": "read"}},
            "defocus": {"type": "Defocus", "inputs": {"plate": "read", "bank": "bank", "optics": "lens"}},
            "write": {
                "type": "Write",
                "params": {"path": "graph.####.exr"},
                "inputs": {"image": "defocus", "plate": "read", "optics": "lens", "bank": "bank"},
            },
        },
        "outputs": ["write"],
    }
    (tmp_path / "graph.json").write_text(json.dumps(graph))
    assert main(["run", str(tmp_path / "graph.json"), "--frames", "1-2"]) == 0
    assert "graph.0002.exr: " in capsys.readouterr().out
    flags = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "3"]
    assert main(["render", str(still), "-o", str(tmp_path / "cli.exr"), *flags]) == 0
    ours, cli = read_parts(tmp_path / "graph.0002.exr")[0], read_parts(tmp_path / "cli.exr")[0]
    assert np.array_equal(ours.pixels, cli.pixels)


def test_a_graph_flattens_a_deep_frame_like_the_command_line(tmp_path):
    from rays_vfx.io.deep import write_deep

    rgba, depth = card_scene(48, 27)
    samples = [[(0.3, 0.28, 0.25, 1.0, 12.0, 12.0)] for _ in range(48 * 27)]  # the wall, recorded everywhere
    for index, (colour, z) in enumerate(zip(rgba.reshape(-1, 4), depth.ravel(), strict=True)):
        if z < 12:
            samples[index].insert(0, (*colour, z, z))
    write_deep(tmp_path / "deep.exr", 27, 48, samples)
    graph = {
        "schema": "rays_vfx.Graph.2",
        "nodes": {
            "read": {"type": "Read", "params": {"path": str(tmp_path / "deep.exr")}},
            "lens": {"type": "Camera", "params": {"focal_length_mm": 50, "f_number": 1.4, "focus_distance_m": 3}},
            "bank": {"type": "DPSFBank", "inputs": {"optics": "lens", "plate": "read"}},
            "defocus": {"type": "Defocus", "inputs": {"plate": "read", "bank": "bank", "optics": "lens"}},
            "write": {
                "type": "Write",
                "params": {"path": str(tmp_path / "graph.exr")},
                "inputs": {"image": "defocus", "plate": "read", "optics": "lens", "bank": "bank"},
            },
        },
        "outputs": ["write"],
    }
    (tmp_path / "graph.json").write_text(json.dumps(graph))
    assert main(["run", str(tmp_path / "graph.json")]) == 0
    flags = ["--focal-length-mm", "50", "--fstop", "1.4", "--focus-distance-m", "3"]
    assert main(["render", str(tmp_path / "deep.exr"), "-o", str(tmp_path / "cli.exr"), *flags]) == 0
    ours, cli = read_parts(tmp_path / "graph.exr")[0], read_parts(tmp_path / "cli.exr")[0]
    assert ours.channel_names == ("R", "G", "B", "A", "Z")
    assert ours.spec.getattribute("rays:deepSamples") == cli.spec.getattribute("rays:deepSamples") > 48 * 27
    assert np.array_equal(ours.pixels, cli.pixels)


def test_bad_graphs_name_the_problem(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"schema": "rays_vfx.Graph.2", "nodes": {"x": {"type": "Nope"}}}))
    assert main(["run", str(bad)]) == 2
    assert "node 'x' has unknown type 'Nope'" in capsys.readouterr().err
    bad.write_text(json.dumps({"schema": "rays_vfx.Graph.2", "nodes": {"d": {"type": "Defocus", "inputs": {}}}}))
    assert main(["run", str(bad)]) == 2
    assert "needs inputs" in capsys.readouterr().err
    bad.write_text(json.dumps({"schema": "other"}))
    assert main(["run", str(bad)]) == 2
