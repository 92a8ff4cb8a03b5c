"""ColorTransform, DPSFBank, Defocus and Write: the render steps of a graph."""

from __future__ import annotations

import dataclasses
import time
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from rays_vfx import params
from rays_vfx.dpsf.aperture_rays import optics_rays
from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.errors import InputError
from rays_vfx.io import hashing
from rays_vfx.io.color import ColorOptions, config_identity, pipeline_for
from rays_vfx.io.exr import write_rgba_z, write_rgba_z_views
from rays_vfx.io.flat import write_like
from rays_vfx.io.lens_attributes import lens_attributes
from rays_vfx.io.sequence import frame_path
from rays_vfx.io.views import has_view_placeholder, parse_views, with_view
from rays_vfx.optics.lens import ThinLens
from rays_vfx.optics.real_lens import RealLens
from rays_vfx.pipeline.frame import (
    FrameOptics,
    FrameReport,
    PlaneOptions,
    Plate,
    Rendered,
    ViewBanks,
    deep_bank,
    defocus_aovs,
    finite_pass_through,
    frame_bank,
    frame_holdout,
    nearest_depth,
    optics_header,
    refuse_non_finite,
    shared_banks,
    shared_spectra,
    view_banks,
)
from rays_vfx.pipeline.node import Node, Plug
from rays_vfx.pipeline.writer import deliver
from rays_vfx.renderer.composite import RenderSettings, defocus, frame_edge_split
from rays_vfx.renderer.deep import defocus_deep
from rays_vfx.renderer.field import FieldBank, defocus_across_field
from rays_vfx.renderer.lateral import scale_channels

COLOR_PLUGS = {
    "config": Plug(str, "", "OCIO config (empty: $OCIO, else ocio://studio-config-latest)"),
    "input_colorspace": Plug(
        str,
        "",
        "colourspace of the input (empty: the file's tag, its chromaticities, else "
        "linear Rec.709, the OpenEXR default)",
    ),
}


def _color_options(plugs: dict[str, Any], display: str = "", view: str = "") -> ColorOptions:
    return ColorOptions(plugs["config"] or None, plugs["input_colorspace"] or None, display or None, view or None)


class ColorTransform(Node):
    """The plate's colour into scene-linear light (OpenColorIO), where the blur's physics holds: a display-encoded
    input is converted to the config's scene_linear role; a scene-linear one is kept in its own space."""

    inputs = ("plate",)
    frame_dependent = False
    plugs = dict(COLOR_PLUGS)

    def hash(self, frame: int, input_hashes) -> str:  # the config's content, not only its name
        return f"{super().hash(frame, input_hashes)}:{config_identity(self.params['config'] or None)}"

    def compute(self, inputs: dict[str, Any], frame: int) -> Plate:
        plate: Plate = inputs["plate"]
        color = pipeline_for(_color_options(self.params), plate.header, "x.exr")
        if plate.deep is not None:
            views = []
            for view in plate.views:
                deep = dataclasses.replace(view.deep, rgba=color.linearise(view.deep.rgba[None])[0])
                views.append(dataclasses.replace(view, deep=deep, linear_space=color.linear_space, other_views=()))
            return dataclasses.replace(views[0], other_views=tuple(views[1:]))
        views = [
            dataclasses.replace(
                view,
                frame=dataclasses.replace(view.frame, rgba=color.linearise(view.frame.rgba)),
                linear_space=color.linear_space,
                other_views=(),
            )
            for view in plate.views
        ]
        return dataclasses.replace(views[0], other_views=tuple(views[1:]))


