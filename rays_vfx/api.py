"""The Python API: what ``rays-vfx render`` does, for a host's own Python (a Nuke or Houdini node, a farm task, a
notebook). Keywords are the command line's flags with underscores (``--fstop`` → ``fstop``, ``--focus-distance-m``
→ ``focus_distance_m``), checked by the same declarations (:mod:`rays_vfx.params`), so a bad value raises the
:class:`~rays_vfx.errors.InputError` the flag gives, naming the keyword. Frames go through the same graph as the
command line's, so an array's result is the same to the bit as the file's.

Nothing here changes the host process: no signal handler, thread setting, environment variable or limit is set,
nothing is printed (messages go to the ``rays_vfx`` logger) and nothing calls ``sys.exit``.
"""

from __future__ import annotations

import argparse
import hashlib
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rays_vfx import params
from rays_vfx.commands import Progress, RenderReport, execute, optics_node, render_graph_of, render_job
from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.errors import InputError
from rays_vfx.io.deep import DeepFrame
from rays_vfx.io.flat import frame_from_arrays, rendered_pixels
from rays_vfx.io.sequence import parse_frames
from rays_vfx.pipeline.frame import (
    DepthOptions,
    PlaneOptions,
    Plate,
    finite_pass_through,
    frame_bank,
    refuse_non_finite,
    shared_banks,
)
from rays_vfx.pipeline.graph import Graph
from rays_vfx.pipeline.node import Node
from rays_vfx.renderer.field import FieldBank

#: Keywords of files and jobs, which an in-memory frame does not have.
_FILE_ONLY = frozenset(
    {
        "output",
        "frames",
        "overwrite",
        "save_graph",
        "scheduler",
        "workers",
        "views",
        "rgba_layer",
        "depth_channel",
        "rgba_part",
        "depth_part",
        "display",
        "view",
        "holdout",
    }
)
#: Where an in-memory frame's errors say it is.
_ARRAY = "<array>"


def render(
    input: str | os.PathLike[str],
    output: str | os.PathLike[str] | None = None,
    *,
    progress: Progress | None = None,
    **keywords: Any,
) -> RenderReport:
    """Render EXR frames (a file, a frame pattern or a USD shot), as ``rays-vfx render input -o output``
    with the flags as keywords: ``frames="1001-1096"``, ``usd=``, ``camera=``, ``overwrite=True``, a lens
    (``focal_length_mm``, ``fstop``, ``focus_distance_m``, ``sensor_width_mm``, ``blades``, …) or an eye (``eye``,
    ``pupil_mm``, ``fov_deg``, …; ``eye`` and ``rx`` also as a mapping of view → value, each view of a stereo
    frame through its own eye). ``progress(done, total, frame, status)`` is called after every frame.
    Returns each frame's file and status, and how many DPSF banks were built."""
    arguments = [os.fspath(input)] + (["-o", os.fspath(output)] if output is not None else [])
    return render_job(_flags(arguments, keywords), progress)


