"""Command line: flags (derived from :mod:`rays_vfx.params`), logging and exit codes; the work is done in
:mod:`rays_vfx.pipeline`. Heavy modules are imported only once a command runs, so ``--help`` is instant and an
interrupt at any moment, start-up included, exits 130 cleanly.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rays_vfx import __version__, params
from rays_vfx.errors import RaysError
from rays_vfx.pipeline import stop

EXIT_USAGE = 2
EXIT_INTERNAL = 70
EXIT_INTERRUPTED = 130
LOG = logging.getLogger("rays_vfx")
#: Commands that render frames.
_RENDERING = ("render", "run")

EPILOG = """\
exit codes:
  0    done
  2    bad input or flag (do not retry)
  3    a missing input file
  4    an output could not be written (disk, permissions: retry elsewhere)
  70   internal error: a bug (RAYS_DEBUG=1 prints the traceback)
  75   a Dask scheduler or worker did not answer in time (retry later)
  130  interrupted (Ctrl-C or SIGTERM); no partial output is left

environment:
  OCIO                      OpenColorIO config when --ocio is not given
  RAYS_MEMORY_BUDGET_MB     memory a job may plan to use, MiB (default 8192)
  RAYS_MAX_DEEP_SAMPLES     most samples in one deep frame (default 60000000)
  RAYS_BANK_CACHE_MB        DPSF banks kept on disk for later tasks (default 1024; 0: none)
  RAYS_CACHE_DIR            cache folder for compiled passes and banks (default ~/.cache/rays_vfx)
  RAYS_USD_ALLOWED_ROOTS    extra folders USD layers may come from (os.pathsep-separated)
  RAYS_NODE_MANIFESTS       JSON node manifests (os.pathsep-separated)
  RAYS_DEBUG                set to 1 for tracebacks of internal errors
"""

RENDER_EXAMPLES = """\
examples:
  rays-vfx render shot.0001.exr -o dof.0001.exr --focal-length-mm 50 --fstop 1.4 --focus-distance-m 3
  rays-vfx render in.####.exr -o out.####.exr --frames 1001-1096 --usd shot.usda --camera /World/Cam
  rays-vfx render shot.usda                      # everything from the shot prim (RaysShotAPI)
  rays-vfx render plate.exr -o seen.exr --eye keratoconus --pupil-mm 5 --fov-deg 46 --focus-distance-m 2
  rays-vfx render plate.exr -o dof.png --focal-length-mm 50 --fstop 2 --focus-distance-m 3  # display-referred

frame patterns: #### (one # per digit, as Nuke; @ likewise), %04d, $F4. Ranges: 1001-1096, 1001-1096x2,
1,5,10-12. A path without a pattern is a still that serves every frame.
"""


class _UsageError(Exception):
    """argparse's complaint, reported in one line (exit 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        command = self.prog.removeprefix("rays-vfx").strip()
        raise _UsageError(f"{command}: {message}" if command else message)


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.default in (None, False, argparse.SUPPRESS) or "%(default)" in text:
            return text
        return f"{text} (default: %(default)s)"


