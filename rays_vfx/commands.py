"""What each command-line command does, given its parsed flags: resolve the flags into optics and jobs, hand
them to :mod:`rays_vfx.pipeline`, report progress through ``logging`` (a bar on a terminal, one plain line per
frame otherwise)."""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import logging
import math
import re
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from rays_vfx import params
from rays_vfx.errors import InputError

LOG = logging.getLogger("rays_vfx")


def run(command: str, args: argparse.Namespace) -> None:
    COMMANDS[command](args)


#: Modules each command needs, imported up front (while the command line holds stop signals).
_PRELOAD = {
    "render": (
        "rays_vfx.pipeline.executors",
        "rays_vfx.pipeline.render_graph",
        "rays_vfx.pipeline.shot",
        "rays_vfx.renderer.composite",
    ),
    "run": ("rays_vfx.pipeline.executors", "rays_vfx.pipeline.shot", "rays_vfx.renderer.composite"),
    "info": ("rays_vfx.io.color", "rays_vfx.io.flat"),
    "dpsf": ("rays_vfx.dpsf", "rays_vfx.dpsf.pictures"),
    "contact-sheet": ("rays_vfx.dpsf.pictures", "rays_vfx.io.flat"),
    "compare-methods": ("rays_vfx.dpsf.pictures",),
}


#: Seconds the command's modules took to import (:func:`preload`), for the debug log's breakdown.
_IMPORTED_S: list[float] = []


def preload(command: str) -> None:
    start = time.perf_counter()
    for module in _PRELOAD.get(command, ()):
        importlib.import_module(module)
    if command in ("render", "run"):
        importlib.import_module("rays_vfx.compute.passes").load_compiled_code()
    _IMPORTED_S.append(time.perf_counter() - start)


def _progress(items: Iterable[Any], total: int) -> Iterator[Any]:
    """``items`` with a progress bar on an interactive terminal (messages logged meanwhile go above it); plain
    otherwise, so a farm's log file holds one line per frame and no carriage returns."""
    if total < 2 or not sys.stderr.isatty() or LOG.level > logging.INFO:
        yield from items
        return
    from tqdm import tqdm
    from tqdm.contrib.logging import logging_redirect_tqdm

    with logging_redirect_tqdm(loggers=[LOG]):
        yield from tqdm(items, total=total, unit="frame", leave=False, file=sys.stderr)


def _info(args: argparse.Namespace) -> None:
    import numpy as np

    from rays_vfx.io.color import describe_input_colorspace
    from rays_vfx.io.exr import is_deep, read_parts
    from rays_vfx.io.flat import aov_channels, read_views
    from rays_vfx.io.lens_attributes import describe, lens_in_header
    from rays_vfx.io.values import FAR_DEPTH_THRESHOLD, depth_from_inverse
    from rays_vfx.io.views import parse_views

    if is_deep(args.file):
        _info_deep(args)
        return
    parts = read_parts(args.file, pixels=False)
    for part in parts:
        spec = part.spec
        window = ""
        if (spec.x, spec.y, spec.width, spec.height) != (spec.full_x, spec.full_y, spec.full_width, spec.full_height):
            window = (
                f" (data window {spec.width}x{spec.height}+{spec.x}+{spec.y} over display window "
                f"{spec.full_width}x{spec.full_height}+{spec.full_x}+{spec.full_y})"
            )
        LOG.info(
            f"part {part.index} '{part.name}': {spec.width}x{spec.height}{window}, channels: "
            f"{', '.join(part.channel_names)}"
        )
    frames = read_views(
        args.file,
        views=parse_views(args.views),
        rgba_layer=args.rgba_layer,
        depth_channel=args.depth_channel,
        rgba_part=args.rgba_part,
        depth_part=args.depth_part,
    )
    if len(frames) > 1 or next(iter(frames)):
        LOG.info(f"views: {', '.join(frames)} (default {next(iter(frames))}); each rendered with its own depth")
    for view, frame in frames.items():
        aovs = ", ".join(ref.name for ref in aov_channels(frame)) or "(none)"
        LOG.info(
            f"detected{f' (view {view})' if view else ''}: {frame.layout.describe([p.name for p in frame.parts])}"
            f"; AOVs {aovs}"
        )
    frame = next(iter(frames.values()))
    layout = frame.layout
    lens = lens_in_header(parts[layout.color[0].part].spec, str(args.file))
    LOG.info(f"lens in the header: {describe(lens) if lens else 'none (no OpenEXR camera attributes)'}")
    LOG.info(f"colourspace: {describe_input_colorspace(frame.parts[layout.color[0].part].spec, args.ocio)}")
    depth = frame.depth_raw
    kind = params.param("depth_kind")
    LOG.info(f"depth convention: {args.depth_kind} ({kind.flag}; {kind.doc}), {args.depth_unit_m:g} m per unit")
    if args.depth_kind == "inverse":
        depth = depth_from_inverse(depth)
    finite = depth[np.isfinite(depth) & (depth < FAR_DEPTH_THRESHOLD)]
    far = depth.size - finite.size
    if finite.size:
        LOG.info(
            f"depth range: {finite.min():.6g} .. {finite.max():.6g} (file units of Z); {far} pixel(s) at infinity/NaN"
        )
    else:
        LOG.info(f"depth range: every pixel at infinity or NaN ({far})")


