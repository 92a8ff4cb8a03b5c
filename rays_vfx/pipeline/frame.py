"""One frame's steps, as the nodes run them: depth in metres, planes and their bank, AOVs, the header and the
last check before a write. Every kind of optics goes through :mod:`rays_vfx.dpsf.sources`."""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from rays_vfx import __version__, params
from rays_vfx.dpsf.bank import DpsfBank, uniform_planes
from rays_vfx.dpsf.cache import BankCache, DiskBanks
from rays_vfx.dpsf.sources import source_for
from rays_vfx.errors import InputError, NumericalError
from rays_vfx.io.deep import DeepFrame, pad_pixels
from rays_vfx.io.exr import FilmWindow
from rays_vfx.io.flat import FlatFrame, aov_channels
from rays_vfx.io.layout import ChannelRef
from rays_vfx.io.limits import cache_share_bytes
from rays_vfx.io.values import COLOR_LIMIT, depth_from_inverse, depth_to_metres
from rays_vfx.optics.lens import planar_depth_from_ray_distance
from rays_vfx.renderer.convolve import SpectrumCache
from rays_vfx.renderer.field import FieldBank, field_positions
from rays_vfx.renderer.highlights import highlight_share
from rays_vfx.renderer.holdout import Holdout, holdout_from_samples
from rays_vfx.renderer.planes import inverse_depth, visible_range_diopters

DepthKind = Literal["planar", "distance", "inverse"]
#: What happens to channels other than colour, alpha and depth: "defocus" (ID and cryptomatte channels are still
#: passed through) or "passthrough" (all untouched).
AovMode = Literal["defocus", "passthrough"]
Header = dict[str, str | float | int]
LOG = logging.getLogger("rays_vfx")


@dataclass(frozen=True)
class DepthOptions:
    """How to read the depth pass: planar Z, ray distance or inverse planar Z (1/Z), and the file's unit in
    metres (of Z: an inverse pass holds 1/Z in 1/units)."""

    kind: DepthKind = "planar"
    unit_m: float = 1.0


@dataclass(frozen=True)
class ChannelOptions:
    """Explicit channel choices; None means auto-detect (see :mod:`rays_vfx.io.layout`)."""

    rgba_layer: str | None = None
    depth_channel: str | None = None
    rgba_part: str | None = None
    depth_part: str | None = None


@dataclass(frozen=True)
class PlaneOptions:
    """Depth-plane spacing: blur-diameter step between neighbouring planes, and a cap on their number.

    The 1.5 px default: against the Cycles truth suite (tests/truth) it scores as 1 px does (occluder 42.9/40.0 dB
    against 43.1/39.9 overall/edges, near_focus 46.3/43.4 against 46.2/43.4) with a third fewer planes; 2 px
    loses 0.5-2 dB. Between planes a pixel's blur is interpolated linearly (see rays_vfx.renderer.planes)."""

    coc_step_px: float = params.default("coc_step_px")
    max_planes: int = params.default("max_planes")


@dataclass
class FrameReport:
    """What a render did: planes used, the bank, and seconds spent per stage."""

    planes: int
    step_diopters: float
    largest_kernel_px: float
    seconds: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class FrameOptics:
    """A frame's optics (a thin lens, an eye's view, any registered source; None: no depth of field) and what
    the output header should say about where they came from (a USD stage, camera and time code). ``views``
    gives views of a stereo frame optics of their own (each eye its own eye and prescription); the others
    see through ``optics``."""

    optics: Any
    header: Header = field(default_factory=dict)
    views: dict[str, Any] = field(default_factory=dict)

    def for_view(self, view: str | None) -> Any:
        return self.views.get(view or "", self.optics)

    def check_views(self, names: Sequence[str], where: Any) -> None:
        """Refuse optics given for a view the plate does not have (``names``: its views)."""
        unknown = sorted(set(self.views) - set(names))
        if unknown:
            known = f"its views: {', '.join(names)}" if any(names) else "it has no views (not a stereo EXR)"
            raise InputError(
                f"{where}: optics given for view(s) {', '.join(unknown)} (--eye/--rx VIEW=...), but {known}"
            )