class DPSFBank(Node):
    """The DPSF bank of a frame's optics over the frame's depths (built once while optics and planes stay the
    same: banks are cached by value)."""

    inputs = ("optics", "plate")
    frame_dependent = False
    plugs = {"coc_step_px": Plug.declared("coc_step_px"), "max_planes": Plug.declared("max_planes")}

    def compute(self, inputs: dict[str, Any], frame: int) -> DpsfBank | FieldBank | ViewBanks | None:
        optics: FrameOptics = inputs["optics"]
        plate: Plate = inputs["plate"]
        if optics.optics is None and not optics.views:
            return None
        planes = PlaneOptions(self.params["coc_step_px"], self.params["max_planes"])
        optics.check_views([view.view for view in plate.views], plate.path)
        banks = []
        for view in plate.views:
            where = f"{view.path} (view {view.view})" if view.view else str(view.path)
            own = optics.for_view(view.view)
            if own is None:
                raise InputError(
                    f"{where}: no eye for this view (give --eye {view.view}=EYE, or --eye EYE for every view)"
                )
            if view.deep is not None:  # (a FieldBank is refused by Defocus)
                banks.append(deep_bank(own, view.deep, planes, shared_banks()))
                continue
            banks.append(
                frame_bank(
                    own,
                    view.depth_m(own),
                    view.frame.rgba[..., 3],
                    planes,
                    shared_banks(),
                    width=view.frame.film.width_px,
                    where=where,
                )
            )
        return banks[0] if len(banks) == 1 else ViewBanks(tuple(banks))


class Defocus(Node):
    """Defocus the plate through the bank (no bank passes the plate through: no depth of field). AOVs are
    defocused with exactly the beauty's planes, weights, fill and coverage; ID and cryptomatte channels stay.
    An optional ``holdout`` plate (deep, or flat RGBA + Z) holds out what lies behind it, pixel-sharp
    (:mod:`rays_vfx.renderer.holdout`)."""

    inputs = ("plate", "bank", "optics")
    optional_inputs = ("holdout",)
    frame_dependent = False
    plugs = {
        "fill_occluded": Plug(bool, True, "extend layers under nearer ones (occlusion compensation)"),
        "aovs": Plug.declared("aovs"),
        **{p.name: Plug.declared(p.name) for p in params.VISIBILITY},
    }

    def compute(self, inputs: dict[str, Any], frame: int) -> Rendered:
        plate: Plate = inputs["plate"]
        if plate.other_views:
            if inputs.get("holdout") is not None:
                raise InputError(f"{plate.path}: a holdout (--holdout) needs a plate of one view; give --views")
            banks = view_banks(inputs["bank"], len(plate.views))
            optics: FrameOptics = inputs["optics"]
            rendered = []
            for view, bank in zip(plate.views, banks, strict=True):
                own = FrameOptics(optics.for_view(view.view))
                rendered.append(self._one(inputs | {"plate": view, "bank": bank, "optics": own}))
            return dataclasses.replace(rendered[0], other_views=tuple(rendered[1:]))
        return self._one(inputs)

    def _one(self, inputs: dict[str, Any]) -> Rendered:
        plate: Plate = inputs["plate"]
        bank: DpsfBank | None = inputs["bank"]
        optics: FrameOptics = inputs["optics"]
        settings = RenderSettings(
            fill_occluded=self.params["fill_occluded"],
            visibility=self.params["visibility"],
            trace_rays=self.params["trace_rays"],
        )
        traced = settings.visibility == "traced" and bank is not None
        start = time.perf_counter()
        held_by: Plate | None = inputs.get("holdout")
        # a deep plate's data window grows into the display window as far as its blur reaches
        grid = plate.deep.grown(_blur_reach_px(bank)) if plate.deep is not None and bank is not None else None
        holdout = None if held_by is None or bank is None else frame_holdout(held_by, plate, optics.optics, grid)
        if traced and (plate.deep is None or holdout is not None):
            what = "a flat plate (it records no hidden surface)" if plate.deep is None else "a holdout (--holdout)"
            raise InputError(f"{plate.path}: --visibility traced traces deep samples; it cannot take {what}")
        if holdout is not None and isinstance(bank, FieldBank):
            raise InputError(
                f"{held_by.path}: a holdout (--holdout) needs kernels that do not vary across the "
                "frame (no --cat-eye or traced lens field)"
            )
        if plate.deep is not None:
            if bank is None:
                raise InputError(
                    f"{plate.path}: a deep plate needs optics to be flattened, not a pinhole ({params.PINHOLE_NOTE})"
                )
            if isinstance(bank, FieldBank):
                raise InputError(f"{plate.path}: kernels that vary across the frame (cat-eye) need flat input")
            rays = optics_rays(optics.optics, bank, settings.trace_rays, grid.film_window.width_px) if traced else None
            rgba = defocus_deep(grid, bank, settings, shared_spectra(), holdout, rays)
            result = Rendered(rgba, z=nearest_depth(grid), film=grid.film_window)
            if traced:
                result.header = {p.header: str(self.params[p.name]) for p in params.VISIBILITY}
        elif bank is None:
            return Rendered(plate.frame.rgba)
        else:
            depth = plate.depth_m(optics.optics)

            share = plate.highlight_share  # the beauty's: its AOVs are blurred alike
            # the beauty's edge split too (not across the field: its windows are parts of the frame)
            split = None if isinstance(bank, FieldBank) else frame_edge_split(plate.frame.rgba, depth, bank)
            how = dataclasses.replace(settings, highlights=share is not None, split_edges=split is not None)

            def constant(pixels: np.ndarray, depth_m: np.ndarray, kernels: DpsfBank, part: np.ndarray | None):
                return defocus(
                    pixels, depth_m, kernels, how, shared_spectra(), share=part, holdout=holdout, split=split
                )

            def blur(image: np.ndarray) -> np.ndarray:
                if isinstance(bank, FieldBank):
                    return defocus_across_field(image, depth, bank, constant, share)
                return constant(image, depth, bank, share)

            rgba = blur(plate.frame.rgba)
            if isinstance(optics.optics, RealLens) and optics.optics.lateral_ca:
                film = plate.frame.film  # the optical centre: the display window's, wherever the data window is
                centre = (film.width_px / 2 - film.data_x_px, film.height_px / 2 - film.data_y_px)
                rgba = scale_channels(rgba, optics.optics.channel_scales(), centre)
            aovs = defocus_aovs(plate.frame, blur, plate.frame.rgba[..., 3]) if self.params["aovs"] == "defocus" else {}
            result = Rendered(rgba, aovs)
        if held_by is not None:
            key = params.param("holdout").header
            result.header = result.header | {key: str(held_by.path), f"{key}Hash": held_by.input_hash}
        largest = float(max(k.shape[-1] for k in bank.kernels))  # (a FieldBank's are its centre's)
        result.report = FrameReport(
            len(bank.diopters), bank.step_diopters, largest, {"defocus": time.perf_counter() - start}
        )
        return result


