"""Ray-traced truth for rays_vfx, rendered with Blender Cycles (run under a Python that has ``bpy==5.0.1``).

For each scene this writes, into OUTDIR:

* ``<scene>.pinhole.exr`` - pinhole RGBA (no depth of field), scene-linear;
* ``<scene>.depth.exr``   - planar depth: a material override emitting the camera's View Z Depth, rendered
  with a 0.01 px pixel filter so edge pixels carry one surface's depth, not an average (bpy 5.0 as a module
  writes no Z pass into multilayer EXRs);
* ``<scene>.truth.exr``   - the same camera with Cycles thin-lens depth of field, at a high sample count;
* ``<scene>.blender_defocus.exr`` - Blender's own compositor Defocus node on the pinhole colour and depth
  (the peer to beat), with blur_max just above the scene's largest blur so it is not clamped;
* with ``--rack-focus``: ``rack.usda`` (Blender's USD export of an animated focus pull), the pinhole passes, and
  ``rack.truth.<frame>.exr`` at frames 1, 24 and 48.

Shading is pure emission, so every pass is noise-free up to the aperture sampling.

    python blender_scenes.py OUTDIR --width 320 --height 180 --samples 4096 [--scenes occluder,near_focus]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import bpy

SENSOR_WIDTH_MM = 36.0

#: Scene name -> lens and objects. Cards: (name, depth_m, centre_x_m, centre_z_m, width_m, height_m, texture);
#: floor: (height_m, near_m, far_m, texture); highlights: emissive spheres (x, y, z, radius_m, strength).
SCENES: dict[str, dict] = {
    "occluder": {
        "focal_length_mm": 50.0,
        "f_number": 1.4,
        "focus_distance_m": 3.0,
        "cards": [
            ("wall", 12.0, 0.0, 1.0, 30.0, 20.0, "noise"),
            ("figure", 3.0, 0.12, 1.0, 0.4, 0.6, "checker"),
            ("post", 1.1, -0.05, 1.0, 0.07, 2.0, "stripes"),
            ("box", 1.6, 0.36, 0.78, 0.25, 0.15, "noise2"),
        ],
        "floor": (0.45, 2.0, 12.0, "checker"),
        "highlights": [
            (-1.6, 11.5, 2.0, 0.06, 40.0),
            (2.1, 11.5, 0.9, 0.05, 60.0),
            (0.9, 11.5, 1.6, 0.05, 25.0),
            (0.02, 2.95, 1.15, 0.008, 30.0),
            (-2.5, 11.5, 1.3, 0.06, 35.0),
        ],
    },
    "near_focus": {
        "focal_length_mm": 35.0,
        "f_number": 2.0,
        "focus_distance_m": 1.2,
        "cards": [
            ("wall", 9.0, 0.0, 1.0, 30.0, 20.0, "noise"),
            ("figure", 3.5, -0.5, 1.0, 0.7, 1.0, "checker"),
            ("post", 1.2, 0.1, 1.0, 0.1, 2.0, "stripes"),
        ],
        "floor": (0.3, 1.5, 9.0, "checker"),
        "highlights": [
            (1.5, 8.5, 1.8, 0.06, 40.0),
            (-2.0, 8.5, 0.6, 0.06, 50.0),
            (-0.4, 3.4, 1.3, 0.02, 30.0),
        ],
    },
    # a thin lattice far out of focus (46 px blur) over a sharp checkered subject, string lights behind both,
    # one beside the subject's silhouette, through a five-blade aperture
    "lattice": {
        "focal_length_mm": 60.0,
        "f_number": 1.4,
        "focus_distance_m": 1.5,
        "blades": 5,
        "blade_rotation_deg": 12.0,
        "cards": [
            ("wall", 8.0, 0.0, 1.0, 30.0, 20.0, "noise"),
            ("subject", 1.5, 0.1, 0.97, 0.3, 0.36, "checker"),
        ],
        "lattice": {
            "depth_m": 0.5,
            "x_m": (-0.18, 0.08),
            "z_m": (0.88, 1.2),
            "bar_m": 0.003,
            "pitch_m": 0.026,
            "rails_z_m": (0.95, 1.04),
            "texture": "paint",
        },
        "floor": (0.75, 1.0, 8.0, "checker"),
        "highlights": [(x, 6.0, 1.6 + 0.1 * math.sin(3 * x), 0.015, 80.0) for x in (-1.5, -1.0, -0.5, 0.0, 0.5)]
        + [(-0.22, 6.0, 1.3, 0.012, 80.0)],
    },
    # an in-focus subject with HDR lights just behind its silhouette, a blurred foreground post over a finely
    # detailed card with a light beside the post's edge, a floor spanning every depth; a six-blade aperture
    "silhouette": {
        "focal_length_mm": 85.0,
        "f_number": 1.4,
        "focus_distance_m": 4.0,
        "blades": 6,
        "blade_rotation_deg": 0.0,
        "cards": [
            ("wall", 20.0, 0.0, 1.0, 40.0, 25.0, "noise"),
            ("detail", 3.0, -0.45, 1.0, 0.5, 0.8, "noise2"),
            ("subject", 4.0, 0.3, 1.0, 0.35, 0.7, "stripes"),
            ("post", 1.5, -0.16, 1.0, 0.03, 2.0, "checker"),
        ],
        "floor": (0.8, 1.7, 20.0, "noise2"),
        "highlights": [
            (1.44, 12.0, 1.2, 0.05, 150.0),
            (0.36, 12.0, 1.05, 0.05, 100.0),
            (-0.27, 2.95, 1.08, 0.008, 80.0),
            (-2.5, 19.5, 2.0, 0.1, 40.0),
        ],
    },
    # a fence far out of focus (55 px blur, 10 px bars) over a sharp checkered subject, string lights behind both
    # and one just behind the subject's silhouette, a floor receding to the wall; a six-blade aperture at 30°
    "fence": {
        "focal_length_mm": 85.0,
        "f_number": 1.8,
        "focus_distance_m": 2.5,
        "blades": 6,
        "blade_rotation_deg": 30.0,
        "cards": [
            ("wall", 12.0, 0.0, 1.0, 40.0, 25.0, "noise"),
            ("subject", 2.5, 0.08, 1.0, 0.3, 0.36, "checker"),
        ],
        "lattice": {
            "depth_m": 0.7,
            "x_m": (-0.13, 0.13),
            "z_m": (0.85, 1.15),
            "bar_m": 0.006,
            "pitch_m": 0.032,
            "rails_z_m": (1.05,),
            "texture": "paint",
        },
        "floor": (0.6, 1.0, 12.0, "noise2"),
        "highlights": [(x, 9.0, 1.45 + 0.08 * math.sin(2 * x), 0.02, 60.0) for x in (-1.2, -0.8, -0.4, 0.0, 0.4, 0.8)]
        + [(0.245, 3.0, 1.1, 0.01, 80.0)],
    },
    # a foreground card's edge at 30 px blur over a finely textured card at 9 px blur, itself in front of a
    # detailed wall at another depth; a sharp subject beside them, an HDR light behind the foreground's edge
    "textured_edge": {
        "focal_length_mm": 85.0,
        "f_number": 1.4,
        "focus_distance_m": 4.0,
        "cards": [
            ("wall", 15.0, 0.0, 1.0, 40.0, 25.0, "noise"),
            ("subject", 4.0, 0.55, 0.95, 0.3, 0.5, "checker"),
            ("texture", 2.0, -0.05, 1.02, 0.6, 0.34, "fine"),
            ("foreground", 0.9, -0.525, 1.0, 0.95, 2.0, "stripes"),
        ],
        "floor": (0.6, 3.5, 15.0, "noise2"),
        "highlights": [(-0.2, 12.0, 1.1, 0.04, 60.0), (1.6, 12.0, 1.35, 0.04, 40.0)],
    },
    # an opaque card near focus with HDR lights far behind it: one wholly hidden (it must not show through),
    # two partly hidden by its edges, one in the open
    "hidden_light": {
        "focal_length_mm": 85.0,
        "f_number": 1.4,
        "focus_distance_m": 2.0,
        "cards": [
            ("wall", 20.0, 0.0, 1.0, 40.0, 25.0, "noise"),
            ("card", 1.9, 0.025, 1.0, 0.25, 0.4, "noise2"),
        ],
        "floor": (0.6, 1.0, 20.0, "checker"),
        "highlights": [
            (0.16, 12.0, 1.0, 0.04, 80.0),
            (0.94, 12.0, 1.05, 0.04, 80.0),
            (0.3, 12.0, 2.26, 0.04, 60.0),
            (-1.27, 12.0, 0.9, 0.04, 60.0),
        ],
    },
}


def _emission_material(name: str, texture: str, strength: float = 1.0) -> bpy.types.Material:
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    emission = nodes.new("ShaderNodeEmission")
    emission.inputs["Strength"].default_value = strength
    links.new(emission.outputs["Emission"], out.inputs["Surface"])
    if texture in ("flat", "paint"):
        emission.inputs["Color"].default_value = (1.0, 0.92, 0.75, 1.0) if texture == "flat" else (0.15, 0.6, 0.25, 1)
        return mat
    coords = nodes.new("ShaderNodeTexCoord")
    if texture.startswith("noise") or texture == "fine":
        tex = nodes.new("ShaderNodeTexNoise")
        tex.inputs["Scale"].default_value = {"noise": 6.0, "noise2": 14.0, "fine": 45.0}[texture]
        tex.inputs["Detail"].default_value = 8.0 if texture == "fine" else 4.0
        links.new(coords.outputs["Generated"], tex.inputs["Vector"])
        ramp = nodes.new("ShaderNodeValToRGB")
        low, high = {
            "noise": ((0.05, 0.07, 0.12, 1), (0.8, 0.7, 0.55, 1)),
            "noise2": ((0.4, 0.1, 0.05, 1), (1.0, 0.7, 0.2, 1)),
            "fine": ((0.02, 0.1, 0.05, 1), (0.95, 0.95, 0.85, 1)),
        }[texture]
        ramp.color_ramp.elements[0].color, ramp.color_ramp.elements[1].color = low, high
        links.new(tex.outputs["Fac"], ramp.inputs["Fac"])
        links.new(ramp.outputs["Color"], emission.inputs["Color"])
    elif texture == "checker":
        tex = nodes.new("ShaderNodeTexChecker")
        tex.inputs["Scale"].default_value = 8.0
        tex.inputs["Color1"].default_value = (0.9, 0.85, 0.8, 1)
        tex.inputs["Color2"].default_value = (0.1, 0.25, 0.6, 1)
        links.new(coords.outputs["Generated"], tex.inputs["Vector"])
        links.new(tex.outputs["Color"], emission.inputs["Color"])
    else:  # stripes
        tex = nodes.new("ShaderNodeTexWave")
        tex.inputs["Scale"].default_value = 3.0
        links.new(coords.outputs["Generated"], tex.inputs["Vector"])
        ramp = nodes.new("ShaderNodeValToRGB")
        ramp.color_ramp.elements[0].color = (0.6, 0.08, 0.05, 1)
        ramp.color_ramp.elements[1].color = (0.95, 0.9, 0.3, 1)
        links.new(tex.outputs["Color"], ramp.inputs["Fac"])
        links.new(ramp.outputs["Color"], emission.inputs["Color"])
    return mat


def _depth_material() -> bpy.types.Material:
    mat = bpy.data.materials.new("view_z_depth")
    mat.use_nodes = True
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    nodes.clear()
    out = nodes.new("ShaderNodeOutputMaterial")
    emission = nodes.new("ShaderNodeEmission")
    camera = nodes.new("ShaderNodeCameraData")
    links.new(camera.outputs["View Z Depth"], emission.inputs["Color"])
    links.new(emission.outputs["Emission"], out.inputs["Surface"])
    return mat


def cycles_scene(width: int, height: int) -> bpy.types.Scene:
    """An empty scene rendered by Cycles on the CPU: no denoising, no adaptive sampling, no bounces (emission
    only), a black world, scene-linear 32-bit RGBA EXR out."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.use_denoising = False
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.max_bounces = 0
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    scene.render.image_settings.color_mode = "RGBA"
    scene.view_settings.view_transform = "Standard"
    scene.world = bpy.data.worlds.new("black")
    scene.world.color = (0, 0, 0)
    return scene


