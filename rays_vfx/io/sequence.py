"""Frame patterns and ranges (fileseq): ``####`` (one digit per #, as Nuke; fileseq's and oiiotool's default is
four digits per #), ``%04d`` and ``$F4``; ranges like ``1001-1096``, ``1001-1096x2`` (every second frame) or
``1,5,10-12``. A path without a pattern is a still that serves every frame. Anything else in a range (a space, a
``:``, letters) is an error rather than a guess."""

from __future__ import annotations

import functools
import os
import re
from pathlib import Path

import fileseq

from rays_vfx.errors import InputError

#: More frames than this in one range is taken for a typo.
MAX_FRAMES = 1_000_000

_PLACEHOLDER = re.compile(r"#+|@+|%0?\d*d|\$F\d*")
_RANGE_ITEM = r"-?\d+(?:--?\d+(?:x[1-9]\d*)?)?"
_RANGE = re.compile(rf"{_RANGE_ITEM}(?:,{_RANGE_ITEM})*")


def is_sequence(pattern: str) -> bool:
    """Whether ``pattern`` names a frame sequence (has a frame-number placeholder); other paths are stills and
    never reach the pattern parser (a name like ``shot_f1.4.exr`` is not a sequence)."""
    return bool(_PLACEHOLDER.search(Path(str(pattern)).name))


@functools.lru_cache(maxsize=64)
def _sequence(pattern: str) -> fileseq.FileSequence:
    """The parsed ``pattern``, parsed once: fileseq's parser costs about 1.6 ms, and a frame's nodes ask for its
    file six times (10 ms a frame on the thread that renders it)."""
    try:
        return fileseq.FileSequence(str(pattern), pad_style=fileseq.PAD_STYLE_HASH1)
    except fileseq.ParseException as error:
        raise InputError(f"bad frame pattern {pattern!r}: {error}") from None


def frame_path(pattern: str, frame: int) -> Path:
    """The file of ``frame`` in ``pattern`` (the pattern itself for a still)."""
    if not is_sequence(pattern):
        return Path(pattern)
    return Path(_sequence(str(pattern)).frame(frame))


def frames_on_disk(pattern: str) -> set[int]:
    """The frames of ``pattern`` whose files exist, from one listing of its folder (not a ``stat`` per frame: a
    range of a million frames is checked at once). A missing or unreadable folder holds none."""
    sequence = _sequence(str(pattern))
    name = re.compile(rf"{re.escape(sequence.basename())}(-?\d+){re.escape(sequence.extension())}")
    folder = Path(str(pattern)).parent
    try:
        names = os.listdir(folder)
    except OSError:
        return set()
    found = ((entry, int(match[1])) for entry in names if (match := name.fullmatch(entry)))
    return {frame for entry, frame in found if frame_path(pattern, frame).name == entry}  # the padding as written


def parse_frames(text: str) -> list[int]:
    """Frame numbers of a range expression, in order."""
    if not _RANGE.fullmatch(str(text).strip()):
        hint = " (every second frame is 1001-1010x2)" if ":" in str(text) else ""
        raise InputError(
            f"bad frame range {text!r}: expected frames like 1001, 1001-1096, 1001-1096x2 or 1,5,10-12{hint}"
        )
    try:
        frame_set = fileseq.FrameSet(str(text).strip())
        if len(frame_set) > MAX_FRAMES:
            raise InputError(f"bad frame range {text!r}: {len(frame_set)} frames, more than {MAX_FRAMES}")
        frames = [int(f) for f in frame_set]
    except (fileseq.ParseException, ValueError, ArithmeticError, OverflowError) as error:
        message = (str(error).splitlines() or [type(error).__name__])[0]
        raise InputError(f"bad frame range {text!r}: {message}") from None
    if not frames:
        raise InputError(f"bad frame range {text!r}: no frames")
    return frames