@dataclass(eq=False)
class Plate:
    """A read frame, flat (``frame``) or deep (``deep``), with how to read its depth, the SHA-1 of its file's
    bytes and its colour part's header. Once through a ColorTransform its colour is scene-linear in
    ``linear_space``."""

    path: Path
    depth: DepthOptions
    input_hash: str
    header: Any
    frame: FlatFrame | None = None
    deep: DeepFrame | None = None
    linear_space: str | None = None
    #: Planar depth in metres by the camera geometry it was converted with (one entry for planar Z): the bank and
    #: the defocus of a frame, and every frame of a still, share it.
    depths_m: dict[Any, np.ndarray] = field(default_factory=dict, repr=False)
    #: The other views of a multi-view file, each a plate of its own (this plate is the first view).
    other_views: tuple[Plate, ...] = ()

    @property
    def views(self) -> tuple[Plate, ...]:
        """Every view of the plate, this one first (a plate that is not multi-view: itself)."""
        return (self, *self.other_views)

    @property
    def view(self) -> str:
        """The view of a multi-view file this plate is ('': none)."""
        return (self.frame.view if self.frame is not None else self.deep.view) or ""  # type: ignore[union-attr]

    @functools.cached_property
    def highlight_share(self) -> np.ndarray | None:
        """The flat frame's highlight share (:func:`rays_vfx.renderer.highlights.highlight_share`), found once: every
        frame of a still, and its AOVs, share it."""
        return highlight_share(self.frame.rgba)  # type: ignore[union-attr]

    def depth_m(self, optics: Any) -> np.ndarray:
        """The flat frame's planar depth in metres (inf = far), validated; see :func:`frame_depth_m`."""
        camera = source_for(optics).pinhole_camera_mm(optics) if self.depth.kind == "distance" else None
        if camera not in self.depths_m:
            self.depths_m[camera] = frame_depth_m(self.frame, optics, self.depth)
        return self.depths_m[camera]


@dataclass(eq=False)
class Rendered:
    """A defocused frame: premultiplied RGBA (H, W, 4), the defocused AOVs, the flat output's Z for a deep input
    (None: the input's own), what the render did (None: passed through, no depth of field) and header notes."""

    rgba: np.ndarray
    aovs: dict[ChannelRef, np.ndarray] = field(default_factory=dict)
    z: np.ndarray | None = None
    report: FrameReport | None = None
    #: Where a deep input's flat output lies in its display window (None: the input's own layout).
    film: FilmWindow | None = None
    #: What the output header should say about how it was rendered beyond the optics (a holdout's file).
    header: Header = field(default_factory=dict)
    #: The other views of a multi-view plate, rendered alike, in the plate's order.
    other_views: tuple[Rendered, ...] = ()

    @property
    def views(self) -> tuple[Rendered, ...]:
        return (self, *self.other_views)


@dataclass(frozen=True)
class ViewBanks:
    """The banks of a multi-view plate, one per view in the plate's order: the same optics, each over its own
    view's depths. The first view's stands for all of them in headers (:func:`view_banks`)."""

    banks: tuple[DpsfBank | FieldBank, ...]


def view_banks(bank: DpsfBank | FieldBank | ViewBanks | None, count: int) -> tuple[Any, ...]:
    """One bank (or None: no depth of field) per view."""
    return bank.banks if isinstance(bank, ViewBanks) else (bank,) * count


_SHARED: dict[str, Any] = {}


def shared_banks() -> BankCache:
    """The process's DPSF-bank cache (its share of $RAYS_CACHE_MB, and the disk's, $RAYS_BANK_CACHE_MB),
    shared by every graph run."""
    if "banks" not in _SHARED:
        _SHARED["banks"] = BankCache(cache_share_bytes("banks"), DiskBanks.from_environment())
    return _SHARED["banks"]


def shared_spectra() -> SpectrumCache:
    """The process's kernel-spectrum cache (its share of $RAYS_CACHE_MB), shared by every graph run."""
    if "spectra" not in _SHARED:
        _SHARED["spectra"] = SpectrumCache(cache_share_bytes("spectra"))
    return _SHARED["spectra"]


def frame_depth_m(frame: FlatFrame, optics: Any, depth: DepthOptions) -> np.ndarray:
    """The frame's planar depth in metres (inf = far), validated."""
    raw = depth_from_inverse(frame.depth_raw) if depth.kind == "inverse" else frame.depth_raw
    metres = depth_to_metres(raw, frame.rgba[..., 3], unit_m=depth.unit_m, path=frame.path)
    if depth.kind == "distance":
        focal_mm, film_mm = source_for(optics).pinhole_camera_mm(optics)
        film = frame.film
        metres = planar_depth_from_ray_distance(
            metres,
            focal_mm,
            film_mm,
            film_width_px=film.width_px,
            film_height_px=film.height_px,
            data_origin_px=(film.data_x_px, film.data_y_px),
        )
    return metres