def build_scene(spec: dict, width: int, height: int) -> bpy.types.Scene:
    scene = cycles_scene(width, height)

    cam_data = bpy.data.cameras.new("cam")
    cam_data.lens = spec["focal_length_mm"]
    cam_data.sensor_fit = "HORIZONTAL"
    cam_data.sensor_width = SENSOR_WIDTH_MM
    cam_data.clip_start = 0.05
    cam_data.clip_end = 1000.0
    cam_data.dof.focus_distance = spec["focus_distance_m"]
    cam_data.dof.aperture_fstop = spec["f_number"]
    cam_data.dof.aperture_blades = spec.get("blades", 0)
    cam_data.dof.aperture_rotation = math.radians(spec.get("blade_rotation_deg", 0.0))
    cam = bpy.data.objects.new("cam", cam_data)
    cam.location = (0.0, 0.0, 1.0)
    cam.rotation_euler = (math.pi / 2, 0.0, 0.0)  # looking along +Y, up +Z
    scene.collection.objects.link(cam)
    scene.camera = cam

    for name, depth, x, z, w, h, texture in spec["cards"]:
        bpy.ops.mesh.primitive_plane_add(size=1.0, location=(x, depth, z), rotation=(math.pi / 2, 0, 0))
        card = bpy.context.active_object
        card.name = name
        card.scale = (w, h, 1.0)
        card.data.materials.append(_emission_material(name, texture))
    if "lattice" in spec:
        _lattice(**spec["lattice"])
    height_m, near_m, far_m, texture = spec["floor"]
    bpy.ops.mesh.primitive_plane_add(size=1.0, location=(0.0, 0.5 * (near_m + far_m), height_m))
    floor = bpy.context.active_object
    floor.scale = (30.0, far_m - near_m, 1.0)
    floor.data.materials.append(_emission_material("floor", texture))
    for k, (x, y, z, radius, strength) in enumerate(spec["highlights"]):
        bpy.ops.mesh.primitive_uv_sphere_add(radius=radius, location=(x, y, z), segments=24, ring_count=12)
        bpy.context.active_object.data.materials.append(_emission_material(f"light{k}", "flat", strength))
    return scene


