"""rays_vfx: physically based defocus of scene-linear images with depth.

Implements the layered depth-point-spread-function (DPSF) method of Barsky et al., "RAYS: Render As You See",
for camera lenses (thin lens) and measured human-eye wavefronts.

Importing it changes nothing outside the package: limits, thread policy and signal handling are applied by the
command line and the executors when they start (:func:`rays_vfx.io.limits.apply_process_limits`).
"""

#: Bumped whenever pixels change; resume also hashes the package's own source (rays_vfx.pipeline.sequence).
__version__ = "0.2.0"