def _channel_flags(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("channels (auto-detected unless given)")
    group.add_argument("--rgba-layer", help="colour layer prefix: '' for bare R G B A, 'ViewLayer.Combined', 'rgba'")
    group.add_argument("--depth-channel", help="full name of the depth channel, e.g. 'ViewLayer.Depth.Z'")
    group.add_argument("--rgba-part", help="name of the part holding the colour (multi-part EXR)")
    group.add_argument("--depth-part", help="name of the part holding the depth (multi-part EXR)")
    group.add_argument(
        "--views",
        help="views of a stereo (multi-view) EXR to render, comma-separated, as Nuke's "
        "views (default: every view; the others pass through); --view is the OCIO view",
    )


def _eye_flags(parser: argparse.ArgumentParser, *, required: bool, defaults: bool) -> None:
    group = parser.add_argument_group("eye (a viewer)")
    from rays_vfx.io.presets import preset_names  # JSON only: cheap

    per_view = "" if required else "; VIEW=EYE for one view of a stereo frame, repeated per view"
    group.add_argument(
        "--eye",
        required=required,
        action="store" if required else "append",
        help=f"preset ({', '.join(preset_names())}) or wavefront file{per_view}",
    )
    for declared in params.EYE:
        if declared.name != "fov_deg":
            declared.add_to(group, default=... if defaults else None)


def _declared(parser: argparse._ActionsContainer, declarations: Sequence[params.Param], **kwargs: Any) -> None:
    for declared in declarations:
        declared.add_to(parser, **kwargs)


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="rays-vfx",
        description="Physically based defocus of EXR frames (RAYS: Render As You See).",
        epilog=EPILOG,
        formatter_class=_Formatter,
    )
    parser.add_argument("--version", action="version", version=f"rays_vfx {__version__}")
    parser.add_argument("-q", "--quiet", action="store_true", help="only warnings and errors")
    parser.add_argument("-v", "--verbose", action="store_true", help="also debugging messages")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    def command(name: str, text: str, examples: str = "") -> argparse.ArgumentParser:
        parser = sub.add_parser(
            name, help=text, description=text, epilog=examples + "\n" + EPILOG, formatter_class=_Formatter
        )
        # also after the command (rays-vfx render ... -q); SUPPRESS keeps a flag given before it
        parser.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS, help="only warnings")
        parser.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS, help="debugging too")
        return parser

    info = command(
        "info",
        "list an EXR's parts and channels, and what is detected as colour, depth and colourspace",
        "example:\n  rays-vfx info shot.0001.exr\n",
    )
    info.add_argument("file", type=Path)
    _channel_flags(info)
    _declared(info.add_argument_group("depth"), params.DEPTH)
    info.add_argument("--ocio", help="OCIO config (default: $OCIO, else ocio://studio-config-latest)")

    render = command(
        "render", "defocus EXR frames through a thin lens, an eye, or a USD shot's camera", RENDER_EXAMPLES
    )
    render.add_argument(
        "input",
        help="sharp scene-linear EXR with depth, a frame pattern, or a USD shot (shot.usda) holding the job's settings",
    )
    render.add_argument("-o", "--output", help="output EXR (or PNG/JPEG/TIFF/DPX, display-referred) or pattern")
    shot = render.add_argument_group("USD shot (rack focus); a lens or eye flag given overrides the stage's value")
    shot.add_argument("--usd", type=Path, help="USD stage whose camera (and eye) drive the frames")
    shot.add_argument("--camera", help="camera prim path (default: the shot's, or the only camera)")
    shot.add_argument("--eye-prim", help="prim with RaysEyeAPI (default: the shot's, or the camera if it has one)")
    shot.add_argument("--frames", help="frame range, e.g. 1001-1096 or 1001-1096x2")
    shot.add_argument(
        "--usd-allowed-roots",
        help="strict mode: USD layers and assets may only come from these "
        "folders (os.pathsep-separated), however they are named",
    )
    _farm_flags(render)
    render.add_argument(
        "--save-graph", type=Path, help="also write the render's node graph (JSON) here, for 'rays-vfx run'"
    )
    _declared(render.add_argument_group("lens (a camera)"), params.LENS + params.REAL_LENS, default=None)
    _eye_flags(render, required=False, defaults=False)
    params.param("fov_deg").add_to(render)
    _declared(render.add_argument_group("depth"), params.DEPTH, default=None)  # (a USD shot may say)
    planes = render.add_argument_group("planes")
    _declared(planes, params.PLANES, default=None)
    planes.add_argument("--no-fill", action="store_true", help="no occlusion fill (plain layered blur)")
    _declared(render, params.DEFOCUS)
    _declared(render.add_argument_group("visibility (deep input)"), params.VISIBILITY, default=None)  # (or the shot)
    render.add_argument("--overwrite", action="store_true", help="render every frame (default: skip up-to-date ones)")
    _channel_flags(render)
    color = render.add_argument_group("colour (OpenColorIO)")
    color.add_argument("--ocio", help="OCIO config (default: $OCIO, else ocio://studio-config-latest)")
    color.add_argument(
        "--input-colorspace",
        help="colorspace of the input (default: the file's tag, its "
        "chromaticities, else linear Rec.709, the OpenEXR default)",
    )
    color.add_argument("--display", help="display for PNG/JPEG/TIFF/DPX outputs (default: the config's)")
    color.add_argument("--view", help="view for display-referred outputs (default: the display's)")

    dpsf = command(
        "dpsf",
        "build an eye's DPSF bank (multi-part EXR) with a contact sheet and MTF plot",
        "example:\n  rays-vfx dpsf --eye keratoconus --pupil-mm 5 --fov-deg 46 --width-px 1280 "
        "--focus-distance-m 2 -o bank.exr\n",
    )
    _eye_flags(dpsf, required=True, defaults=True)
    params.param("fov_deg").add_to(dpsf, required=True)
    params.param("width_px").add_to(dpsf, required=True)
    params.param("focus_distance_m").add_to(dpsf, default=None, required=True)
    _declared(dpsf, (params.param("near_d"), params.param("far_d"), params.param("plane_step_d")))
    dpsf.add_argument("-o", "--output", type=Path, required=True, help="bank EXR; PNGs are written beside it")

    run = command(
        "run",
        "run a node graph (JSON, schema rays_vfx.Graph.2) frame by frame, resuming like render",
        "example:\n  rays-vfx render shot.usda --save-graph shot.json\n  rays-vfx run shot.json --frames 1001-1048\n",
    )
    run.add_argument("graph", type=Path)
    run.add_argument("--frames", help="frame range (default: the graph's own, else 1)")
    run.add_argument("--overwrite", action="store_true", help="render every frame (default: skip up-to-date ones)")
    _farm_flags(run)

    sheet = command(
        "contact-sheet",
        "a PNG of thumbnails of a frame sequence (sRGB preview)",
        "example:\n  rays-vfx contact-sheet out.####.exr --frames 1001-1048x4 -o sheet.png\n",
    )
    sheet.add_argument("pattern", help="EXR frame pattern (####, %%04d, $F4)")
    sheet.add_argument("--frames", required=True, help="frame range, e.g. 1001-1048")
    params.param("columns").add_to(sheet)
    sheet.add_argument("-o", "--output", type=Path, required=True, help="PNG")

    compare = command(
        "compare-methods",
        "plot where ray- and wave-optics DPSFs differ",
        "example:\n  rays-vfx compare-methods --eye normal_mean --pupils-mm 3,5,7 -o ray_vs_wave.png\n",
    )
    compare.add_argument("--eye", required=True, help="preset name or wavefront file")
    compare.add_argument("--pupils-mm", default="3,5,7", help="pupil diameters, comma-separated")
    compare.add_argument("--defocus-d", default="0,0.25,0.5,1,1.5,2,3", help="defocus values, comma-separated")
    params.param("fov_deg").add_to(compare, default=46.0)
    params.param("width_px").add_to(compare, default=1280)
    compare.add_argument("-o", "--output", type=Path, required=True, help="PNG")
    return parser