def _info_deep(args: argparse.Namespace) -> None:
    """``info`` of a deep EXR: each view's (part's) samples, channels and depth range."""
    import numpy as np

    from rays_vfx.io.deep import read_deep_views  # (numba: deep input only)
    from rays_vfx.io.views import parse_views

    views = read_deep_views(
        args.file, views=parse_views(args.views), rgba_layer=args.rgba_layer, depth_channel=args.depth_channel
    )
    if len(views) > 1:
        LOG.info(f"views: {', '.join(views)} (a part each); each rendered from its own samples")
    for view, deep in views.items():
        named = f" (view {view})" if view else ""
        found = deep.channels
        counts = np.bincount(deep.pixel, minlength=deep.height * deep.width)
        volumetric = int(np.count_nonzero(deep.zback > deep.z))
        LOG.info(
            f"deep image{named} {deep.width}x{deep.height}: {len(deep.z)} samples, {deep.samples_per_pixel:.2f} "
            f"per pixel (max {counts.max()}), {volumetric} volumetric"
        )
        LOG.info(f"channels{named}: {', '.join(deep.channel_names)}")
        LOG.info(
            f"detected{named}: colour {', '.join(found.rgba[:3])}; alpha {found.rgba[3]}; depth {found.z}"
            f"{'; back depth ' + found.zback if found.zback else ' (point samples, no ZBack)'}"
        )
        if deep.z.size:
            LOG.info(f"depth range{named}: {deep.z.min():.6g} .. {deep.zback.max():.6g}")


def _given(args: argparse.Namespace, declarations: Iterable[params.Param]) -> dict[str, Any]:
    """The flags among ``declarations`` that were given on the command line (not left at None)."""
    given = {p.name: getattr(args, p.name, None) for p in declarations}
    files = {"lens_wavefront", "aperture_image", "lens_design"}  # paths a saved graph must find from anywhere
    return {
        k: str(Path(v).absolute()) if k in files else v for k, v in given.items() if v is not None and v is not False
    }


def _with_defaults(given: dict[str, Any], declarations: Iterable[params.Param]) -> dict[str, Any]:
    return {p.name: given.get(p.name, p.default) for p in declarations}


#: A view name before "=" in a per-view flag's value (``--eye left=myope_3d``).
_VIEW = re.compile(r"^([A-Za-z_][\w.-]*)=(.*)$")


def per_view(values: list[str] | str | None, flag: str) -> tuple[str | None, dict[str, str]]:
    """A per-view flag's values (given once or more): (the bare value, for every view; VIEW=VALUE by view)."""
    if values is None or isinstance(values, str):
        return values, {}
    bare, views = None, {}
    for value in values:
        match = _VIEW.match(value)
        if match is None:
            if bare is not None:
                raise InputError(f"{flag}: given twice for every view ({bare!r}, {value!r}); write VIEW=VALUE")
            bare = value
        elif match[1] in views:
            raise InputError(f"{flag}: given twice for view {match[1]!r}")
        else:
            views[match[1]] = match[2]
    return bare, views


