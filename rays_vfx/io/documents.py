"""JSON documents read from files or plugs (eye and Shack-Hartmann files, graphs, node manifests, parameter
overrides), parsed with a bound on their nesting.

Python's JSON parser recurses once per level, so a document nested 200,000 levels deep ends in a RecursionError
(an internal error), and a shallower one could still exhaust the code that walks it. No document this project
reads needs more than a handful of levels: deeper ones are refused as bad input (exit 2), naming the file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rays_vfx.errors import InputError, MissingFileError

#: Deepest nesting of arrays and objects accepted in any JSON document (a graph needs 4, an eye file 3).
MAX_JSON_NESTING = 32


def parse_json(text: str | bytes, where: str, what: str = "JSON document") -> Any:
    """``text`` parsed as JSON; bad syntax or nesting deeper than :data:`MAX_JSON_NESTING` is an InputError
    naming ``where`` (the file or plug) and ``what`` it should have been."""
    try:
        document = json.loads(text)
    except RecursionError:
        raise InputError(f"{where}: not a {what}: nested more than {MAX_JSON_NESTING} levels deep") from None
    except (ValueError, UnicodeDecodeError) as error:
        raise InputError(f"{where}: not a {what}: {error}") from None
    if nesting_depth(document) > MAX_JSON_NESTING:
        raise InputError(f"{where}: not a {what}: nested more than {MAX_JSON_NESTING} levels deep")
    return document


def read_json(path: Path | str, what: str = "JSON document") -> Any:
    """A JSON file parsed by :func:`parse_json`; a missing file is a MissingFileError (exit 3), an unreadable one
    an InputError."""
    path = Path(path)
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        raise MissingFileError(f"{path}: no such {what}") from None
    except OSError as error:
        raise InputError(f"{path}: cannot be read: {error.strerror or error}") from None
    return parse_json(text, str(path), what)


def nesting_depth(document: Any) -> int:
    """How deeply arrays and objects nest in a parsed document (a scalar: 0), without recursion."""
    deepest, pending = 0, [(document, 1)]
    while pending:
        value, depth = pending.pop()
        children = value.values() if isinstance(value, dict) else value if isinstance(value, list) else None
        if children is None:
            continue
        deepest = max(deepest, depth)
        if depth > MAX_JSON_NESTING:
            return depth
        pending.extend((child, depth + 1) for child in children)
    return deepest