def defocus(
    image: np.ndarray | DeepFrame,
    depth: np.ndarray | None = None,
    *,
    holdout: DeepFrame | tuple[np.ndarray, np.ndarray] | None = None,
    aov_names: Sequence[str] = (),
    frame: int | None = None,
    **keywords: Any,
) -> np.ndarray:
    """Defocus a frame held in memory: the same pixels as ``rays-vfx render`` of a float EXR holding them.

    ``image``: premultiplied scene-linear RGB or RGBA (H, W, 3 or 4), optionally with AOV channels after the
    alpha (H, W, 4 + k, named by ``aov_names``; an ID or cryptomatte name passes its channel through), with
    ``depth`` (H, W) read as the keywords ``depth_kind`` and ``depth_unit_m`` say (planar Z in metres by
    default; inf: nothing there). Or a :class:`~rays_vfx.io.deep.DeepFrame` (depth in metres), without
    ``depth``. ``holdout`` is a deep frame or (RGBA, depth) of an element composited later. ``frame`` is the
    USD time code's frame with ``usd`` (default: the shot's first). The optics are keywords as for
    :func:`render`.

    Returns float32 (H, W, C): the channels given, defocused. A deep frame gives flat RGBA (H', W', 4) over its
    data window grown as far as its blur reaches inside the display window (the frame itself when it fills it).
    """
    refused = sorted(_FILE_ONLY & set(keywords))
    if refused:
        raise InputError(f"{refused[0]}: applies to files and jobs (rays_vfx.render), not to an in-memory frame")
    args = _flags([_ARRAY, "-o", f"{_ARRAY}.exr"], keywords)
    plate = _plate(image, depth, aov_names, args)
    held = None if holdout is None else _plate(*(holdout if isinstance(holdout, tuple) else (holdout, None)), (), args)
    args.holdout = _ARRAY if held is not None else None
    graph, frames = render_graph_of(args)
    graph.nodes["read"] = _Given(plate)
    if held is not None:
        graph.nodes["holdout"] = _Given(held)
    graph.outputs = ["defocus"]
    at = frames[0] if frame is None else int(frame)
    rendered = graph.evaluate(at, graph.hashes(at))["defocus"]
    if plate.deep is not None:
        refuse_non_finite(_ARRAY, {"colour": rendered.rgba})
        return rendered.rgba
    flat = plate.frame
    refuse_non_finite(_ARRAY, {"colour": rendered.rgba} | {ref.name: v for ref, v in rendered.aovs.items()})
    (pixels,) = rendered_pixels([(flat, rendered.rgba, rendered.aovs | finite_pass_through(flat, rendered.aovs))])
    depth_column = flat.layout.depth.channel
    return np.delete(pixels, depth_column, axis=-1)


def make_optics(**keywords: Any) -> Any:
    """The optics the keywords describe, as :func:`render` would build them: a
    :class:`~rays_vfx.optics.lens.ThinLens` or :class:`~rays_vfx.optics.real_lens.RealLens` from lens keywords, an
    :class:`~rays_vfx.optics.eye.EyeView` from ``eye=`` and ``fov_deg``; None for a USD camera at fStop 0."""
    node_type, plugs = optics_node(_flags([_ARRAY, "-o", f"{_ARRAY}.exr"], keywords))
    from rays_vfx.pipeline.node import discover_nodes

    given = {name: value for name, value in plugs.items() if value is not None and name != "views"}
    return discover_nodes()[node_type](**given).compute({}, 0).optics


def build_bank(
    optics: Any,
    depth_m: np.ndarray,
    *,
    alpha: np.ndarray | None = None,
    width_px: int | None = None,
    coc_step_px: float = params.param("coc_step_px").default,
    max_planes: int = params.param("max_planes").default,
) -> DpsfBank | FieldBank:
    """The DPSF bank a render of a frame with planar depth ``depth_m`` (H, W; metres, inf: far; where ``alpha``
    > 0) would use: planes uniform in diopters over its depths, for a film ``width_px`` wide (default: W).
    Kernels that vary across the frame (cat-eye, a traced lens) give a field of banks."""
    planes = PlaneOptions(
        params.check("coc_step_px", coc_step_px, "coc_step_px"), params.check("max_planes", max_planes, "max_planes")
    )
    depth_m = np.asarray(depth_m, np.float32)
    alpha = np.ones_like(depth_m) if alpha is None else np.asarray(alpha, np.float32)
    return frame_bank(optics, depth_m, alpha, planes, shared_banks(), width=width_px)


def run_graph(
    graph: Graph, frames: str | Sequence[int], *, overwrite: bool = False, progress: Progress | None = None
) -> RenderReport:
    """Run a graph (:func:`~rays_vfx.pipeline.graph.load_graph`, :func:`~rays_vfx.pipeline.graph.build_graph`)
    over ``frames`` ("1001-1096" or frame numbers), resuming like ``rays-vfx run``."""
    numbers = parse_frames(frames) if isinstance(frames, str) else [int(f) for f in frames]
    return execute(graph, numbers, overwrite=overwrite, scheduler=None, workers=None, progress=progress)


class _Given(Node):
    """A plate already in memory, standing where a graph's Read would be."""

    def __init__(self, plate: Plate) -> None:
        super().__init__()
        self.plate = plate

    def hash(self, frame: int, input_hashes: Mapping[str, str]) -> str:
        return f"given:{self.plate.input_hash}"

    def compute(self, inputs: Mapping[str, Any], frame: int) -> Plate:
        return self.plate