def _lattice(depth_m, x_m, z_m, bar_m, pitch_m, rails_z_m, texture) -> None:
    """Thin vertical bars every ``pitch_m`` across ``x_m`` and horizontal rails at ``rails_z_m``, joined into one
    object ("lattice") at ``depth_m``."""
    bars = []
    count = int(round((x_m[1] - x_m[0]) / pitch_m)) + 1
    for k in range(count):
        x = x_m[0] + k * pitch_m
        bpy.ops.mesh.primitive_plane_add(size=1.0, location=(x, depth_m, 0.5 * sum(z_m)), rotation=(math.pi / 2, 0, 0))
        bars.append(bpy.context.active_object)
        bars[-1].scale = (bar_m, z_m[1] - z_m[0], 1.0)
    for z in rails_z_m:
        bpy.ops.mesh.primitive_plane_add(size=1.0, location=(0.5 * sum(x_m), depth_m, z), rotation=(math.pi / 2, 0, 0))
        bars.append(bpy.context.active_object)
        bars[-1].scale = (x_m[1] - x_m[0] + bar_m, bar_m, 1.0)
    bpy.ops.object.select_all(action="DESELECT")
    for bar in bars:
        bar.select_set(True)
    bpy.context.view_layer.objects.active = bars[0]
    bpy.ops.object.transform_apply(location=False, rotation=False, scale=True)
    bpy.ops.object.join()
    lattice = bpy.context.active_object
    lattice.name = "lattice"
    lattice.data.materials.clear()
    lattice.data.materials.append(_emission_material("lattice", texture))