def frame_bank(
    optics: Any,
    depth_m: np.ndarray,
    alpha: np.ndarray,
    planes: PlaneOptions,
    banks: BankCache | None = None,
    *,
    width: int | None = None,
    where: str = "frame",
) -> DpsfBank | FieldBank:
    """Planes uniform in diopters over the frame's visible depths, anchored on the focus (a lens's focus, an
    eye's accommodation), and their kernels; the source decides the spacing (a lens by blur steps, an eye by its
    ``plane_step_diopters``). ``width`` is the film's (default: ``depth_m``'s)."""
    width = width or depth_m.shape[1]
    source = source_for(optics)
    far, near = visible_range_diopters(inverse_depth(depth_m), alpha, where)
    step = source.plane_step_diopters(optics, width, planes.coc_step_px)
    diopters = uniform_planes(
        far, near, step, anchor_diopters=source.focus_diopters(optics), max_planes=planes.max_planes
    )
    banks = banks if banks is not None else BankCache()
    grid = source.field_grid(optics)
    identity = source.identity(optics)
    if grid == 1:
        return banks.bank(identity, width, diopters, lambda: source.build_bank(optics, diopters, width, (0.0, 0.0)))
    nodes = field_positions(grid)
    height = depth_m.shape[0] * width / depth_m.shape[1]  # the film's, at the data window's aspect
    half_diagonal = math.hypot(width, height)

    def at(x: float, y: float) -> DpsfBank:  # grid coordinates (−1 … 1 per axis) → units of the half-diagonal
        position = (x * width / half_diagonal, y * height / half_diagonal)
        return banks.bank(
            (identity, position), width, diopters, lambda: source.build_bank(optics, diopters, width, position)
        )

    return FieldBank(grid, tuple(tuple(at(float(x), float(y)) for x in nodes) for y in nodes))


def deep_bank(optics: Any, deep: DeepFrame, planes: PlaneOptions, banks: BankCache | None = None) -> DpsfBank:
    """The DPSF bank over a deep frame's sample depths (a frame without any is an error naming it)."""
    if deep.z.size == 0:
        raise InputError(f"{deep.path}: deep image has no samples (nearer than the far limit) to defocus")
    sample_depths = deep.z[None, :]
    return frame_bank(
        optics,
        sample_depths,
        np.ones_like(sample_depths),
        planes,
        banks,
        width=deep.film_window.width_px,
        where=str(deep.path),
    )


def nearest_depth(deep: DeepFrame) -> np.ndarray:
    """Per pixel, the depth of the nearest sample (H, W; inf where there is none): the flat output's Z."""
    nearest = np.full(deep.height * deep.width, np.inf, dtype=np.float32)
    np.minimum.at(nearest, deep.pixel, deep.z)
    return nearest.reshape(deep.height, deep.width)


def optics_header(optics: Any, bank: DpsfBank | None) -> Header:
    """EXR header attributes recording the software and the optics of a render (no optics: none)."""
    common: Header = {"rays:software": f"rays_vfx {__version__}"}
    if optics is None or bank is None:
        return common | {"rays:method": f"none ({params.PINHOLE_NOTE})"}
    return (
        common
        | {
            "rays:method": bank.method,
            "rays:planes": len(bank.diopters),
            "rays:planeStepDiopters": float(bank.step_diopters),
        }
        | source_for(optics).header(optics)
    )


def defocus_aovs(
    frame: FlatFrame, blur: Callable[[np.ndarray], np.ndarray], alpha: np.ndarray
) -> dict[ChannelRef, np.ndarray]:
    """Defocus the frame's AOVs with exactly the beauty's planes, weights, fill and coverage (``alpha``; ``blur``
    is the beauty's render of an RGBA stack): three channels at a time ride in the colour slots. Non-finite AOV
    values are blurred as 0 (one warning per channel says where); values beyond ±COLOR_LIMIT are refused."""
    refs = aov_channels(frame)
    out: dict[ChannelRef, np.ndarray] = {}
    notes: list[str] = []
    for start in range(0, len(refs), 3):
        group = refs[start : start + 3]
        stack = np.zeros((*alpha.shape, 4), np.float32)
        for k, ref in enumerate(group):
            values = finite_channel(frame, ref, 0.0, notes)
            huge = np.count_nonzero(np.abs(values) > COLOR_LIMIT)
            if huge:
                raise InputError(f"{frame.path}: AOV {ref.name} has {huge} value(s) beyond ±{COLOR_LIMIT:g}")
            stack[..., k] = values
        stack[..., 3] = alpha
        blurred = blur(stack)
        out |= {ref: blurred[..., k] for k, ref in enumerate(group)}
    _warn_replaced(frame, notes)
    return out


