"""Command line: argument parsing only; the work is done in :mod:`rays_vfx.pipeline`.

Exit codes: 0 success; 1 other rays_vfx error; 2 bad input; 3 missing file; 4 output failed; 70 internal error
(a bug: please report it with the traceback printed by ``RAYS_DEBUG=1``); 130 interrupted (Ctrl-C or SIGTERM;
no partial output is left).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from rays_vfx import __version__
from rays_vfx.dpsf import METHODS, eye_bank
from rays_vfx.dpsf.bank import uniform_planes
from rays_vfx.dpsf.bank_file import write_bank
from rays_vfx.errors import InputError, RaysError
from rays_vfx.io.color import ColorOptions
from rays_vfx.io.deep import is_deep, read_deep
from rays_vfx.io.exr import FAR_DEPTH_THRESHOLD, detect_layout, read_flat, read_parts
from rays_vfx.io.sequence import frame_path, parse_frames
from rays_vfx.io.wavefront_files import load_wavefront, preset_names
from rays_vfx.memory import retain_freed_memory
from rays_vfx.optics.eye import Eye, pixel_pitch_rad
from rays_vfx.optics.lens import ThinLens
from rays_vfx.pipeline.distributed import render_on_cluster
from rays_vfx.pipeline.graph import load_graph
from rays_vfx.pipeline.job import ChannelOptions, DepthOptions, EyeView, PlaneOptions
from rays_vfx.pipeline.sequence import SequenceJob, render_sequence
from rays_vfx.pipeline.shot import usd_sequence_job
from rays_vfx.render.composite import RenderSettings
from rays_vfx.reports import contact_sheet, frames_contact_sheet, ray_versus_wave, wavefront_and_mtf

EXIT_INTERNAL = 70
EXIT_INTERRUPTED = 130


def _add_channel_flags(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("channels (auto-detected unless given)")
    group.add_argument("--rgba-layer", help="colour layer prefix: '' for bare R G B A, 'ViewLayer.Combined', 'rgba'")
    group.add_argument("--depth-channel", help="full name of the depth channel, e.g. 'ViewLayer.Depth.Z'")
    group.add_argument("--rgba-part", help="name of the part holding the colour (multi-part EXR)")
    group.add_argument("--depth-part", help="name of the part holding the depth (multi-part EXR)")


def _add_eye_flags(parser: argparse.ArgumentParser, *, required: bool) -> None:
    group = parser.add_argument_group("eye (a viewer)")
    group.add_argument("--eye", required=required, help=f"preset ({', '.join(preset_names())}) or wavefront file")
    group.add_argument("--pupil-mm", type=float, help="simulation pupil (default: the measured one)")
    group.add_argument("--method", choices=sorted(METHODS), default="ray", help="DPSF method (default ray)")
    group.add_argument("--wavelengths-nm", default="450,550,610", help="one gives a monochromatic bank")
    group.add_argument("--no-lca", action="store_true", help="no longitudinal chromatic aberration")
    group.add_argument("--no-sce", action="store_true", help="no Stiles-Crawford apodisation")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rays-vfx", description="Physically based defocus of EXR frames.")
    parser.add_argument("--version", action="version", version=f"rays_vfx {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    info = sub.add_parser("info", help="list an EXR's parts and channels, and what is detected as colour/depth")
    info.add_argument("file", type=Path)
    _add_channel_flags(info)

    render = sub.add_parser("render", help="defocus EXR frames through a thin lens, an eye, or a USD shot's camera")
    render.add_argument("input", help="sharp scene-linear EXR with depth, a frame pattern (####, %%04d, $F4), or a "
                        "USD shot (shot.usda) holding the job's settings")  # fmt: skip
    render.add_argument("-o", "--output", help="output EXR or frame pattern")
    shot = render.add_argument_group("USD shot (rack focus)")
    shot.add_argument("--usd", type=Path, help="USD stage whose camera (and eye) drive the frames")
    shot.add_argument("--camera", help="camera prim path (default: the shot's, or the only camera)")
    shot.add_argument("--eye-prim", help="prim with RaysEyeAPI (default: the shot's, or the camera if it has one)")
    shot.add_argument("--frames", help="frame range, e.g. 1001-1096 or 1001-1096x2")
    farm = render.add_argument_group("scale-out (Dask distributed)")
    farm.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://10.0.0.5:8786: frames become tasks")
    farm.add_argument("--workers", type=int, help="start a local cluster of N worker processes on loopback")
    lens = render.add_argument_group("lens (a camera)")
    lens.add_argument("--focal-length-mm", type=float)
    lens.add_argument("--fstop", type=float, help="f-number N (aperture diameter = f/N)")
    lens.add_argument("--sensor-width-mm", type=float, default=36.0, help="film-back width (default 36)")
    lens.add_argument("--blades", type=int, default=0, help="aperture blades (0 = circular)")
    lens.add_argument("--blade-rotation-deg", type=float, default=0.0)
    render.add_argument(
        "--focus-distance-m",
        type=float,
        help="planar distance in focus (a lens's focus, an eye's accommodation; inf allowed for eyes); "
        "with --usd the camera's time-sampled focusDistance is used instead",
    )
    _add_eye_flags(render, required=False)
    render.add_argument("--fov-deg", type=float, help="horizontal field of view of the frame (with --eye)")
    depth = render.add_argument_group("depth")
    depth.add_argument("--depth-kind", choices=("planar", "distance"), default="planar")
    depth.add_argument("--depth-unit-m", type=float, default=1.0, help="metres per depth unit (default 1)")
    planes = render.add_argument_group("planes")
    planes.add_argument(
        "--coc-step-px", type=float, default=PlaneOptions().coc_step_px, help="lens: max blur step between planes (px)"
    )
    planes.add_argument("--plane-step-d", type=float, default=0.25, help="eye: plane spacing in diopters")
    planes.add_argument("--max-planes", type=int, default=256)
    planes.add_argument("--no-fill", action="store_true", help="no occlusion fill (plain layered blur)")
    render.add_argument("--overwrite", action="store_true", help="render every frame (default: skip up-to-date ones)")
    render.add_argument(
        "--aovs",
        choices=("defocus", "passthrough"),
        default="defocus",
        help="other channels: defocused like the beauty (IDs/cryptomatte untouched), or all untouched",
    )
    _add_channel_flags(render)
    color = render.add_argument_group("colour (OpenColorIO)")
    color.add_argument("--ocio", help="OCIO config (default: $OCIO, else ocio://studio-config-latest)")
    color.add_argument("--input-colorspace", help="colorspace of the input (default: the file's, else scene_linear)")
    color.add_argument("--display", help="display for PNG/JPEG/TIFF/DPX outputs (default: the config's)")
    color.add_argument("--view", help="view for display-referred outputs (default: the display's)")

    dpsf = sub.add_parser("dpsf", help="build an eye's DPSF bank (multi-part EXR) with a contact sheet and MTF plot")
    _add_eye_flags(dpsf, required=True)
    dpsf.add_argument("--fov-deg", type=float, required=True, help="horizontal field of view of the image")
    dpsf.add_argument("--width-px", type=int, required=True, help="image width: sets the pixel pitch")
    dpsf.add_argument("--focus-distance-m", type=float, required=True, help="accommodation distance")
    dpsf.add_argument("--near-d", type=float, default=4.0, help="nearest plane, diopters (default 4)")
    dpsf.add_argument("--far-d", type=float, default=0.0, help="farthest plane, diopters (default 0 = infinity)")
    dpsf.add_argument("--plane-step-d", type=float, default=0.25)
    dpsf.add_argument("-o", "--output", type=Path, required=True, help="bank EXR; PNGs are written beside it")

    run = sub.add_parser("run", help="run a node graph (JSON, schema rays_vfx.Graph.1) frame by frame")
    run.add_argument("graph", type=Path)
    run.add_argument("--frames", default="1", help="frame range")

    sheet = sub.add_parser("contact-sheet", help="a PNG of thumbnails of a frame sequence (sRGB preview)")
    sheet.add_argument("pattern", help="EXR frame pattern (####, %%04d, $F4)")
    sheet.add_argument("--frames", required=True, help="frame range, e.g. 1001-1048")
    sheet.add_argument("--columns", type=int, default=8)
    sheet.add_argument("-o", "--output", type=Path, required=True, help="PNG")

    compare = sub.add_parser("compare-methods", help="plot where ray- and wave-optics DPSFs differ")
    compare.add_argument("--eye", required=True, help="preset name or wavefront file")
    compare.add_argument("--pupils-mm", default="3,5,7")
    compare.add_argument("--defocus-d", default="0,0.25,0.5,1,1.5,2,3")
    compare.add_argument("--fov-deg", type=float, default=46.0)
    compare.add_argument("--width-px", type=int, default=1280)
    compare.add_argument("-o", "--output", type=Path, required=True, help="PNG")
    return parser


def _channels(args: argparse.Namespace) -> ChannelOptions:
    return ChannelOptions(args.rgba_layer, args.depth_channel, args.rgba_part, args.depth_part)


def _info(args: argparse.Namespace) -> None:
    if is_deep(args.file):
        deep = read_deep(args.file, rgba_layer=args.rgba_layer, depth_channel=args.depth_channel)
        found = deep.channels
        counts = np.bincount(deep.pixel, minlength=deep.height * deep.width)
        print(f"deep image {deep.width}x{deep.height}: {len(deep.z)} samples, {deep.samples_per_pixel:.2f} per pixel "
              f"(max {counts.max()}), {int(np.count_nonzero(deep.zback > deep.z))} volumetric")  # fmt: skip
        print(f"channels: {', '.join(deep.channel_names)}")
        print(f"detected: colour {', '.join(found.rgba[:3])}; alpha {found.rgba[3]}; depth {found.z}"
              f"{'; back depth ' + found.zback if found.zback else ' (point samples, no ZBack)'}")  # fmt: skip
        print(f"depth range: {deep.z.min():.6g} .. {deep.zback.max():.6g}")
        return
    parts = read_parts(args.file)
    for part in parts:
        spec = part.spec
        print(f"part {part.index} '{part.name}': {spec.width}x{spec.height}, channels: {', '.join(part.channel_names)}")
    channels = _channels(args)
    layout = detect_layout(
        parts,
        args.file,
        rgba_layer=channels.rgba_layer,
        depth_channel=channels.depth_channel,
        rgba_part=channels.rgba_part,
        depth_part=channels.depth_part,
    )
    print(f"detected: {layout.describe([p.name for p in parts])}")
    depth = parts[layout.depth.part].pixels[:, :, layout.depth.channel]  # type: ignore[index]
    finite = depth[np.isfinite(depth) & (depth < FAR_DEPTH_THRESHOLD)]
    far = depth.size - finite.size
    if finite.size:
        print(f"depth range: {finite.min():.6g} .. {finite.max():.6g} (file units); {far} pixel(s) at infinity/NaN")
    else:
        print(f"depth range: every pixel at infinity or NaN ({far})")


def _wavelengths(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(w) for w in text.split(","))
    except ValueError:
        raise InputError(f"--wavelengths-nm: expected numbers separated by commas, got {text!r}") from None


def _floats(text: str, flag: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError(f"{flag}: expected numbers separated by commas, got {text!r}") from None


def _eye(args: argparse.Namespace, focus_distance_m: float) -> tuple[Eye, str]:
    wavefront, description = load_wavefront(args.eye)
    pupil = args.pupil_mm if args.pupil_mm is not None else wavefront.pupil_diameter_mm
    reference = wavefront.wavelength_nm or 555.0
    eye = Eye(wavefront, pupil, focus_distance_m, reference, not args.no_lca, not args.no_sce)
    return eye, description


def _optics(args: argparse.Namespace) -> ThinLens | EyeView:
    if args.eye is not None:
        if args.fov_deg is None:
            raise InputError("--eye needs --fov-deg (the frame's horizontal field of view)")
        eye, description = _eye(args, args.focus_distance_m)
        return EyeView(
            eye, args.fov_deg, args.method, _wavelengths(args.wavelengths_nm), args.plane_step_d, description
        )
    if args.focal_length_mm is None or args.fstop is None:
        raise InputError("render needs a lens (--focal-length-mm and --fstop) or an eye (--eye)")
    return ThinLens(
        focal_length_mm=args.focal_length_mm,
        f_number=args.fstop,
        focus_distance_m=args.focus_distance_m,
        sensor_width_mm=args.sensor_width_mm,
        blades=args.blades,
        blade_rotation_deg=args.blade_rotation_deg,
    )


def _render(args: argparse.Namespace) -> None:
    options = {
        "depth": DepthOptions(kind=args.depth_kind, unit_m=args.depth_unit_m),
        "channels": _channels(args),
        "planes": PlaneOptions(coc_step_px=args.coc_step_px, max_planes=args.max_planes),
        "settings": RenderSettings(fill_occluded=not args.no_fill),
        "color": ColorOptions(args.ocio, args.input_colorspace, args.display, args.view),
        "overwrite": args.overwrite,
        "aov_mode": args.aovs,
    }
    usd = args.usd or (Path(args.input) if Path(args.input).suffix in (".usd", ".usda", ".usdc") else None)
    if usd is None:
        if args.output is None:
            raise InputError("render needs -o/--output")
        if args.focus_distance_m is None:
            raise InputError("render needs --focus-distance-m (or a USD camera with --usd)")
        optics = _optics(args)
        frames = parse_frames(args.frames) if args.frames else [0]
        job = SequenceJob(args.input, args.output, frames, lambda _frame: optics, **options)
    else:
        base = SequenceJob("" if args.usd is None else args.input, args.output or "", [], lambda _f: None, **options)
        job = usd_sequence_job(usd, base, camera=args.camera, eye=args.eye_prim, frames=args.frames,
                               plane_step_diopters=args.plane_step_d)  # fmt: skip
    if args.scheduler or args.workers:
        done = render_on_cluster(job, scheduler=args.scheduler, workers=args.workers or 0)
        for frame, status in tqdm(done, total=len(job.frames), unit="frame", leave=False):
            print(f"{frame_path(job.output_pattern, frame)}: {status}")
        return
    frames = tqdm(render_sequence(job), total=len(job.frames), unit="frame", disable=len(job.frames) < 2, leave=False)
    for frame, status, report in frames:
        target = frame_path(job.output_pattern, frame)
        if report is None:
            reason = "fStop = 0, no depth of field: passed through" if status == "passed through" else "up to date"
            frames.write(f"{target}: {reason}")
            continue
        timing = ", ".join(f"{k} {v:.2f}s" for k, v in report.seconds.items())
        frames.write(
            f"{target}: {report.planes} planes, {report.step_diopters:.4f} D apart, "
            f"largest kernel {report.largest_kernel_px:.0f} px ({timing})"
        )
    if job.banks.builds:
        print(f"{len(job.frames)} frame(s), {job.banks.builds} DPSF bank(s) built")


def _dpsf(args: argparse.Namespace) -> None:
    eye, description = _eye(args, args.focus_distance_m)
    pitch = pixel_pitch_rad(args.fov_deg, args.width_px)
    planes = uniform_planes(args.far_d, args.near_d, args.plane_step_d, anchor_diopters=eye.accommodation_diopters,
                            max_planes=512)  # fmt: skip
    bank = eye_bank(eye, planes, pitch, _wavelengths(args.wavelengths_nm), method=args.method)
    write_bank(bank, args.output)
    stem = args.output.with_suffix("")
    contact_sheet(bank, stem.with_name(stem.name + "_contact.png"), title=str(args.eye))
    wavefront_and_mtf(eye, stem.with_name(stem.name + "_wavefront_mtf.png"), title=str(args.eye))
    print(f"{args.output}: {len(planes)} planes {planes[0]:.2f}..{planes[-1]:.2f} D, {args.method} method, "
          f"{pitch * 180 * 60 / 3.141592653589793:.3f} arcmin/px; {description}")  # fmt: skip


def _run(args: argparse.Namespace) -> None:
    graph = load_graph(args.graph)
    for frame, outputs in graph.run(parse_frames(args.frames)):
        print(f"frame {frame}: " + ", ".join(f"{name} → {value}" for name, value in outputs.items()))


def _contact_sheet(args: argparse.Namespace) -> None:
    images = []
    for frame in parse_frames(args.frames):
        flat = read_flat(frame_path(args.pattern, frame))
        images.append((str(frame), flat.rgba))
    frames_contact_sheet(images, args.output, columns=args.columns)
    print(f"{args.output}: {len(images)} frames")


def _compare(args: argparse.Namespace) -> None:
    eye, _ = _eye(argparse.Namespace(eye=args.eye, pupil_mm=None, no_lca=True, no_sce=False), math.inf)
    pupils = [min(p, eye.wavefront.pupil_diameter_mm) for p in _floats(args.pupils_mm, "--pupils-mm")]
    results = ray_versus_wave(
        eye, args.output, pupils_mm=pupils, defocus_diopters=_floats(args.defocus_d, "--defocus-d"),
        pixel_pitch_rad=pixel_pitch_rad(args.fov_deg, args.width_px),
    )  # fmt: skip
    for pupil, values in results.items():
        print(f"{pupil:g} mm: " + ", ".join(f"{v:.3f}" for v in values))


def _terminate(signum: int, _frame) -> None:
    """SIGTERM (a farm stopping the job) unwinds like Ctrl-C: temporary files are removed on the way out."""
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    retain_freed_memory()
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminate)
    try:
        {
            "info": _info,
            "render": _render,
            "dpsf": _dpsf,
            "compare-methods": _compare,
            "contact-sheet": _contact_sheet,
            "run": _run,
        }[args.command](args)
    except RaysError as error:
        print(f"rays-vfx: error: {error}", file=sys.stderr)
        return error.exit_code
    except KeyboardInterrupt:
        print("rays-vfx: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as error:  # a bug, not bad input: say so in one line unless debugging
        if os.environ.get("RAYS_DEBUG"):
            raise
        print(
            f"rays-vfx: internal error: {type(error).__name__}: {error} (set RAYS_DEBUG=1 for a traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    return 0


if __name__ == "__main__":
    sys.exit(main())