def render(scene: bpy.types.Scene, path: Path, *, samples: int, dof: bool, filter_px: float = 1.5) -> None:
    scene.cycles.samples = samples
    scene.cycles.filter_width = filter_px
    scene.camera.data.dof.use_dof = dof
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)


def render_depth(scene: bpy.types.Scene, path: Path, *, samples: int, filter_px: float = 0.01) -> None:
    """Render the planar view depth (metres) of the visible surfaces: every material overridden by one that
    emits its View Z Depth, pinhole, a near-box pixel filter; the override is removed afterwards."""
    layer = scene.view_layers[0]
    layer.material_override = bpy.data.materials.get("view_z_depth") or _depth_material()
    render(scene, path, samples=samples, dof=False, filter_px=filter_px)
    layer.material_override = None


def render_objects(scene: bpy.types.Scene, outdir: Path, *, samples: int) -> list:
    """Each mesh object alone (transparent film): ``object.<k>.color.exr`` (pinhole RGBA, alpha its coverage)
    and ``object.<k>.depth.exr``; returns the objects, in that order (every object is left hidden)."""
    objects = [obj for obj in scene.objects if obj.type == "MESH"]
    scene.render.film_transparent = True
    for k, obj in enumerate(objects):
        for other in objects:
            other.hide_render = other is not obj
        render(scene, outdir / f"object.{k}.color.exr", samples=samples, dof=False)
        render_depth(scene, outdir / f"object.{k}.depth.exr", samples=4)
    scene.render.film_transparent = False
    for obj in objects:
        obj.hide_render = True
    return objects


