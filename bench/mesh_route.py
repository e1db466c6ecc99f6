#!/usr/bin/env python3
"""The mesh route beside metaray: the same particle frame path-traced both ways, whole processes.

What SPH users do today: mesh each frame with splashsurf, then render the mesh in Blender's
Cycles. This harness times that route (pysplashsurf's `reconstruct` with its README's smoothing
flags, then a Cycles render as its own process) and metaray's render of the same particles, one
after the other, in one run, with the same

- camera (a pinhole framing the particles' box from the front and above),
- glass water of IOR 1.33 with Beer–Lambert absorption,
- environment map (`examples/sky.hdr`, turned so that both renderers see it alike),
- checkered ground just under the particles, diffuse with a 15 % mirror lobe,
- path depth, samples per pixel, resolution and thread count,

and no adaptive sampling or denoising on either side. metaray is y-up, Blender z-up: a metaray
point (x, y, z) is Blender's (x, −z, y), the axes splashsurf's OBJ import converts with.

    python3 -m venv /tmp/mr && /tmp/mr/bin/pip install bpy==5.0.1 pysplashsurf numpy
    /tmp/mr/bin/python bench/mesh_route.py /tmp/dam23.bgeo --radius 0.025 \\
        --metaray today=/tmp/base/metaray --metaray new=target/release/metaray

Each metaray binary given is timed (several, to compare builds side by side). The pictures go
to `--out` (default `target/mesh-route/`), and the times to stdout as one table.
"""

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SKY = os.path.join(HERE, "..", "examples", "sky.hdr")

# metaray's default ground (crates/metaray/src/scene/mod.rs, `Ground::at`).
GROUND_COLORS = [(0.75, 0.75, 0.72), (0.25, 0.27, 0.3)]
GROUND_MIRROR = 0.15