def optics_node(args: argparse.Namespace) -> tuple[str, dict[str, Any]]:
    """The optics node of a render without USD: (node type, parameters) from the flags; an eye per view
    (``--eye VIEW=...``, ``--rx VIEW=...``) is a chain of Eye nodes in ``"views"``, view → parameters."""
    eye, eyes = per_view(args.eye, "--eye")
    rx, prescriptions = per_view(getattr(args, "rx", None), "--rx")
    if eye is not None or eyes:
        if args.fov_deg is None:
            raise InputError("--eye needs --fov-deg (the frame's horizontal field of view)")
        given = {k: v for k, v in _given(args, params.EYE).items() if k != "rx"}  # (rx: per view, below)
        base = (
            given
            | {"plane_step_d": args.plane_step_d, "focus_distance_m": args.focus_distance_m, "eye": eye or ""}
            | ({"rx": rx} if rx else {})
        )
        views = {}
        for view in dict.fromkeys([*eyes, *prescriptions]):
            views[view] = base | {"view": view, "eye": eyes.get(view, eye or "")}
            views[view] |= {"rx": prescriptions[view]} if view in prescriptions else {}
            if not views[view]["eye"]:
                raise InputError(f"--rx {view}=...: view {view!r} has no eye (give --eye {view}=EYE or --eye EYE)")
        return "Eye", base | ({"views": views} if views else {})
    if rx is not None or prescriptions:
        raise InputError("--rx needs an eye (--eye) to wear it")
    if args.focal_length_mm is None or args.f_number is None:
        raise InputError("render needs a lens (--focal-length-mm and --fstop) or an eye (--eye)")
    from rays_vfx.optics.lens import ThinLens

    ThinLens(**_with_defaults(_given(args, params.LENS), params.LENS))  # every lens check before any file is read
    return "Camera", _with_defaults(_given(args, params.LENS), params.LENS) | _given(args, params.REAL_LENS)


def render_graph_of(args: argparse.Namespace):
    """The graph ``render`` describes, and its frames."""
    import json

    from rays_vfx.pipeline.render_graph import render_graph
    from rays_vfx.pipeline.shot import shot_defaults

    usd = args.usd or (Path(args.input) if Path(args.input).suffix in (".usd", ".usda", ".usdc") else None)
    if usd is None:
        if args.output is None:
            raise InputError("render needs -o/--output")
        if args.eye is None:
            _lens_from_file(args)
        if args.focus_distance_m is None:
            raise InputError("render needs --focus-distance-m (or a USD camera with --usd)")
        for flag in ("camera", "eye_prim", "usd_allowed_roots"):
            if getattr(args, flag):
                raise InputError(f"--{flag.replace('_', '-')} needs a USD stage (--usd or a .usda input)")
        node, optics = optics_node(args)
        source, target, frame_text = args.input, args.output, args.frames or "0"
    else:
        shot = shot_defaults(usd, camera=args.camera, eye=args.eye_prim, allowed_roots=args.usd_allowed_roots)
        source = args.input if args.usd is not None else shot.input
        target, frame_text = args.output or shot.output, args.frames or shot.frames
        if not source or not target:
            raise InputError(f"{usd}: no input or output pattern (give them, or author a RaysShotAPI prim)")
        overrides = _given(args, params.LENS + params.REAL_LENS + params.EYE) | ({"eye": args.eye} if args.eye else {})
        overrides |= {"plane_step_d": args.plane_step_d} if args.plane_step_d is not None else {}
        node = "Eye" if shot.eye or shot.view_eyes else "Camera"
        optics = {
            "usd": str(Path(usd).absolute()),
            "camera": shot.camera,
            "time_code_offset": shot.time_code_offset,
            "usd_allowed_roots": args.usd_allowed_roots,
            "overrides": json.dumps(overrides) if overrides else None,
            "eye_prim": shot.eye or None,
        }
        for name in ("input_colorspace", "depth_kind", "depth_unit_m", "visibility", "trace_rays"):  # a flag wins
            if getattr(args, name) is None:
                setattr(args, name, getattr(shot, name))
        if shot.view_eyes:  # a stereo pair: each view through its own eye prim, no eye for any other view
            optics |= {
                "eye_prim": None,
                "views": {
                    view: optics | {"eye_prim": path, "view": view, "camera": shot.view_cameras.get(view, shot.camera)}
                    for view, path in shot.view_eyes.items()
                },
            }
        if node == "Camera":
            optics.pop("eye_prim")
    planes = _given(args, params.PLANES)
    from rays_vfx.io.sequence import parse_frames

    frame_list = parse_frames(frame_text)
    display = {"display": args.display, "view": args.view, "views": _output_views(target, source, frame_list, args)}
    graph = render_graph(
        input=source,
        output=target,
        optics_node=node,
        optics=optics,
        read={
            "rgba_layer": args.rgba_layer,
            "depth_channel": args.depth_channel,
            "rgba_part": args.rgba_part,
            "depth_part": args.depth_part,
            "depth_kind": args.depth_kind,
            "depth_unit_m": args.depth_unit_m,
            "views": args.views,
        },
        bank={k: planes.get(k) for k in ("coc_step_px", "max_planes")},
        defocus={"fill_occluded": not args.no_fill, "aovs": args.aovs} | _given(args, params.VISIBILITY),
        color={"config": args.ocio, "input_colorspace": args.input_colorspace},
        display=display,
        holdout=args.holdout,
    )
    graph.frames = frame_text
    return graph, frame_list