def _non_finite(values: np.ndarray, far: bool) -> np.ndarray:
    """Where ``values`` are NaN or infinite (+inf excepted where ``far``: a depth's "nothing there")."""
    bad = ~np.isfinite(values)
    return bad & (values != np.inf) if far else bad


def finite_channel(
    frame: FlatFrame, ref: ChannelRef, replacement: float, notes: list[str], *, far: bool = False
) -> np.ndarray:
    """A channel of the frame with its non-finite values (:func:`_non_finite`) replaced by ``replacement``; what
    was replaced (the channel, how many values, the first pixel in the part's coordinates) is added to ``notes``."""
    values = frame.parts[ref.part].pixels[..., ref.channel]  # type: ignore[index]
    bad = _non_finite(values, far)
    if not bad.any():
        return values
    y, x = np.unravel_index(int(np.argmax(bad)), values.shape)
    spec = frame.parts[ref.part].spec
    notes.append(f"{ref.name}: {np.count_nonzero(bad)} (first at x={spec.x + x} y={spec.y + y}) by {replacement:g}")
    return np.where(bad, np.float32(replacement), values)


def _warn_replaced(frame: FlatFrame, notes: list[str]) -> None:
    if notes:
        LOG.warning(f"{frame.path}: non-finite values replaced in {'; '.join(notes)}")


def finite_pass_through(frame: FlatFrame, rendered: dict[ChannelRef, np.ndarray]) -> dict[ChannelRef, np.ndarray]:
    """Channels the output passes through from the input (IDs, cryptomattes, every AOV under ``--aovs
    passthrough``, the depth) that hold non-finite values, made finite: NaN or −inf depth as +inf (nothing
    there, as the reader takes it), anything else as 0, with a warning each. ``rendered`` are the channels the
    render replaces."""
    taken = {*frame.layout.color, *([frame.layout.alpha] if frame.layout.alpha else []), *rendered}
    replaced, notes = {}, []
    for part in frame.parts:
        for index, name in enumerate(part.channel_names):
            ref = ChannelRef(part.index, index, name)
            far = ref == frame.layout.depth
            if ref not in taken and _non_finite(part.pixels[..., index], far).any():  # type: ignore[index]
                replaced[ref] = finite_channel(frame, ref, np.inf if far else 0.0, notes, far=far)
    _warn_replaced(frame, notes)
    return replaced


def refuse_non_finite(target: Any, images: dict[str, np.ndarray]) -> None:
    """The last check before a rendered frame is written: every value finite (inputs were checked, so a
    non-finite value here is a bug, reported instead of written)."""
    for name, values in images.items():
        bad = int(np.count_nonzero(~np.isfinite(values)))
        if bad:
            raise NumericalError(
                f"{target}: the render produced {bad} non-finite value(s) in {name} from finite input; nothing "
                "was written (a bug: please report it with the input)"
            )


def frame_holdout(holdout: Plate, plate: Plate, optics: Any, grid: DeepFrame | None = None) -> Holdout:
    """A read holdout (deep: its samples; flat: each covered pixel's alpha at its depth) over ``plate``'s frame,
    which it must match in size; ``grid`` is the deep plate grown to its blur's reach (:meth:`DeepFrame.grown`),
    where the holdout is placed."""
    if holdout.deep is not None:
        deep = holdout.deep
        size = (deep.height, deep.width)
        samples = (deep.pixel, deep.rgba[:, 3], deep.z, deep.zback)
    else:
        alpha = holdout.frame.rgba[..., 3]  # type: ignore[union-attr]
        depth = holdout.depth_m(optics)
        size = alpha.shape
        pixel = np.flatnonzero((alpha > 0) & np.isfinite(depth))
        samples = (pixel, alpha.reshape(-1)[pixel], depth.reshape(-1)[pixel], depth.reshape(-1)[pixel])
    plate_size = (plate.deep.height, plate.deep.width) if plate.deep is not None else plate.frame.rgba.shape[:2]  # type: ignore[union-attr]
    if tuple(size) != tuple(plate_size):
        raise InputError(
            f"{holdout.path}: the holdout (--holdout) is {size[1]}x{size[0]} px, the plate "
            f"{plate.path} {plate_size[1]}x{plate_size[0]}"
        )
    if grid is not None and (grid.height, grid.width) != tuple(plate_size):
        own, grown = plate.deep.film_window, grid.film_window  # type: ignore[union-attr]
        left, top = own.data_x_px - grown.data_x_px, own.data_y_px - grown.data_y_px
        samples = (pad_pixels(samples[0], plate_size[1], left, top, grid.width), *samples[1:])
        plate_size = (grid.height, grid.width)
    return holdout_from_samples(*samples, *plate_size)
