"""The render graph: Read → ColorTransform → (Camera | Eye) → DPSFBank → Defocus → Write, built from settings
(the command line's flags or a USD shot). The command line only builds this graph and hands it to an executor;
``--save-graph`` writes it, and ``rays-vfx run`` reads it back."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rays_vfx.pipeline.graph import Graph, build_graph


def _given(values: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in values.items() if v is not None}


def render_graph(
    *,
    input: str,
    output: str,
    optics_node: str,
    optics: dict[str, Any],
    read: dict[str, Any] | None = None,
    bank: dict[str, Any] | None = None,
    defocus: dict[str, Any] | None = None,
    color: dict[str, Any] | None = None,
    display: dict[str, Any] | None = None,
    holdout: str | None = None,
) -> Graph:
    """The standard graph; every dict holds node parameters (None values are left at the node's default).
    ``optics_node`` is "Camera" or "Eye" (``optics["views"]``, view → parameters: a node per view, chained
    through their ``also`` input, after the one for the other views); ``color`` (config, input colourspace)
    applies to the input and the output alike, ``display`` (display, view) to display-referred outputs;
    ``holdout`` (a file or frame pattern) is read by its own Read node into the Defocus node's optional holdout
    input."""
    color = _given(color or {})
    input, output = str(Path(input).absolute()), str(Path(output).absolute())  # as a saved graph holds them
    held = {"holdout": "holdout"} if holdout else {}
    optics = dict(optics)
    chain = {"optics": {"type": optics_node, "params": _given(optics | {"views": None})}}
    for view, view_params in (optics.get("views") or {}).items():  # one node per view, each taking the last
        chain[f"optics_{view}"] = {
            "type": optics_node,
            "params": _given(view_params),
            "inputs": {"also": list(chain)[-1]},
        }
    last = list(chain)[-1]
    spec = {
        "read": {"type": "Read", "params": {"path": input} | _given(read or {})},
        "colour": {"type": "ColorTransform", "params": color, "inputs": {"plate": "read"}},
        **chain,
        "bank": {"type": "DPSFBank", "params": _given(bank or {}), "inputs": {"optics": last, "plate": "colour"}},
        "defocus": {
            "type": "Defocus",
            "params": _given(defocus or {}),
            "inputs": {"plate": "colour", "bank": "bank", "optics": last} | held,
        },
        "write": {
            "type": "Write",
            "params": {"path": output} | color | _given(display or {}),
            "inputs": {"image": "defocus", "plate": "colour", "optics": last, "bank": "bank"},
        },
    }
    if holdout:  # read like the plate (its depth's kind and unit), channels found on their own
        depth = {k: v for k, v in _given(read or {}).items() if k in ("depth_kind", "depth_unit_m")}
        spec["holdout"] = {"type": "Read", "params": {"path": str(Path(holdout).absolute())} | depth}
    return build_graph(spec, ["write"], "render")
