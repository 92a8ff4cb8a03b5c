"""Make the README's figures (committed PNGs in docs/): the example scene seen by several eyes, and one DPSF bank's
contact sheet.   .venv/bin/python docs/make_figures.py

The scene is the example shot (rays_vfx.io.synthetic.card_scene, 960×540, 39.6° field of view: a 50 mm lens on 36 mm
film). Each eye looks through a 5 mm pupil, accommodated to the figure at 3 m (the −3 D myope cannot relax beyond
its far point and is shown relaxed, focused at infinity); ray-optics DPSFs at 450/550/610 nm, ¼ D planes.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import rays_vfx  # noqa: E402
from rays_vfx.dpsf import eye_bank  # noqa: E402
from rays_vfx.dpsf.bank import uniform_planes  # noqa: E402
from rays_vfx.dpsf.pictures import contact_sheet, ray_versus_wave  # noqa: E402
from rays_vfx.io.quality import srgb_encode  # noqa: E402
from rays_vfx.io.synthetic import card_scene  # noqa: E402
from rays_vfx.io.wavefront_files import load_wavefront  # noqa: E402
from rays_vfx.optics.eye import Eye, pixel_pitch_rad  # noqa: E402
from rays_vfx.renderer.composite import defocus  # noqa: E402

HERE = Path(__file__).parent
WIDTH, HEIGHT = 960, 540
FOV_DEG = 2 * math.degrees(math.atan(18 / 50))
PATIENTS = (("aberration_free", 3.0), ("astigmatic", 3.0), ("keratoconus", 3.0), ("myope_3d", math.inf))


def main() -> None:
    rgba, depth = card_scene(WIDTH, HEIGHT)
    with np.errstate(divide="ignore"):
        diopters = 1 / depth
    pitch = pixel_pitch_rad(FOV_DEG, WIDTH)
    fig, axes = plt.subplots(2, 2, figsize=(12, 7.2))
    for ax, (name, focus_m) in zip(axes.ravel(), PATIENTS, strict=True):
        wavefront, _ = load_wavefront(name)
        eye = Eye(wavefront, 5.0, focus_m, wavefront.wavelength_nm or 555.0)
        planes = uniform_planes(
            float(diopters.min()),
            float(diopters.max()),
            0.25,
            anchor_diopters=eye.accommodation_diopters,
            max_planes=64,
        )
        bank = eye_bank(eye, planes, pitch, [450.0, 550.0, 610.0], method="ray")
        seen = defocus(rgba, depth, bank)
        ax.imshow(srgb_encode(seen[..., :3]))
        pv = wavefront.rescaled(5.0).power_vector()
        ax.set_title(f"{name}: 5 mm pupil, focused at {focus_m:g} m (M {pv.M:+.2f} D, J0 {pv.J0:+.2f} D)", fontsize=9)
        ax.axis("off")
        if name == "keratoconus":
            contact_sheet(bank, HERE / "keratoconus_contact.png", title="keratoconus, 5 mm pupil")
    fig.tight_layout()
    fig.savefig(HERE / "patients.png", dpi=80)
    normal, _ = load_wavefront("normal_mean")
    ray_versus_wave(
        Eye(normal, 6.0, math.inf, chromatic_aberration=False),
        HERE / "ray_vs_wave.png",
        pupils_mm=(2.0, 3.0, 4.5, 6.0),
        defocus_diopters=(0, 0.25, 0.5, 1, 1.5, 2, 3),
        pixel_pitch_rad=pixel_pitch_rad(46.0, 1280),
    )
    monovision_figure()
    print(
        "wrote", *(HERE / n for n in ("patients.png", "keratoconus_contact.png", "ray_vs_wave.png", "monovision.png"))
    )


def monovision_figure() -> None:
    """The monovision example shot (example_shots/make_example.py) through rays_vfx.render: each eye's view."""
    import sys
    import tempfile

    sys.path.insert(0, str(HERE.parent / "example_shots"))
    import make_example

    from rays_vfx.io.flat import read_views

    with tempfile.TemporaryDirectory() as folder:
        stage = make_example.monovision(Path(folder))
        rays_vfx.render(stage, Path(folder) / "seen.exr")
        views = read_views(Path(folder) / "seen.exr")
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    titles = {
        "left": "left eye (OS): near prescription, plano add +1.50: the book at 0.67 m sharp",
        "right": "right eye (OD): distance prescription, plano: the room sharp",
    }
    for ax, view in zip(axes, ("left", "right"), strict=True):  # the book and the person, pixel for pixel
        ax.imshow(srgb_encode(views[view].rgba[150:510, 60:600, :3]))
        ax.set_title(titles[view], fontsize=9)
        ax.axis("off")
    fig.suptitle(
        "Monovision: a presbyope (no accommodation, 3.5 mm pupils) with one eye for distance and one for near",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(HERE / "monovision.png", dpi=80)


if __name__ == "__main__":
    main()
