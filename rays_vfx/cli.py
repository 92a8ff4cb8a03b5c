"""Command line: argument parsing only; the work is done in :mod:`rays_vfx.pipeline`.

Exit codes: 0 success; 1 other rays_vfx error; 2 bad input; 3 missing file; 4 output failed; 70 internal error
(a bug: please report it with the traceback printed by ``RAYS_DEBUG=1``); 130 interrupted.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rays_vfx import __version__
from rays_vfx.errors import RaysError
from rays_vfx.io.exr import FAR_DEPTH_THRESHOLD, detect_layout, read_parts
from rays_vfx.optics.lens import ThinLens
from rays_vfx.pipeline.job import ChannelOptions, DepthOptions, PlaneOptions, render_file
from rays_vfx.render.composite import RenderSettings

EXIT_INTERNAL = 70
EXIT_INTERRUPTED = 130


def _add_channel_flags(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("channels (auto-detected unless given)")
    group.add_argument("--rgba-layer", help="colour layer prefix: '' for bare R G B A, 'ViewLayer.Combined', 'rgba'")
    group.add_argument("--depth-channel", help="full name of the depth channel, e.g. 'ViewLayer.Depth.Z'")
    group.add_argument("--rgba-part", help="name of the part holding the colour (multi-part EXR)")
    group.add_argument("--depth-part", help="name of the part holding the depth (multi-part EXR)")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rays-vfx", description="Physically based defocus of EXR frames.")
    parser.add_argument("--version", action="version", version=f"rays_vfx {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    info = sub.add_parser("info", help="list an EXR's parts and channels, and what is detected as colour/depth")
    info.add_argument("file", type=Path)
    _add_channel_flags(info)

    render = sub.add_parser("render", help="defocus an EXR through a thin lens")
    render.add_argument("input", type=Path, help="sharp scene-linear EXR with depth")
    render.add_argument("-o", "--output", type=Path, required=True, help="output EXR")
    lens = render.add_argument_group("lens")
    lens.add_argument("--focal-length-mm", type=float, required=True)
    lens.add_argument("--fstop", type=float, required=True, help="f-number N (aperture diameter = f/N)")
    lens.add_argument("--focus-distance-m", type=float, required=True, help="planar distance in focus")
    lens.add_argument("--sensor-width-mm", type=float, default=36.0, help="film-back width (default 36)")
    lens.add_argument("--blades", type=int, default=0, help="aperture blades (0 = circular)")
    lens.add_argument("--blade-rotation-deg", type=float, default=0.0)
    depth = render.add_argument_group("depth")
    depth.add_argument("--depth-kind", choices=("planar", "distance"), default="planar")
    depth.add_argument("--depth-unit-m", type=float, default=1.0, help="metres per depth unit (default 1)")
    planes = render.add_argument_group("planes")
    planes.add_argument("--coc-step-px", type=float, default=1.0, help="max blur step between planes (px)")
    planes.add_argument("--max-planes", type=int, default=256)
    planes.add_argument("--no-fill", action="store_true", help="no occlusion fill (plain layered blur)")
    _add_channel_flags(render)
    return parser


def _channels(args: argparse.Namespace) -> ChannelOptions:
    return ChannelOptions(args.rgba_layer, args.depth_channel, args.rgba_part, args.depth_part)


def _info(args: argparse.Namespace) -> None:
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


def _render(args: argparse.Namespace) -> None:
    lens = ThinLens(
        focal_length_mm=args.focal_length_mm,
        f_number=args.fstop,
        focus_distance_m=args.focus_distance_m,
        sensor_width_mm=args.sensor_width_mm,
        blades=args.blades,
        blade_rotation_deg=args.blade_rotation_deg,
    )
    report = render_file(
        args.input,
        args.output,
        lens,
        depth=DepthOptions(kind=args.depth_kind, unit_m=args.depth_unit_m),
        channels=_channels(args),
        planes=PlaneOptions(coc_step_px=args.coc_step_px, max_planes=args.max_planes),
        settings=RenderSettings(fill_occluded=not args.no_fill),
    )
    timing = ", ".join(f"{k} {v:.2f}s" for k, v in report.seconds.items())
    print(
        f"{args.output}: {report.planes} planes, {report.step_diopters:.4f} D apart, "
        f"largest blur {report.max_coc_px:.1f} px ({timing})"
    )


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        {"info": _info, "render": _render}[args.command](args)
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
