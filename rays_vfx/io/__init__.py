"""Every file rays_vfx reads or writes: EXR (flat, deep, multi-part, multi-view), USD stages, colour, eye and
lens data, frame sequences."""
