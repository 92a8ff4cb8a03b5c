"""Which files a USD stage may read (:func:`check_layer_paths`), and opening it (:func:`open_stage`).

Every sublayer, reference and payload is resolved as USD resolves it (variable expressions evaluated, anchored to
its layer, through the Ar resolver) before it is opened, and every check is made on the file's real path, after
symbolic links. By default a layer may come from the stage's own folder tree, from below the folder an explicit
relative path names with its leading ``./`` or ``../`` (how shots reach ``../../assets``: ``@../../assets/cam.usda@``
may read ``../../assets`` and below, but a link in there that points elsewhere is refused), or from
$RAYS_USD_ALLOWED_ROOTS (which may list a link's target where a studio means it); URLs and other schemes are
refused. In strict mode (``allowed_roots``, the ``--usd-allowed-roots`` flag) every layer must lie in those
folders, however its path was written."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from pxr import Ar, Sdf, Usd, UsdGeom

from rays_vfx.errors import InputError, MissingFileError
from rays_vfx.io.usd.schemas import register_schemas  # noqa: F401 (registered before a stage opens)

#: The folder rule each opened stage was checked with (by root layer), for the asset attributes read later.
_RULES: dict[str, FolderRule] = {}


def meters_per_unit(stage: Usd.Stage) -> float:
    """The stage's metersPerUnit, checked (positive and finite)."""
    value = float(UsdGeom.GetStageMetersPerUnit(stage))
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{stage.GetRootLayer().identifier}: metersPerUnit = {value:g}: must be a positive number")
    return value


def _roots(text: str | None) -> list[Path]:
    return [Path(p).resolve() for p in (text or "").split(os.pathsep) if p]


def _is_url(asset: str) -> bool:
    """Whether an asset path names a URL or a resolver scheme (a Windows drive letter is not one)."""
    return ":" in asset.split("/")[0] and not (len(asset) > 1 and asset[1] == ":")


@dataclass(frozen=True)
class FolderRule:
    """Where a stage may read files from: ``strict`` roots only (``--usd-allowed-roots``), else its own folder
    ``tree``, explicit relative paths and the ``extra`` roots of $RAYS_USD_ALLOWED_ROOTS."""

    tree: Path
    strict: tuple[Path, ...]
    extra: tuple[Path, ...]

    @classmethod
    def for_stage(cls, root_layer: Path, allowed_roots: str | None) -> FolderRule:
        return cls(
            root_layer.resolve().parent,
            tuple(_roots(allowed_roots)),
            tuple(_roots(os.environ.get("RAYS_USD_ALLOWED_ROOTS"))),
        )

    def check(self, written: str, lexical: Path, what: str) -> Path:
        """The real file an asset path ``written`` (as authored) that resolved to ``lexical`` (absolute, links
        not followed) names; an InputError naming ``what`` and where the path really points unless the rule
        allows that real file."""
        target = lexical.resolve()
        if self.strict:
            allowed = any(target.is_relative_to(r) for r in self.strict)
        else:
            named = _explicit_folder(written, lexical)
            allowed = any(target.is_relative_to(r) for r in (self.tree, *self.extra, *([named] if named else [])))
        if not allowed:
            folders = ", ".join(str(r) for r in (self.strict or (self.tree, *self.extra)))
            hint = "--usd-allowed-roots" if self.strict else "RAYS_USD_ALLOWED_ROOTS"
            really = f"really {target}, through a symbolic link" if target != lexical else str(target)
            raise InputError(f"{what} ({really}), outside the allowed folders ({folders}; extend with {hint})")
        return target


def _explicit_folder(written: str, lexical: Path) -> Path | None:
    """The real folder an explicit relative path (``./x``, ``../../assets/x``) names with its leading dots, which
    it may read below; None for any other path (or one with ``..`` after a folder name)."""
    parts = [part for part in written.split("/") if part]
    dots = next((k for k, part in enumerate(parts) if part not in (".", "..")), len(parts))
    rest = parts[dots:]
    if not written.startswith(("./", "../")) or not rest or ".." in rest:
        return None
    return lexical.parents[len(rest) - 1].resolve()


def _resolve_asset(layer: Sdf.Layer, asset: str, variables: dict, where: str) -> tuple[str, Path]:
    """(the path as written, or "" for an expression's result: never taken as an explicit path; the file it
    resolves to, absolute, links not followed) of a composition arc's asset path."""
    written = asset
    if Sdf.VariableExpression.IsExpression(asset):
        result = Sdf.VariableExpression(asset).Evaluate(variables)
        if result.errors or not isinstance(result.value, str):
            raise InputError(
                f"{where}: layer {layer.identifier} has an asset path expression {asset!r} that does "
                f"not evaluate to a path ({'; '.join(result.errors) or result.value!r})"
            )
        asset, written = result.value, ""
    if _is_url(asset):
        raise InputError(f"{where}: layer {layer.identifier} refers to {asset!r}: URLs and schemes are not read")
    anchored = layer.ComputeAbsolutePath(asset)
    resolved = str(Ar.GetResolver().Resolve(anchored)) or anchored
    return written, Path(os.path.normpath(os.path.abspath(resolved)))


def check_layer_paths(path: Path, allowed_roots: str | None = None) -> set[Path]:
    """Refuse, before composing, a stage whose sublayers, references or payloads leave the allowed folders (see
    the module docstring); returns every layer file the stage may read."""
    root = path.resolve()
    rule = FolderRule.for_stage(root, allowed_roots)
    root_layer = Sdf.Layer.FindOrOpen(str(root))
    if root_layer is None:
        raise InputError(f"{path}: cannot be opened as USD")
    variables = dict(root_layer.expressionVariables)
    pending, seen = [root], set()
    while pending:
        layer_path = pending.pop()
        if layer_path in seen:
            continue
        seen.add(layer_path)
        layer = Sdf.Layer.FindOrOpen(str(layer_path))
        if layer is None:
            raise InputError(f"{path}: cannot open layer {layer_path}")
        for asset in layer.GetCompositionAssetDependencies():
            written, lexical = _resolve_asset(layer, asset, variables, str(path))
            target = rule.check(written, lexical, f"{path}: layer {layer_path.name} refers to {asset!r}")
            if target.is_file():
                pending.append(target)
    _RULES[str(root)] = rule
    return seen


def open_stage(path: Path | str, allowed_roots: str | None = None) -> Usd.Stage:
    """Open a USD layer, with a clear error for a missing or unreadable file or one reaching outside the
    allowed folders (``allowed_roots``: strict mode, see :func:`check_layer_paths`)."""
    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"{path}: no such USD file")
    try:
        checked = check_layer_paths(path, allowed_roots)
        stage = Usd.Stage.Open(str(path))
    except InputError:
        raise
    except Exception as error:  # pxr raises Tf.ErrorException with a multi-line message
        raise InputError(f"{path}: cannot be opened as USD: {str(error).strip().splitlines()[-1]}") from None
    if stage is None:
        raise InputError(f"{path}: cannot be opened as USD")
    for layer in stage.GetUsedLayers():  # whatever USD composed must be what was checked
        real = layer.realPath
        if real and not layer.anonymous and Path(real).resolve() not in checked:
            raise InputError(f"{path}: the stage reads {real}, which the folder check did not see")
    meters_per_unit(stage)
    return stage
