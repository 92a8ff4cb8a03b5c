"""Cycles' six-blade aperture on a point light (run under a Python with ``bpy==5.0.1``): the reference for the
blade-rotation convention (``--blade-rotation-deg`` equals Blender/Cycles' ``aperture_rotation``).

A small emissive sphere 0.6 m in front of an 85 mm f/1.4 camera focused at 3 m (36 mm film, 200×200 px, a blur
about 38 px across), rendered with Cycles' thin lens at each blade count and rotation given:

    python blender_blades.py OUTDIR --blades 5,6 --rotations 0,10,20 [--samples 2048]

writes ``blades<n>_rot<deg>.exr`` (scene-linear RGBA). tests/truth/test_blades.py compares them with rays_vfx's
kernels; regenerate only on purpose.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import bpy
from blender_scenes import cycles_scene  # the same folder: run as a script

SIZE_PX = 200
FOCAL_MM, F_NUMBER, FOCUS_M, POINT_M = 85.0, 1.4, 3.0, 0.6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("outdir", type=Path)
    parser.add_argument("--rotations", default="0,10,20")
    parser.add_argument("--samples", type=int, default=2048)
    parser.add_argument("--blades", default="6", help="blade counts, comma-separated")
    args = parser.parse_args()
    args.outdir.mkdir(parents=True, exist_ok=True)
    cases = [(int(b), float(r)) for b in args.blades.split(",") for r in args.rotations.split(",")]
    for blades, rotation in cases:
        scene = cycles_scene(SIZE_PX, SIZE_PX)
        scene.cycles.samples = args.samples
        data = bpy.data.cameras.new("cam")
        data.lens, data.sensor_fit, data.sensor_width = FOCAL_MM, "HORIZONTAL", 36.0
        data.dof.use_dof = True
        data.dof.focus_distance = FOCUS_M
        data.dof.aperture_fstop = F_NUMBER
        data.dof.aperture_blades = blades
        data.dof.aperture_rotation = math.radians(rotation)
        camera = bpy.data.objects.new("cam", data)
        camera.location = (0.0, 0.0, 0.0)
        camera.rotation_euler = (math.pi / 2, 0.0, 0.0)  # looking along +Y, up +Z
        scene.collection.objects.link(camera)
        scene.camera = camera
        bpy.ops.mesh.primitive_uv_sphere_add(radius=0.001, location=(0.0, POINT_M, 0.0), segments=16, ring_count=8)
        light = bpy.data.materials.new("light")
        light.use_nodes = True
        nodes = light.node_tree.nodes
        nodes.clear()
        emission = nodes.new("ShaderNodeEmission")
        emission.inputs["Strength"].default_value = 1000.0
        out = nodes.new("ShaderNodeOutputMaterial")
        light.node_tree.links.new(emission.outputs["Emission"], out.inputs["Surface"])
        bpy.context.active_object.data.materials.append(light)
        scene.render.filepath = str(args.outdir / f"blades{blades}_rot{rotation:g}.exr")
        bpy.ops.render.render(write_still=True)


if __name__ == "__main__":
    main()