def _plate(image: Any, depth: Any, aov_names: Sequence[str], args: argparse.Namespace) -> Plate:
    """A plate of an in-memory frame, flat (arrays) or deep."""
    if isinstance(image, DeepFrame):
        if depth is not None:
            raise InputError("depth: a deep frame carries its own depth; give depth=None")
        return Plate(
            image.path, DepthOptions(), _digest(image.pixel, image.rgba, image.z, image.zback), None, deep=image
        )
    rgba, depth = np.asarray(image), np.asarray(depth) if depth is not None else None
    if rgba.ndim != 3 or rgba.shape[2] < 3 or (rgba.shape[2] == 3 and aov_names):
        raise InputError(f"image: expected (H, W, 3 or 4 + AOVs) colour, got shape {rgba.shape}")
    if depth is None or depth.shape != rgba.shape[:2]:
        raise InputError(f"depth: expected (H, W) = {rgba.shape[:2]}, got {None if depth is None else depth.shape}")
    names = ("R", "G", "B", "A")[: rgba.shape[2]]
    if len(aov_names) != rgba.shape[2] - len(names):
        raise InputError(f"aov_names: {len(aov_names)} name(s) for {rgba.shape[2] - len(names)} AOV channel(s)")
    frame = frame_from_arrays(rgba, depth, (*names, *map(str, aov_names)), _ARRAY)
    options = DepthOptions(
        kind=args.depth_kind or params.param("depth_kind").default,
        unit_m=args.depth_unit_m or params.param("depth_unit_m").default,
    )
    return Plate(frame.path, options, _digest(frame.parts[0].pixels), None, frame=frame)


def _digest(*arrays: np.ndarray) -> str:
    digest = hashlib.sha1()
    for values in arrays:
        digest.update(np.ascontiguousarray(values).view(np.uint8).reshape(-1))
    return digest.hexdigest()


def _flags(arguments: list[str], keywords: Mapping[str, Any]) -> argparse.Namespace:
    """The ``render`` command's flags for ``arguments`` (its positional input and output), with ``keywords``
    set as their flags would be, each checked and named in errors as given."""
    from rays_vfx.cli import command_parser

    parser = command_parser("render")
    actions = {_keyword(a): a for a in parser._actions if _keyword(a) and a.dest not in ("help", "quiet", "verbose")}
    args = parser.parse_args(arguments)
    for keyword, value in keywords.items():
        action = actions.get(keyword)
        if action is None or keyword == "output":
            known = ", ".join(sorted(k for k in actions if k != "output"))
            raise InputError(f"{keyword}: no such keyword; the keywords are {known}")
        setattr(args, action.dest, _checked(action, keyword, value))
    return args


def _keyword(action: argparse.Action) -> str:
    """The keyword of a flag: its long name with underscores."""
    names = [o for o in action.option_strings if o.startswith("--")]
    return names[0][2:].replace("-", "_") if names else ""


def _checked(action: argparse.Action, keyword: str, value: Any) -> Any:
    """``value`` for ``action``'s flag, checked as the flag would be; an error names ``keyword``. A flag given
    once per view (``eye``, ``rx``) takes a value for every view, or a mapping of view → value."""
    if isinstance(action, argparse._AppendAction):
        items = [f"{view}={item}" for view, item in value.items()] if isinstance(value, Mapping) else [value]
        return [_one_checked(action, keyword, item) for item in items]
    return _one_checked(action, keyword, value)


def _one_checked(action: argparse.Action, keyword: str, value: Any) -> Any:
    declared = params.BY_NAME.get(action.dest)
    value = os.fspath(value) if isinstance(value, os.PathLike) else value
    if keyword == "frames" and isinstance(value, Sequence) and not isinstance(value, str):
        value = ",".join(str(int(f)) for f in value)
    if declared is not None and declared.flag in action.option_strings:
        return declared.check(value, keyword)
    if isinstance(action, argparse._StoreTrueAction):
        return params.Param(keyword, "", bool, False, "", "").check(value, keyword)
    if not isinstance(value, str) and not (action.type not in (None, Path) and isinstance(value, int)):
        raise InputError(f"{keyword}: expected text, got {value!r}")
    if action.choices is not None and value not in action.choices:
        raise InputError(f"{keyword}: must be one of {', '.join(action.choices)}, got {value!r}")
    if action.type is None:
        return value
    try:
        return action.type(str(value))
    except argparse.ArgumentTypeError as error:
        raise InputError(f"{keyword}: {error}") from None