def command_parser(command: str) -> argparse.ArgumentParser:
    """The parser of one command (its flags: what the Python API's keywords are named after)."""
    sub = next(a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[command]


def _farm_flags(parser: argparse.ArgumentParser) -> None:
    farm = parser.add_argument_group("scale-out (Dask distributed)")
    farm.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://10.0.0.5:8786: frames become tasks")
    farm.add_argument(
        "--workers",
        type=_positive_int("--workers", 256),
        help="start a local cluster of N worker processes on loopback",
    )


def _positive_int(flag: str, most: int):
    def convert(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if not 1 <= value <= most:
            raise argparse.ArgumentTypeError(f"must be in [1, {most}], got {value}")
        return value

    return convert


class _StreamHandler(logging.Handler):
    """Messages to stdout (info, debug) or stderr (warnings, errors), whichever streams are current."""

    def emit(self, record: logging.LogRecord) -> None:
        stream = sys.stderr if record.levelno >= logging.WARNING else sys.stdout
        try:
            stream.write(self.format(record) + "\n")
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing to tell
            pass


def _configure_logging(quiet: bool, verbose: bool) -> None:
    if not any(isinstance(h, _StreamHandler) for h in LOG.handlers):
        handler = _StreamHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        LOG.addHandler(handler)
        LOG.propagate = False
    LOG.setLevel(logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO)
    logging.captureWarnings(True)  # a library's warning is a debugging message, not a line of its own on stderr
    warnings = logging.getLogger("py.warnings")
    warnings.handlers = [h for h in LOG.handlers if isinstance(h, _StreamHandler)] if verbose else []
    warnings.propagate = False
    warnings.setLevel(logging.WARNING if verbose else logging.CRITICAL + 1)


def _one_line(message: str) -> str:
    """A message as one line: a library's multi-line text joined with '; '."""
    return "; ".join(line.strip() for line in message.strip().splitlines() if line.strip())


def main(argv: Sequence[str] | None = None) -> int:
    stop.install()
    try:
        return _main(argv)
    except KeyboardInterrupt:
        stop.stopped()
        print("rays-vfx: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _main(argv: Sequence[str] | None) -> int:
    try:
        args = _parser().parse_args(argv)
    except _UsageError as error:
        print(f"rays-vfx: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except SystemExit as done:  # --help, --version
        return int(done.code or 0)
    _configure_logging(args.quiet, args.verbose)
    if args.command in _RENDERING:  # on a fresh cache, a second process compiles a frame's passes from now on
        from rays_vfx.compute import precompile  # (subprocess, hashlib: not for info or --help)

        precompile.start_early()
    try:
        with stop.held():  # a stop during the imports waits here for them (pxr's cannot be interrupted cleanly)
            from rays_vfx import commands
            from rays_vfx.io.limits import apply_process_limits, check_environment

            commands.preload(args.command)
        stop.check()
        check_environment()
        apply_process_limits()
        commands.run(args.command, args)
        stop.check()
    except RaysError as error:
        print(f"rays-vfx: error: {_one_line(str(error))}", file=sys.stderr)
        return error.exit_code
    except KeyboardInterrupt:
        raise
    except Exception as error:  # a bug, not bad input: say so in one line unless debugging
        if os.environ.get("RAYS_DEBUG"):
            raise
        message = _one_line(str(error))
        print(
            f"rays-vfx: internal error: {type(error).__name__}: {message} (set RAYS_DEBUG=1 for a traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    finally:
        precompile = sys.modules.get("rays_vfx.compute.precompile")
        if precompile is not None:
            precompile.stop_early()
    return 0


if __name__ == "__main__":
    sys.exit(main())
