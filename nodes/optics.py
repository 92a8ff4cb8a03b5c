"""Camera and Eye: the optics of a frame, from their parameters or a USD stage at the frame's time code."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any

from rays_vfx import params
from rays_vfx.errors import InputError
from rays_vfx.optics.lens import ThinLens
from rays_vfx.pipeline.frame import FrameOptics
from rays_vfx.pipeline.node import Node, Plug
from rays_vfx.pipeline.shot import eye_view, parse_overrides, real_lens, usd_optics

#: Plugs of a USD-driven optics node.
USD_PLUGS = {
    "usd": Plug(str, "", "USD stage holding the camera; empty uses the parameters below"),
    "camera": Plug(str, "", "camera prim path"),
    "time_code_offset": Plug(float, 0.0, "USD time code = frame + offset"),
    "usd_allowed_roots": Plug(str, "", "strict mode: folders USD layers may come from (os.pathsep-separated)"),
    "overrides": Plug(str, "", "JSON object of parameter → value replacing the stage's on every frame"),
}


class _Optics(Node):
    """Shared behaviour: a USD stage makes the optics time-sampled; the hash is the optics' own value."""

    def depends_on_frame(self) -> bool:  # only a USD stage is time-sampled
        return bool(self.params["usd"])

    def hash(self, frame: int, input_hashes) -> str:  # the optics by value: a stage edit that changes them counts
        if not self.params["usd"]:
            return super().hash(frame, input_hashes)  # the parameters are the optics
        optics = self.compute({}, frame)
        identity = f"{optics.optics!r}|{sorted(optics.header.items())}"
        return f"{super().hash(frame, input_hashes)}:{hashlib.sha1(identity.encode()).hexdigest()}"

    def _from_usd(self, frame: int, eye: str = "") -> FrameOptics:
        p = self.params
        where = f"{type(self).__name__}.overrides"
        return usd_optics(
            p["usd"],
            camera=p["camera"],
            eye=eye,
            time_code=frame + p["time_code_offset"],
            overrides=parse_overrides(p["overrides"], where),
            allowed_roots=p["usd_allowed_roots"] or None,
        )

    def reads(self, frame: int) -> list[Path]:
        return [Path(self.params["usd"])] if self.params["usd"] else []


class Camera(_Optics):
    """A thin lens: from a USD camera at the frame's time code when ``usd`` is set (no optics for fStop = 0),
    else from the lens parameters."""

    plugs = USD_PLUGS | {p.name: Plug.declared(p.name) for p in params.LENS + params.REAL_LENS}

    def reads(self, frame: int) -> list[Path]:
        extra = [Path(self.params[k]) for k in ("lens_wavefront", "aperture_image", "lens_design") if self.params[k]]
        return super().reads(frame) + extra

    def compute(self, inputs: dict[str, Any], frame: int) -> FrameOptics:
        if self.params["usd"]:
            return self._from_usd(frame)
        lens = ThinLens(**{p.name: self.params[p.name] for p in params.LENS})
        return FrameOptics(real_lens(lens, **{p.name: self.params[p.name] for p in params.REAL_LENS}))


class Eye(_Optics):
    """A viewer's eye: a preset or wavefront file seeing the frame's field of view, or the RaysEyeAPI prim
    ``eye_prim`` of a USD stage seeing through its camera."""

    plugs = USD_PLUGS | {
        "eye_prim": Plug(str, "", "prim with RaysEyeAPI in 'usd'"),
        "eye": Plug(
            str,
            "aberration_free",
            "preset name or wavefront file (empty: none, for a chain whose views each have their own)",
        ),
        "pupil_mm": Plug.declared("pupil_mm"),
        "focus_distance_m": Plug.declared("focus_distance_m"),
        "fov_deg": Plug.declared("fov_deg"),
        "method": Plug.declared("method"),
        "wavelengths_nm": Plug.declared("wavelengths_nm"),
        "plane_step_d": Plug.declared("plane_step_d"),
        "no_lca": Plug.declared("no_lca"),
        "no_sce": Plug.declared("no_sce"),
        "rx": Plug.declared("rx"),
        "vertex_mm": Plug.declared("vertex_mm"),
        "view": Plug(
            str,
            "",
            "the view of a stereo frame this eye sees (empty: every view not given an eye of its "
            "own); chain one Eye node per view through 'also'",
        ),
    }
    #: Another Eye node's optics: the eyes of the other views (a pair's two eyes are two nodes, one per view).
    optional_inputs = ("also",)

    def compute(self, inputs: dict[str, Any], frame: int) -> FrameOptics:
        own = self._own(frame)
        also: FrameOptics | None = inputs.get("also")
        view = self.params["view"]
        if also is None:
            return FrameOptics(own.optics, own.header, {view: own.optics} if view else {})
        if not view:
            return FrameOptics(own.optics, own.header, dict(also.views))
        return FrameOptics(also.optics, also.header, also.views | {view: own.optics})

    def _own(self, frame: int) -> FrameOptics:
        p = self.params
        if not (p["eye_prim"] if p["usd"] else p["eye"]):  # the base of a chain whose views each have an eye
            return FrameOptics(None)
        if p["usd"]:
            return self._from_usd(frame, p["eye_prim"])
        if p["fov_deg"] is None:
            raise InputError("Eye.fov_deg: give the frame's horizontal field of view (degrees); it has no default")
        focus = math.inf if p["focus_distance_m"] <= 0 else p["focus_distance_m"]
        return FrameOptics(
            eye_view(
                p["eye"],
                fov_deg=p["fov_deg"],
                focus_distance_m=focus,
                pupil_mm=p["pupil_mm"],
                method=p["method"],
                wavelengths_nm=p["wavelengths_nm"],
                plane_step_d=p["plane_step_d"],
                no_lca=p["no_lca"],
                no_sce=p["no_sce"],
                rx=p["rx"],
                vertex_mm=p["vertex_mm"],
            )
        )
