"""The shot both sides of the production benchmark agree on (bench_production.py and, under Blender's own Python,
blender_production.py): declared once, parsed on each side, and handed from one to the other as flags."""

from __future__ import annotations

import argparse

#: (flag, type, default, help): the truth-suite scene, frame size, focus pull and lens overrides.
SHOT_FLAGS = (
    ("--scene", str, "silhouette", "a scene of tests/truth/blender_scenes.py"),
    ("--width", int, 1920, "frame width (px)"),
    ("--height", int, 1080, "frame height (px)"),
    ("--frames", int, 8, "frames of the focus pull"),
    ("--near-m", float, 3.0, "focus at the first frame (m)"),
    ("--far-m", float, 5.0, "focus at the last frame (m)"),
    ("--focal-length-mm", float, None, "override the scene's focal length"),
    ("--f-number", float, None, "override the scene's f-number"),
    ("--blender-frames", int, 3, "frames of the pull Blender's Defocus is timed on"),
)


def add_shot_arguments(parser: argparse.ArgumentParser) -> None:
    for flag, kind, default, text in SHOT_FLAGS:
        parser.add_argument(flag, type=kind, default=default, help=text)


def shot_arguments(args: argparse.Namespace) -> list[str]:
    """The shot's flags as parsed, for the other side's command line (unset overrides left out)."""
    out: list[str] = []
    for flag, *_ in SHOT_FLAGS:
        value = getattr(args, flag[2:].replace("-", "_"))
        if value is not None:
            out += [flag, str(value)]
    return out
