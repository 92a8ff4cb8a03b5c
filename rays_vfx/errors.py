"""One exception family. Every error names the file, frame, part, channel or attribute at fault."""

from __future__ import annotations


class RaysError(Exception):
    """Base of every error rays_vfx raises on purpose. ``exit_code`` is what the CLI exits with."""

    exit_code = 1


class InputError(RaysError):
    """The input is malformed: a bad channel layout, depth values, or parameter."""

    exit_code = 2


class MissingFileError(RaysError):
    """An input file does not exist or cannot be opened."""

    exit_code = 3


class OutputError(RaysError):
    """An output could not be written."""

    exit_code = 4