def _lens_from_file(args: argparse.Namespace) -> None:
    """Lens flags not given, from the standard camera attributes of the first input frame's header (OpenEXR
    3.2's ``focus``, ``aperture``, focal lengths and ``sensorOverallDimensions``): flags win, and each value
    taken is logged with the attribute it came from."""
    from rays_vfx.io.exr import header_of
    from rays_vfx.io.lens_attributes import describe, lens_in_header
    from rays_vfx.io.sequence import frame_path, parse_frames

    missing = [
        name
        for name in ("focal_length_mm", "f_number", "focus_distance_m", "sensor_width_mm")
        if getattr(args, name) is None
    ]
    if not missing:
        return
    path = frame_path(args.input, parse_frames(args.frames or "0")[0])
    if not path.is_file():
        return  # (the render says so, naming the frame)
    found = {k: v for k, v in lens_in_header(header_of(path), str(path)).items() if k in missing}
    for name, (value, _) in found.items():
        setattr(args, name, value)
    if found:
        LOG.info(f"{path}: lens from its header: {describe(found)}")


def _output_views(target: str, source: str, frames: list[int], args: argparse.Namespace) -> str | None:
    """The views an output pattern with %V or %v writes a file each for: ``--views``, else every view of the
    input's first frame (None: the output names one file)."""
    from rays_vfx.io.exr import is_deep, read_parts
    from rays_vfx.io.sequence import frame_path
    from rays_vfx.io.views import file_views, has_view_placeholder, parse_views

    if not has_view_placeholder(target):
        return None
    first = frame_path(source, frames[0])
    if is_deep(first):
        from rays_vfx.io.deep import deep_file_views

        found = deep_file_views(first)
    else:
        found = file_views(read_parts(first, pixels=False))
    views = parse_views(args.views) or found
    if not views:
        raise InputError(
            f"-o {target}: %V or %v names a file per view, but {frame_path(source, frames[0])} has no views"
        )
    return ",".join(views)


def _render(args: argparse.Namespace) -> None:
    render_job(args)


@dataclasses.dataclass
class RenderReport:
    """What a render job did: every frame's output file and status ("rendered", "passed through": no depth of
    field, "up to date": resumed), and how many DPSF banks it built or read back from the disk cache (the others
    came from memory)."""

    frames: dict[int, tuple[Path, str]] = dataclasses.field(default_factory=dict)
    banks_built: int = 0
    #: Banks read back from the disk cache (:mod:`rays_vfx.dpsf.cache`), built by an earlier job.
    banks_read: int = 0

    @property
    def written(self) -> list[Path]:
        """The files this job wrote (not those already up to date)."""
        return [path for path, status in self.frames.values() if status != "up to date"]


#: Called after each frame with (frames done, frames in the job, the frame, its status).
Progress = Callable[[int, int, int, str], None]


def render_job(args: argparse.Namespace, progress: Progress | None = None) -> RenderReport:
    """The ``render`` command: its graph (saved if ``--save-graph``), run over its frames."""
    graph, frames = render_graph_of(args)
    if args.save_graph:
        graph.save(args.save_graph)
        LOG.info(f"{args.save_graph}: graph of {len(graph.nodes)} nodes, frames {graph.frames}")
    return execute(
        graph, frames, overwrite=args.overwrite, scheduler=args.scheduler, workers=args.workers, progress=progress
    )


