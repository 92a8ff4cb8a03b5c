"""One exception family. Every error names the file, frame, part, channel or attribute at fault.

Exit codes (what a render farm should do): 0 done; 2 bad input (do not retry); 3 missing file (retry once it
exists); 4 output failed (disk, permissions: retry elsewhere); 70 internal error (a bug: report it); 75 a service
(Dask scheduler) did not answer in time (retry later); 130 interrupted (Ctrl-C or SIGTERM).
"""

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


class ServiceError(RaysError):
    """A service rays_vfx depends on did not answer in time (a Dask scheduler or worker): try again later."""

    exit_code = 75


class NumericalError(RaysError):
    """A render produced non-finite values from finite input: a bug, reported instead of written."""

    exit_code = 70