def max_blur_radius_px(spec: dict, width: int) -> float:
    """Largest thin-lens blur radius in the scene (nearest card or highlight, or the farthest at infinity)."""
    f_m = spec["focal_length_mm"] * 1e-3
    k = (f_m / spec["f_number"]) * f_m * width / (SENSOR_WIDTH_MM * 1e-3)
    depths = [card[1] for card in spec["cards"]] + [h[1] - h[3] for h in spec["highlights"]] + [spec["floor"][1]]
    depths += [spec["lattice"]["depth_m"]] if "lattice" in spec else []
    return 0.5 * k * max(abs(1 / d - 1 / spec["focus_distance_m"]) for d in depths)


#: The Defocus node's bokeh shape for a camera's blade count.
BOKEH_NODE_SHAPES = {3: "TRIANGLE", 4: "SQUARE", 5: "PENTAGON", 6: "HEXAGON", 7: "HEPTAGON", 8: "OCTAGON"}


def blender_defocus(scene: bpy.types.Scene, color: Path, depth: Path, out: Path, blur_max_px: float) -> None:
    """Blender's compositor Defocus node on the pinhole colour + depth, with the scene camera's lens; its blur
    cap is set just above the scene's largest blur so it clamps nothing and wastes no time."""
    tree = bpy.data.node_groups.new("defocus", "CompositorNodeTree")
    tree.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
    scene.compositing_node_group = tree
    image = tree.nodes.new("CompositorNodeImage")
    image.image = bpy.data.images.load(str(color))
    zimage = tree.nodes.new("CompositorNodeImage")
    zimage.image = bpy.data.images.load(str(depth))
    separate = tree.nodes.new("CompositorNodeSeparateColor")
    defocus = tree.nodes.new("CompositorNodeDefocus")
    defocus.scene = scene
    defocus.use_zbuffer = True
    defocus.f_stop = scene.camera.data.dof.aperture_fstop
    defocus.blur_max = blur_max_px
    blades = scene.camera.data.dof.aperture_blades
    if blades:
        defocus.bokeh = BOKEH_NODE_SHAPES[blades]
        defocus.angle = scene.camera.data.dof.aperture_rotation
    output = tree.nodes.new("NodeGroupOutput")
    tree.links.new(image.outputs["Image"], defocus.inputs["Image"])
    tree.links.new(zimage.outputs["Image"], separate.inputs["Image"])
    tree.links.new(separate.outputs["Red"], defocus.inputs["Z"])
    tree.links.new(defocus.outputs["Image"], output.inputs["Image"])
    scene.render.use_compositing = True
    scene.render.image_settings.color_mode = "RGBA"
    render(scene, out, samples=1, dof=False)
    scene.compositing_node_group = None