def execute(
    graph,
    frames: list[int],
    *,
    overwrite: bool,
    scheduler: str | None,
    workers: int | None,
    progress: Progress | None = None,
) -> RenderReport:
    """Hand the graph to an executor: Dask when asked, else the local sequence executor; one line per frame
    (and ``progress`` called; without it, a bar on a terminal)."""
    from rays_vfx.pipeline import stop
    from rays_vfx.pipeline.executors import writers
    from rays_vfx.pipeline.frame import shared_banks
    from rays_vfx.pipeline.stopwatch import Stopwatch, timing

    banks = shared_banks()
    builds, reads = banks.builds, banks.disk.reads if banks.disk else 0
    names = writers(graph)
    report = RenderReport()
    stopwatch = Stopwatch()
    with timing(stopwatch):
        for frame, status, frame_report in _frames_run(graph, frames, overwrite, scheduler, workers, progress):
            stop.check()
            _frame_done(
                report,
                graph.nodes[names[0]].writes(frame)[0] if names else Path(f"frame {frame}"),
                frame,
                status,
                frame_report,
                len(frames),
                progress,
            )
    report.banks_built = banks.builds - builds
    report.banks_read = (banks.disk.reads if banks.disk else 0) - reads
    if report.banks_built or report.banks_read:
        read = f", {report.banks_read} read back from the bank cache" if report.banks_read else ""
        LOG.info(f"{len(frames)} frame(s), {report.banks_built} DPSF bank(s) built{read}")
    LOG.debug(f"where the time went: {_breakdown(stopwatch)}")
    return report


def _breakdown(stopwatch) -> str:
    """Imports, the compiled passes (the native module, numba's loaded from its cache or compiled), then each
    stage's seconds."""
    native, jit = sys.modules.get("rays_vfx.compute.native"), sys.modules.get("rays_vfx.compute.jit")
    passes = f"native passes {sum(native.LOADED_S):.3f} s, " if native is not None and native.LOADED_S else ""
    passes += f"compiled passes {jit.COMPILER_TIME.seconds:.2f} s, " if jit is not None else ""
    imports = f"imports {sum(_IMPORTED_S):.2f} s, " if _IMPORTED_S else ""
    return f"{imports}{passes}{stopwatch.line()}"


def _frame_done(
    report: RenderReport, target: Path, frame: int, status: str, timing: Any, total: int, progress: Progress | None
) -> None:
    """Record and log a finished frame."""
    report.frames[frame] = (target, status)
    if progress is not None:
        progress(len(report.frames), total, frame, status)
    if timing is None:
        reason = f"{params.PINHOLE_NOTE}: passed through" if status == "passed through" else status
        LOG.info(f"{target}: {reason}")
        return
    seconds = ", ".join(f"{k} {v:.2f}s" for k, v in timing.seconds.items())
    LOG.info(
        f"{target}: {timing.planes} planes, {timing.step_diopters:.4f} D apart, "
        f"largest kernel {timing.largest_kernel_px:.0f} px ({seconds})"
    )


def _frames_run(graph, frames, overwrite, scheduler, workers, progress) -> Iterator[tuple[int, str, Any]]:
    """(frame, status, report or None) as the executor finishes each frame."""
    if scheduler or workers:
        from rays_vfx.pipeline.distributed import render_on_cluster

        done = render_on_cluster(graph, frames, scheduler=scheduler, workers=workers or 0, overwrite=overwrite)
        for frame, status in done if progress else _progress(done, len(frames)):
            yield frame, status, None
        return
    from rays_vfx.pipeline.executors import run_frames

    run = run_frames(graph, frames, overwrite=overwrite)
    yield from run if progress else _progress(run, len(frames))