BLENDER_SCRIPT = r"""
import json, math, sys
import bpy
import addon_utils  # after bpy, which puts Blender's modules on the path
from mathutils import Vector

# The pip wheel starts without its add-ons: Cycles is one.
addon_utils.enable("cycles", default_set=True)

cfg = json.load(open(sys.argv[-1]))
# The startup scene without its objects.
for thing in list(bpy.data.objects):
    bpy.data.objects.remove(thing, do_unlink=True)
scene = bpy.context.scene
scene.render.engine = "CYCLES"
cycles = scene.cycles
cycles.device = "CPU"
cycles.samples = cfg["spp"]
cycles.use_adaptive_sampling = False
cycles.use_denoising = False
cycles.max_bounces = cfg["depth"]
cycles.diffuse_bounces = cfg["depth"]
cycles.glossy_bounces = cfg["depth"]
cycles.transmission_bounces = cfg["depth"]
cycles.volume_bounces = cfg["depth"]
cycles.transparent_max_bounces = cfg["depth"]
cycles.sample_clamp_indirect = 0.0
cycles.sample_clamp_direct = 0.0
scene.render.threads_mode = "FIXED"
scene.render.threads = cfg["threads"]
scene.render.resolution_x = cfg["width"]
scene.render.resolution_y = cfg["height"]
scene.render.resolution_percentage = 100
scene.view_settings.view_transform = "Standard"
scene.view_settings.look = "None"
scene.render.image_settings.file_format = "PNG"


def blender(v):
    return Vector((v[0], -v[2], v[1]))


# The water: splashsurf's mesh, glass with absorption (Cycles' absorption coefficient is
# density × (1 − colour)).
bpy.ops.wm.obj_import(filepath=cfg["mesh"], forward_axis="NEGATIVE_Z", up_axis="Y")
water = bpy.context.selected_objects[0]
bpy.ops.object.shade_smooth()
glass = bpy.data.materials.new("water")
glass.use_nodes = True
nodes, links = glass.node_tree.nodes, glass.node_tree.links
nodes.clear()
out = nodes.new("ShaderNodeOutputMaterial")
bsdf = nodes.new("ShaderNodeBsdfGlass")
bsdf.inputs["IOR"].default_value = cfg["ior"]
bsdf.inputs["Roughness"].default_value = 0.0
bsdf.inputs["Color"].default_value = (1, 1, 1, 1)
absorb = nodes.new("ShaderNodeVolumeAbsorption")
absorb.inputs["Color"].default_value = (*[1.0 - a for a in cfg["absorption"]], 1)
absorb.inputs["Density"].default_value = 1.0
links.new(bsdf.outputs[0], out.inputs["Surface"])
links.new(absorb.outputs[0], out.inputs["Volume"])
water.data.materials.append(glass)

# The ground: metaray's checker, diffuse with a sharp mirror lobe.
size = cfg["ground_size"]
bpy.ops.mesh.primitive_plane_add(size=size, location=(0, 0, cfg["ground_height"]))
ground = bpy.context.active_object
checker_mat = bpy.data.materials.new("ground")
checker_mat.use_nodes = True
nodes, links = checker_mat.node_tree.nodes, checker_mat.node_tree.links
nodes.clear()
out = nodes.new("ShaderNodeOutputMaterial")
coords = nodes.new("ShaderNodeTexCoord")
mapping = nodes.new("ShaderNodeMapping")
mapping.inputs["Location"].default_value = (0, 0, 0.5 * cfg["check_size"])
checker = nodes.new("ShaderNodeTexChecker")
checker.inputs["Scale"].default_value = 1.0 / cfg["check_size"]
checker.inputs["Color1"].default_value = (*cfg["ground_colors"][0], 1)
checker.inputs["Color2"].default_value = (*cfg["ground_colors"][1], 1)
diffuse = nodes.new("ShaderNodeBsdfDiffuse")
glossy = nodes.new("ShaderNodeBsdfGlossy")
glossy.inputs["Roughness"].default_value = 0.0
mix = nodes.new("ShaderNodeMixShader")
mix.inputs["Fac"].default_value = cfg["ground_mirror"]
links.new(coords.outputs["Object"], mapping.inputs["Vector"])
links.new(mapping.outputs["Vector"], checker.inputs["Vector"])
links.new(checker.outputs["Color"], diffuse.inputs["Color"])
links.new(diffuse.outputs[0], mix.inputs[1])
links.new(glossy.outputs[0], mix.inputs[2])
links.new(mix.outputs[0], out.inputs["Surface"])
ground.data.materials.append(checker_mat)

# The sky: metaray looks its map's centre column up towards −z (Blender's +y), Cycles towards
# +x: a quarter turn about the vertical.
world = bpy.data.worlds.new("sky")
scene.world = world
world.use_nodes = True
nodes, links = world.node_tree.nodes, world.node_tree.links
nodes.clear()
out = nodes.new("ShaderNodeOutputWorld")
background = nodes.new("ShaderNodeBackground")
env = nodes.new("ShaderNodeTexEnvironment")
env.image = bpy.data.images.load(cfg["sky"])
env_coords = nodes.new("ShaderNodeTexCoord")
turn = nodes.new("ShaderNodeMapping")
turn.inputs["Rotation"].default_value = (0, 0, -math.pi / 2)
links.new(env_coords.outputs["Generated"], turn.inputs["Vector"])
links.new(turn.outputs["Vector"], env.inputs["Vector"])
links.new(env.outputs["Color"], background.inputs["Color"])
links.new(background.outputs[0], out.inputs["Surface"])

# The camera: metaray's pinhole, its vertical field of view.
camera_data = bpy.data.cameras.new("camera")
camera_data.sensor_fit = "VERTICAL"
camera_data.angle_y = math.radians(cfg["fov"])
camera = bpy.data.objects.new("camera", camera_data)
scene.collection.objects.link(camera)
camera.location = blender(cfg["camera"])
direction = blender(cfg["look_at"]) - camera.location
camera.rotation_euler = direction.to_track_quat("-Z", "Y").to_euler()
scene.camera = camera

scene.render.filepath = cfg["output"]
bpy.ops.render.render(write_still=True)
"""


def read_obj_bounds(path):
    """The lower and upper corners of an OBJ's vertices."""
    vertices = []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                vertices.append([float(v) for v in line.split()[1:4]])
    vertices = np.array(vertices)
    return vertices.min(axis=0), vertices.max(axis=0), len(vertices)


