"""Truth scenes rendered by Cycles (data/, made by make_truth.py) and the checks against them."""

from rays_vfx.optics.lens import ThinLens


def scene_lens(meta: dict) -> ThinLens:
    """The thin lens a truth scene was rendered through (its JSON metadata: mm, m, blades, degrees)."""
    return ThinLens(
        meta["focal_length_mm"],
        meta["f_number"],
        meta["focus_distance_m"],
        meta["sensor_width_mm"],
        meta.get("blades", 0),
        meta.get("blade_rotation_deg", 0.0),
    )