def _result(view: Plate, done: Rendered) -> tuple:
    """A flat view's result to write: its frame, RGBA, and the channels it replaces (a NaN the input had in a
    passed-through channel made finite)."""
    return view.frame, done.rgba, done.aovs | finite_pass_through(view.frame, done.aovs)  # type: ignore[arg-type]


def _blur_reach_px(bank: DpsfBank | FieldBank) -> int:
    """How far the widest kernel spreads a pixel, in pixels."""
    return max(k.shape[-1] for k in bank.kernels) // 2 + 1


@dataclasses.dataclass(frozen=True)
class Written:
    """What a Write did: the file, whether it rendered or passed the frame through, and the render's report."""

    path: Path
    status: str
    report: FrameReport | None

    def __str__(self) -> str:
        return str(self.path)


class Write(Node):
    """Write the image into the plate's channel layout (atomically, on the executor's background writer), colour
    managed: EXR scene-linear and tagged, PNG/JPEG/TIFF/DPX through an OCIO display and view. The header records
    the optics, the colour, the input's hash and ``rays:jobHash``: this node's hash, over everything upstream."""

    inputs = ("image", "plate", "optics", "bank")
    unhashed = frozenset({"path"})  # a frame moved elsewhere keeps its hash; the frame number is hashed
    plugs = {
        "path": Plug(str, "", "output file or frame pattern (.exr scene-linear; .png/.jpg/.tif/.dpx display)"),
        **COLOR_PLUGS,
        "display": Plug(str, "", "OCIO display for display-referred outputs (empty: the config's default)"),
        "view": Plug(str, "", "OCIO view (empty: the display's default)"),
        "views": Plug(
            str,
            "",
            "with %V (the view's name) or %v (its first letter) in the path: the views, "
            "comma-separated, each written to a file of its own",
        ),
    }

    def writes(self, frame: int) -> list[Path]:
        path = self.params["path"]
        if not path:
            raise InputError("Write: 'path' is empty: give the output file or frame pattern")
        if not has_view_placeholder(path):
            return [frame_path(path, frame)]
        views = parse_views(self.params["views"])
        if not views:
            raise InputError(f"{path}: %V or %v names a file per view, but the input has no views")
        return [frame_path(with_view(path, view), frame) for view in views]

    def hash(self, frame: int, input_hashes) -> str:  # the code and the config's content decide pixels too
        extra = f"{hashing.code_identity()}:{config_identity(self.params['config'] or None)}"
        return f"{super().hash(frame, input_hashes)}:{extra}"

    def compute(self, inputs: dict[str, Any], frame: int) -> Written:
        targets = self.writes(frame)
        target = targets[0]
        image: Rendered = inputs["image"]
        plate: Plate = inputs["plate"]
        optics: FrameOptics = inputs["optics"]
        color = pipeline_for(
            _color_options(self.params, self.params["display"], self.params["view"]), plate.header, target
        )
        for view in image.views:
            refuse_non_finite(target, {"colour": view.rgba} | {ref.name: values for ref, values in view.aovs.items()})
        first_bank = view_banks(inputs["bank"], 1)[0]  # a multi-view plate's first view stands for all
        seen = next(iter(optics.views.values())) if optics.optics is None and optics.views else optics.optics
        header = optics_header(seen, first_bank) | optics.header | image.header
        for view, own in optics.views.items():  # each view's own eye
            said = optics_header(own, first_bank).items()
            header[f"rays:view:{view}"] = "; ".join(
                f"{k.removeprefix('rays:')} {v}" for k, v in said if k != "rays:software"
            )
        header |= {"rays:color": color.describe(), "rays:inputHash": plate.input_hash}
        lens = seen.lens if isinstance(seen, RealLens) else seen if isinstance(seen, ThinLens) else None
        if lens is not None and plate.frame is not None:  # the lens it was rendered with, as OpenEXR says it
            film = plate.frame.film
            header |= lens_attributes(lens, film.height_px / film.width_px)
        header |= {"rays:jobHash": inputs["__hash__"]} if "__hash__" in inputs else {}
        status = "rendered" if image.report else "passed through"
        if plate.deep is not None:
            header["rays:deepSamples"] = sum(len(view.deep.z) for view in plate.views)  # type: ignore[union-attr]
        pairs = list(zip(plate.views, image.views, strict=True))
        if not has_view_placeholder(self.params["path"]):  # one file: every view in the input's layout
            if plate.deep is not None:
                flat = {view.view: (done.rgba, done.z, done.film) for view, done in pairs}
                write_exr = partial(write_rgba_z_views, target, flat)
            else:
                write_exr = partial(write_like, [_result(view, done) for view, done in pairs], target)
            deliver(partial(color.write, target, image.rgba, header, write_exr))
            return Written(target, status, image.report)
        by_view = {view.view: (view, done) for view, done in pairs}
        for name, path in zip(parse_views(self.params["views"]), targets, strict=True):  # a file per view
            if name not in by_view:
                raise InputError(f"{plate.path}: has no view {name!r} for {path} (its views: {', '.join(by_view)})")
            view, done = by_view[name]
            if view.deep is not None:
                write_exr = partial(write_rgba_z, path, done.rgba, done.z, film=done.film)
            else:
                write_exr = partial(write_like, [_result(view, done)], path, own_parts=True)
            deliver(partial(color.write, path, done.rgba, header | {"rays:view": name}, write_exr))
        return Written(target, status, image.report)