#: The rack-focus truth: the occluder scene with Blender keyframes (Bezier-eased) pulling focus over 48 frames,
#: exported with Blender's own USD exporter (a metre stage), rendered at these frames.
RACK_KEYS_M = {1: 1.6, 24: 2.2, 48: 3.0}
RACK_FRAMES = (1, 24, 48)


def rack_focus(outdir: Path, width: int, height: int, samples: int) -> dict:
    """``rack.usda`` (Blender's USD export of the camera), ``rack.pinhole/depth.exr`` and the truth per frame."""
    spec = SCENES["occluder"]
    scene = build_scene(spec, width, height)
    camera = scene.camera.data
    camera.dof.use_dof = True  # Blender exports fStop and focusDistance only for a camera with depth of field
    for frame, focus in RACK_KEYS_M.items():
        camera.dof.focus_distance = focus
        camera.dof.keyframe_insert("focus_distance", frame=frame)
    scene.frame_start, scene.frame_end = 1, max(RACK_KEYS_M)
    bpy.ops.wm.usd_export(
        filepath=str(outdir / "rack.usda"),
        export_animation=True,
        export_meshes=False,
        export_materials=False,
        export_lights=False,
    )
    scene.frame_set(1)
    render(scene, outdir / "rack.pinhole.exr", samples=64, dof=False)
    render_depth(scene, outdir / "rack.depth.exr", samples=16)
    for frame in RACK_FRAMES:
        scene.frame_set(frame)
        render(scene, outdir / f"rack.truth.{frame:04d}.exr", samples=samples, dof=True)
    return {"frames": list(RACK_FRAMES), "keys_m": {str(k): v for k, v in RACK_KEYS_M.items()}, "samples": samples}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("outdir", type=Path)
    parser.add_argument("--width", type=int, default=320)
    parser.add_argument("--height", type=int, default=180)
    parser.add_argument("--samples", type=int, default=4096)
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--depth-filter-px", type=float, default=0.01, help="pixel filter of the depth pass")
    parser.add_argument("--rack-focus", action="store_true", help="also the USD-exported rack-focus truth")
    args = parser.parse_args()
    args.outdir.mkdir(parents=True, exist_ok=True)
    meta = {}
    for name in filter(None, args.scenes.split(",")):
        spec = SCENES[name]
        scene = build_scene(spec, args.width, args.height)
        stem = args.outdir / name
        render(scene, stem.with_suffix(".pinhole.exr"), samples=64, dof=False)
        render_depth(scene, stem.with_suffix(".depth.exr"), samples=16, filter_px=args.depth_filter_px)
        render(scene, stem.with_suffix(".truth.exr"), samples=args.samples, dof=True)
        blender_defocus(
            scene,
            stem.with_suffix(".pinhole.exr"),
            stem.with_suffix(".depth.exr"),
            stem.with_suffix(".blender_defocus.exr"),
            blur_max_px=1.25 * max_blur_radius_px(spec, args.width) + 2,
        )
        meta[name] = {k: spec[k] for k in ("focal_length_mm", "f_number", "focus_distance_m")}
        meta[name].update({k: spec[k] for k in ("blades", "blade_rotation_deg") if k in spec})
        meta[name].update(
            sensor_width_mm=SENSOR_WIDTH_MM,
            samples=args.samples,
            width=args.width,
            height=args.height,
            depth_filter_px=args.depth_filter_px,
        )
    if args.rack_focus:
        meta["rack"] = rack_focus(args.outdir, args.width, args.height, args.samples)
    (args.outdir / "blender_scenes.json").write_text(json.dumps(meta, indent=2))


if __name__ == "__main__":
    main()