def _dpsf(args: argparse.Namespace) -> None:
    from rays_vfx.dpsf import eye_bank
    from rays_vfx.dpsf.bank import uniform_planes
    from rays_vfx.dpsf.bank_file import write_bank
    from rays_vfx.dpsf.pictures import contact_sheet, wavefront_and_mtf
    from rays_vfx.dpsf.sources import source_for
    from rays_vfx.optics.eye import pixel_pitch_rad, refraction_text
    from rays_vfx.pipeline.shot import eye_view

    rx, by_view = per_view(args.rx, "--rx")
    if by_view:
        raise InputError("--rx VIEW=...: dpsf builds one eye's bank; give the prescription alone")
    view = eye_view(
        args.eye,
        fov_deg=args.fov_deg,
        focus_distance_m=args.focus_distance_m,
        pupil_mm=args.pupil_mm,
        method=args.method,
        wavelengths_nm=args.wavelengths_nm,
        plane_step_d=args.plane_step_d,
        no_lca=args.no_lca,
        no_sce=args.no_sce,
        rx=rx,
        vertex_mm=args.vertex_mm,
    )
    eye = view.eye
    pitch = pixel_pitch_rad(args.fov_deg, args.width_px)
    if args.near_d < args.far_d:
        raise InputError(f"--near-d {args.near_d} is farther than --far-d {args.far_d}")
    planes = uniform_planes(
        args.far_d, args.near_d, args.plane_step_d, anchor_diopters=eye.accommodation_diopters, max_planes=512
    )
    bank = eye_bank(eye, planes, pitch, view.wavelengths_nm, method=view.method)
    worn = f" wearing {view.prescription}: eye + lens {refraction_text(eye.wavefront)}" if view.prescription else ""
    write_bank(
        bank,
        args.output,
        attributes={
            k: v
            for k, v in source_for(view).header(view).items()
            if k in (params.param("rx").header, "rays:refraction")
        },
    )
    stem = args.output.with_suffix("")
    title = f"{args.eye}{' + ' + str(view.prescription) if view.prescription else ''}"
    contact_sheet(bank, stem.with_name(stem.name + "_contact.png"), title=title)
    wavefront_and_mtf(eye, stem.with_name(stem.name + "_wavefront_mtf.png"), title=title)
    if worn:
        LOG.info(f"{args.eye}{worn}")
    LOG.info(
        f"{args.output}: {len(planes)} planes {planes[0]:.2f}..{planes[-1]:.2f} D, {view.method} method, "
        f"{pitch * 180 * 60 / math.pi:.3f} arcmin/px; {view.description}"
    )


def _run(args: argparse.Namespace) -> None:
    from rays_vfx.pipeline.graph import load_graph

    graph = load_graph(args.graph)
    from rays_vfx.io.sequence import parse_frames

    frames = parse_frames(args.frames or graph.frames or "1")
    execute(graph, frames, overwrite=args.overwrite, scheduler=args.scheduler, workers=args.workers)


def _contact_sheet(args: argparse.Namespace) -> None:
    from rays_vfx.dpsf.pictures import frames_contact_sheet
    from rays_vfx.io.flat import read_flat
    from rays_vfx.io.paths import refuse_overwriting_inputs
    from rays_vfx.io.sequence import frame_path, parse_frames

    frames = parse_frames(args.frames)
    refuse_overwriting_inputs([frame_path(args.pattern, f) for f in frames], [args.output])
    images = [(str(frame), read_flat(frame_path(args.pattern, frame)).rgba) for frame in frames]
    frames_contact_sheet(images, args.output, columns=args.columns)
    LOG.info(f"{args.output}: {len(images)} frames")


def _floats(text: str, flag: str, declared: params.Param) -> list[float]:
    items = text.split(",")
    if len(items) > 64:
        raise InputError(f"{flag}: at most 64 values, got {len(items)}")
    return [float(declared.check(item.strip(), flag)) for item in items]


def _compare(args: argparse.Namespace) -> None:
    from rays_vfx.dpsf.pictures import ray_versus_wave
    from rays_vfx.io.wavefront_files import load_wavefront
    from rays_vfx.optics.eye import Eye, pixel_pitch_rad

    wavefront, _ = load_wavefront(args.eye)
    eye = Eye(wavefront, wavefront.pupil_diameter_mm, math.inf, wavefront.wavelength_nm or 555.0, False, True)
    pupil = params.param("pupil_mm")
    defocus = dataclasses.replace(params.param("near_d"), name="defocus_d", flag="--defocus-d", maximum=20)
    pupils = [min(p, wavefront.pupil_diameter_mm) for p in _floats(args.pupils_mm, "--pupils-mm", pupil)]
    results = ray_versus_wave(
        eye,
        args.output,
        pupils_mm=pupils,
        defocus_diopters=_floats(args.defocus_d, "--defocus-d", defocus),
        pixel_pitch_rad=pixel_pitch_rad(args.fov_deg, args.width_px),
    )
    for size, values in results.items():
        LOG.info(f"{size:g} mm: " + ", ".join(f"{v:.3f}" for v in values))


COMMANDS: dict[str, Callable[[argparse.Namespace], None]] = {
    "info": _info,
    "render": _render,
    "dpsf": _dpsf,
    "run": _run,
    "contact-sheet": _contact_sheet,
    "compare-methods": _compare,
}
