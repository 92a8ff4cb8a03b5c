"""Pictures for people: a DPSF bank's contact sheet, an eye's wavefront map and MTF, and the ray-versus-wave
comparison the RAYS paper leaves as future work (§2). Written as PNG with matplotlib, each plot a Figure of its
own: no pyplot state and no backend switched in the host process."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from rays_vfx import params
from rays_vfx.dpsf import eye_bank
from rays_vfx.dpsf.bank import DpsfBank
from rays_vfx.dpsf.ray import ray_kernels
from rays_vfx.dpsf.wave import wave_kernels
from rays_vfx.io.paths import atomic_output
from rays_vfx.io.quality import srgb_encode
from rays_vfx.optics.eye import Eye
from rays_vfx.optics.wavefront import Wavefront

_ARCMIN_PER_RAD = 180 * 60 / math.pi


def _save(fig: Figure, path: Path | str, *, dpi: int) -> None:
    """Write a figure as PNG through the one output path (atomically; a failed write is exit 4)."""
    with atomic_output(Path(path)) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")


def contact_sheet(bank: DpsfBank, path: Path, title: str = "") -> None:
    """One tile per plane, each kernel scaled to its own peak (sRGB-ish gamma 1/2.2 so faint halos show)."""
    count = len(bank.kernels)
    cols = min(count, 6)
    rows = math.ceil(count / cols)
    size = max(k.shape[-1] for k in bank.kernels)
    fig = Figure(figsize=(2.0 * cols, 2.2 * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, plane, kernel in zip(axes.ravel(), bank.diopters, bank.kernels, strict=False):
        image = np.moveaxis(kernel, 0, -1) if kernel.ndim == 3 else kernel[..., None].repeat(3, -1)
        pad = (size - image.shape[0]) // 2
        image = np.pad(image / image.max(), ((pad, pad), (pad, pad), (0, 0)))
        ax.imshow(np.clip(image, 0, 1) ** (1 / 2.2), interpolation="nearest")
        ax.set_title(f"{plane - bank.focus_diopters:+.2f} D", fontsize=9)
    pitch = f", {bank.pixel_pitch_rad * _ARCMIN_PER_RAD:.2f} arcmin/px" if bank.pixel_pitch_rad else ""
    fig.suptitle(f"{title} DPSF bank ({bank.method}{pitch}); defocus from the focus".strip(), fontsize=10)
    fig.tight_layout()
    _save(fig, path, dpi=110)


def wavefront_and_mtf(eye: Eye, path: Path, title: str = "", wavelength_nm: float = 555.0) -> None:
    """The simulated wavefront (µm, over the simulation pupil) and the radial MTF at the accommodation plane."""
    wavefront = eye.simulated_wavefront
    r = eye.pupil_diameter_mm / 2
    c = np.linspace(-r, r, 201)
    x, y = np.meshgrid(c, c)
    w = np.where(x**2 + y**2 <= r * r, wavefront.opd_um(x, y), np.nan)
    edges = np.linspace(0, 60, 61)  # cycles per degree
    profile = _radial_mtf(eye, wavelength_nm, edges)
    ideal = replace(eye, wavefront=Wavefront({}, eye.pupil_diameter_mm), chromatic_aberration=False)
    ideal_profile = _radial_mtf(ideal, wavelength_nm, edges)

    fig = Figure(figsize=(10, 4))
    (left, right) = fig.subplots(1, 2)
    image = left.imshow(w, extent=(-r, r, -r, r), origin="lower", cmap="RdBu_r")
    fig.colorbar(image, ax=left, label="wavefront error (µm)")
    pv = wavefront.power_vector()
    left.set_title(
        f"{title[:60]}\n{eye.pupil_diameter_mm:g} mm pupil, RMS {wavefront.rms_um():.3f} µm, "
        f"M {pv.M:+.2f} D, J0 {pv.J0:+.2f}, J45 {pv.J45:+.2f}",
        fontsize=9,
    )
    left.set_xlabel("x (mm)")
    left.set_ylabel("y (mm)")
    centres = 0.5 * (edges[1:] + edges[:-1])
    right.plot(centres, profile, label="this eye")
    right.plot(centres, ideal_profile, "--", label="aberration-free, same pupil")
    right.set_xlabel("spatial frequency (cycles/degree)")
    right.set_ylabel("MTF (radial average)")
    right.set_title(f"MTF at {wavelength_nm:g} nm, focused plane", fontsize=9)
    right.set_ylim(0, 1.02)
    right.legend()
    fig.tight_layout()
    _save(fig, path, dpi=110)


def _radial_mtf(eye: Eye, wavelength_nm: float, edges: np.ndarray) -> list[float]:
    """Radial average of |FFT(PSF)| at the accommodation plane, in bins of ``edges`` (cycles/degree)."""
    pitch = 0.25 / _ARCMIN_PER_RAD  # quarter-arcminute pixels: the MTF reaches 120 cycles/degree
    psf = eye_bank(eye, np.array([eye.accommodation_diopters]), pitch, [wavelength_nm], method="wave").kernels[0]
    n = 512
    padded = np.zeros((n, n))
    padded[: psf.shape[0], : psf.shape[1]] = psf
    mtf = np.abs(np.fft.fft2(padded))
    freq = np.fft.fftfreq(n, d=pitch) * math.pi / 180
    which = np.digitize(np.hypot(*np.meshgrid(freq, freq)).ravel(), edges)
    return [float((mtf / mtf[0, 0]).ravel()[which == i].mean()) for i in range(1, len(edges))]


def similarity(a: np.ndarray, b: np.ndarray) -> float:
    """1 − ½·L1 between two unit-energy kernels (1 = identical, 0 = disjoint), centred and zero-padded."""
    size = max(a.shape[-1], b.shape[-1])
    pa, pb = ((size - k.shape[-1]) // 2 for k in (a, b))
    a = np.pad(a, [(0, 0)] * (a.ndim - 2) + [(pa, pa), (pa, pa)])
    b = np.pad(b, [(0, 0)] * (b.ndim - 2) + [(pb, pb), (pb, pb)])
    return 1.0 - 0.5 * float(np.abs(a - b).sum() / (a.size // (size * size)))


def ray_versus_wave(
    eye: Eye,
    path: Path,
    *,
    pupils_mm: Sequence[float],
    defocus_diopters: Sequence[float],
    pixel_pitch_rad: float,
    wavelength_nm: float = 555.0,
    rays: int = 200_000,
) -> dict[float, list[float]]:
    """Plot (and return) the ray/wave similarity against defocus for each pupil (monochromatic)."""
    results: dict[float, list[float]] = {}
    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    for pupil in pupils_mm:
        seen = replace(eye, pupil_diameter_mm=pupil, chromatic_aberration=False)
        planes = [seen.accommodation_diopters + d for d in defocus_diopters]
        ray = ray_kernels(seen, planes, pixel_pitch_rad, [wavelength_nm], rays=rays)
        wave = wave_kernels(seen, planes, pixel_pitch_rad, [wavelength_nm])
        results[pupil] = [similarity(a, b) for a, b in zip(ray, wave, strict=True)]
        ax.plot(defocus_diopters, results[pupil], marker="o", label=f"{pupil:g} mm pupil")
    ax.set_xlabel("defocus (D)")
    ax.set_ylabel("similarity 1 − ½·L1(ray, wave)")
    ax.set_ylim(0, 1.02)
    ax.set_title(
        f"Ray vs wave DPSF, {wavelength_nm:g} nm, {pixel_pitch_rad * _ARCMIN_PER_RAD:.2f} arcmin/px", fontsize=9
    )
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    _save(fig, path, dpi=110)
    return results


def frames_contact_sheet(
    images: Sequence[tuple[str, np.ndarray]], path: Path, columns: int = params.default("columns")
) -> None:
    """Thumbnails of (label, scene-linear RGBA) frames, sRGB-encoded for viewing (a preview, not colour
    management: OCIO display transforms are the output stage's job)."""
    rows = math.ceil(len(images) / columns)
    height, width = images[0][1].shape[:2]
    fig = Figure(figsize=(2.0 * columns, 2.0 * rows * height / width + 0.3 * rows))
    axes = fig.subplots(rows, columns, squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (label, image) in zip(axes.ravel(), images, strict=False):
        ax.imshow(srgb_encode(image[..., :3]))
        ax.set_title(label, fontsize=7)
    fig.tight_layout(pad=0.3)
    _save(fig, path, dpi=100)
