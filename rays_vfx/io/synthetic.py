"""Procedural pinhole scenes with exact depth, for the example shot, the tests and the benchmark.

A scene is fronto-parallel cards (textured discs and boxes) in front of a ground plane and a far wall, seen by
a pinhole camera; each pixel takes the nearest surface, so colour and planar depth agree exactly (no
anti-aliased depth). Small HDR highlights (values up to ~50) make bokeh visible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rays_vfx import params


@dataclass(frozen=True)
class Card:
    """A flat shape at planar ``depth_m``; centre and size are fractions of the frame width/height."""

    depth_m: float
    centre: tuple[float, float]
    size: tuple[float, float]
    color: tuple[float, float, float]
    round: bool = True


DEFAULT_CARDS = (
    Card(1.2, (0.22, 0.62), (0.16, 0.42), (0.9, 0.35, 0.15), round=False),  # near "toy"
    Card(3.0, (0.55, 0.52), (0.14, 0.55), (0.25, 0.55, 0.85)),  # "figure" at the focus
    Card(6.0, (0.80, 0.45), (0.12, 0.30), (0.30, 0.75, 0.35), round=False),
)


def _texture(rng: np.random.Generator, height: int, width: int, scale: int) -> np.ndarray:
    coarse = rng.random((max(height // scale, 2) + 2, max(width // scale, 2) + 2)).astype(np.float32)
    rows = np.linspace(0, coarse.shape[0] - 2, height)
    cols = np.linspace(0, coarse.shape[1] - 2, width)
    r0, c0 = rows.astype(int), cols.astype(int)
    fr, fc = (rows - r0)[:, None], (cols - c0)[None, :]
    return (
        coarse[r0][:, c0] * (1 - fr) * (1 - fc)
        + coarse[r0 + 1][:, c0] * fr * (1 - fc)
        + coarse[r0][:, c0 + 1] * (1 - fr) * fc
        + coarse[r0 + 1][:, c0 + 1] * fr * fc
    )


def card_scene(
    width: int,
    height: int,
    *,
    cards: tuple[Card, ...] = DEFAULT_CARDS,
    wall_depth_m: float = 12.0,
    camera_height_m: float = 1.0,
    focal_length_mm: float = params.default("focal_length_mm"),
    sensor_width_mm: float = params.default("sensor_width_mm"),
    highlights: int = 24,
    seed: int = 7,
    eye_offset_m: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Premultiplied RGBA (H, W, 4) and planar depth in metres (H, W), float32, of an opaque scene, seen from a
    camera moved ``eye_offset_m`` to the right (one eye of a stereo pair: a surface at depth z shifts
    offset·f/z pixels to the left; highlights are on the wall then, where they are not hidden)."""
    rng = np.random.default_rng(seed)
    focal_px = focal_length_mm * width / sensor_width_mm

    def shift_px(depth_m: np.ndarray | float) -> np.ndarray | float:  # how far a surface at that depth moves left
        return eye_offset_m * focal_px / depth_m

    rows = np.arange(height, dtype=np.float32)[:, None] + 0.5 - height / 2.0
    cols = np.arange(width, dtype=np.float32)[None, :] + 0.5 - width / 2.0
    rgb = np.empty((height, width, 3), dtype=np.float32)
    wall = np.roll(0.25 + 0.5 * _texture(rng, height, width, 24), -round(shift_px(wall_depth_m)), axis=1)
    rgb[:] = wall[..., None] * np.array([0.55, 0.5, 0.45], dtype=np.float32)
    depth = np.full((height, width), wall_depth_m, dtype=np.float32)

    # Ground plane y = −camera_height: planar depth z = h·f_px / row offset below the horizon.
    with np.errstate(divide="ignore"):
        ground = np.where(rows > 0, camera_height_m * focal_px / rows, np.inf) * np.ones_like(cols)
    on_ground = ground < depth
    seen_cols = cols + shift_px(np.minimum(ground, 1e6)) if eye_offset_m else cols
    checker = ((np.floor(seen_cols / 40) + np.floor(np.minimum(ground, 1e6) * 2)) % 2).astype(np.float32)
    ground_rgb = (0.15 + 0.25 * checker)[..., None] * np.array([0.6, 0.55, 0.4], dtype=np.float32)
    rgb[on_ground] = ground_rgb[on_ground]
    depth[on_ground] = ground[on_ground]

    u = (cols + width / 2.0) / width
    v = (rows + height / 2.0) / height
    for card in sorted(cards, key=lambda c: -c.depth_m):
        du = (u + shift_px(card.depth_m) / width - card.centre[0]) / (card.size[0] / 2)
        dv = (v - card.centre[1]) / (card.size[1] / 2)
        inside = (du**2 + dv**2 <= 1) if card.round else (np.abs(du) <= 1) & (np.abs(dv) <= 1)
        inside = inside & (card.depth_m < depth)
        shade = np.roll(0.6 + 0.4 * _texture(rng, height, width, 8), -round(shift_px(card.depth_m)), axis=1)
        rgb[inside] = (shade[..., None] * np.array(card.color, dtype=np.float32))[inside]
        depth[inside] = card.depth_m

    for _ in range(highlights):
        y, x = rng.integers(0, height), rng.integers(0, width)
        value = rng.uniform(10.0, 50.0) * np.array([1.0, 0.9, 0.7], dtype=np.float32)
        if eye_offset_m:  # on the wall, where the wall is seen
            x = (x - round(shift_px(wall_depth_m))) % width
            if depth[y, x] != wall_depth_m:
                continue
        rgb[y, x] = value

    rgba = np.concatenate([rgb, np.ones((height, width, 1), dtype=np.float32)], axis=-1)
    return rgba, depth
