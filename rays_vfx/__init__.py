"""rays_vfx: physically based defocus of scene-linear images with depth.

Implements the layered depth-point-spread-function (DPSF) method of Barsky et al., "RAYS: Render As You See",
for camera lenses (thin lens) and, later, measured human-eye wavefronts.
"""

__version__ = "0.1.0"