def timed(command, **kwargs):
    """Runs a command to its end; its wall time in seconds."""
    start = time.perf_counter()
    subprocess.run(command, check=True, **kwargs)
    return time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("particles")
    parser.add_argument("--radius", type=float, default=0.025, help="SPH particle radius")
    parser.add_argument("--metaray", action="append", required=True,
                        help="NAME=BINARY of a metaray to time (repeatable)")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--spp", type=int, default=64)
    parser.add_argument("--depth", type=int, default=8)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--ior", type=float, default=1.33)
    parser.add_argument("--absorption", default="0.5,0.2,0.1", help="per unit length, linear RGB")
    parser.add_argument("--fov", type=float, default=40.0)
    parser.add_argument("--no-anisotropic", action="store_true",
                        help="isotropic kernels in metaray (splashsurf's mesh is smoothed alike)")
    parser.add_argument("--out", default=os.path.join(HERE, "..", "target", "mesh-route"))
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    tool = shutil.which("pysplashsurf", path=os.path.dirname(sys.executable)) or shutil.which(
        "pysplashsurf")
    if tool is None:
        sys.exit("pysplashsurf is not installed: pip install pysplashsurf bpy==5.0.1")
    absorption = [float(a) for a in args.absorption.split(",")]
    work = tempfile.mkdtemp(prefix="mesh-route-")
    mesh = os.path.join(work, "surface.obj")
    rows = []

    # The mesh route, step 1: splashsurf's README's reconstruction with weighted smoothing.
    splashsurf_s = timed([
        tool, "reconstruct", args.particles, "-r", str(args.radius), "-l", "2.0", "-c", "0.5",
        "-t", "0.6", "--mesh-smoothing-weights=on", "--mesh-smoothing-iters=15",
        "--mesh-cleanup=on", "--normals=on", "--normals-smoothing-iters=10",
        "-n", str(args.threads), "-q", "-o", mesh,
    ])
    lower, upper, vertex_count = read_obj_bounds(mesh)

    # One camera for both: the box's centre from the front (+z) and above.
    center = 0.5 * (lower + upper)
    extent = upper - lower
    distance = 0.5 * float(np.linalg.norm(extent)) / math.tan(math.radians(args.fov) / 2)
    camera = center + distance * np.array([0.0, 0.5, 0.87])
    ground = float(lower[1]) - 1e-3
    scene_size = float(np.linalg.norm(extent))
    check_size = max(scene_size / 6.0, 1e-3)

    # Step 2: Cycles, as its own process.
    cfg = {
        "mesh": mesh, "spp": args.spp, "depth": args.depth, "threads": args.threads,
        "width": args.width, "height": args.height, "ior": args.ior, "absorption": absorption,
        "ground_height": ground, "ground_size": 100.0 * scene_size, "check_size": check_size,
        "ground_colors": GROUND_COLORS, "ground_mirror": GROUND_MIRROR,
        "sky": os.path.abspath(SKY), "fov": args.fov, "camera": camera.tolist(),
        "look_at": center.tolist(), "output": os.path.abspath(os.path.join(args.out, "cycles.png")),
    }
    cfg_path = os.path.join(work, "cycles.json")
    script_path = os.path.join(work, "blender_scene.py")  # not cycles.py: it would shadow the add-on
    with open(cfg_path, "w") as f:
        json.dump(cfg, f)
    with open(script_path, "w") as f:
        f.write(BLENDER_SCRIPT)
    cycles_s = timed([sys.executable, script_path, cfg_path], stdout=subprocess.DEVNULL)
    rows.append(("splashsurf", splashsurf_s))
    rows.append(("cycles", cycles_s))
    rows.append(("mesh route", splashsurf_s + cycles_s))

    # metaray: the particles themselves, the same scene written as a scene file.
    scene = os.path.join(work, "scene.toml")
    with open(scene, "w") as f:
        f.write(f"""[particles]
file = "{os.path.abspath(args.particles)}"
particle_radius = {args.radius}

[surface]
anisotropic = {"false" if args.no_anisotropic else "true"}

[camera]
position = {camera.tolist()}
look_at = {center.tolist()}
fov = {args.fov}

[ground]
height = {ground}
check_size = {check_size}
colors = {[list(c) for c in GROUND_COLORS]}
mirror = {GROUND_MIRROR}
""")
    for named in args.metaray:
        name, binary = named.split("=", 1)
        output = os.path.join(args.out, f"metaray-{name}.png")
        seconds = timed([
            binary, "render", scene, "--integrator", "path", "--material", "glass",
            "--ior", str(args.ior), "--absorption", args.absorption,
            "--environment", os.path.abspath(SKY), "--width", str(args.width),
            "--height", str(args.height), "--spp", str(args.spp), "--max-depth", str(args.depth),
            "--threads", str(args.threads), "-o", output,
        ], stderr=subprocess.DEVNULL)
        rows.append((f"metaray {name}", seconds))

    print(f"{os.path.basename(args.particles)}: {args.width}x{args.height}, {args.spp} spp, "
          f"depth {args.depth}, {args.threads} threads; splashsurf mesh of {vertex_count} vertices")
    mesh_route = splashsurf_s + cycles_s
    for name, seconds in rows:
        print(f"| {name} | {seconds:.1f} s | {seconds / mesh_route:.2f}× the mesh route |")
    shutil.rmtree(work)


if __name__ == "__main__":
    main()
