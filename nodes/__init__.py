"""rays_vfx's built-in batch nodes. Each wraps one pipeline step and implements rays_vfx.pipeline.node's
protocol; they are registered through the ``rays_vfx.nodes`` entry-point group like any third-party node, and
rays_vfx itself never imports this package."""
