#!/usr/bin/env python3
"""Renders the Mitsuba 3 references of the path tracer's comparison (crates/metaray/tests/mitsuba.rs).

Each scene is one of metaray's own scene files in crates/metaray/tests/mitsuba/: this script reads
the same file and builds the same scene in Mitsuba, where the lone metaball is the analytic sphere
it equals (radius R·√(1 − √(T/s)) for the povray kernel), the infinite floor a large rectangle, the
constant environment a `constant` emitter and the sphere light a black sphere with an `area`
emitter. Absorbing glass is a `dielectric` with a `homogeneous` interior of albedo 0 under
`volpath`. The film takes the box filter; Mitsuba's max_depth counts path segments, metaray's
bounces, so Mitsuba gets one more.

    python3 -m venv /tmp/mi && /tmp/mi/bin/pip install mitsuba numpy
    /tmp/mi/bin/python scripts/mitsuba_reference.py [--spp 4096]

writes crates/metaray/tests/mitsuba/NAME.exr (linear RGB) next to each NAME.toml.
"""

import argparse
import csv
import math
import pathlib
import time
import tomllib

import mitsuba as mi

HERE = pathlib.Path(__file__).resolve().parent.parent / "crates" / "metaray" / "tests" / "mitsuba"
SCENES = ["diffuse", "glass", "absorbing"]


def rgb(value):
    return {"type": "rgb", "value": [float(c) for c in value]}


def surface_radius(kernel, support, strength, threshold):
    """The radius of a lone ball's surface: where strength·k(d/R) equals the threshold."""
    if kernel != "povray":
        raise SystemExit(f"the references use the povray kernel, not {kernel}")
    return support * math.sqrt(1.0 - math.sqrt(threshold / strength))


def mitsuba_scene(path, spp):
    scene = tomllib.loads(path.read_text())
    with open(path.parent / scene["particles"]["file"]) as f:
        (ball,) = list(csv.DictReader(f))
    center = [float(ball[k]) for k in "xyz"]
    radius = surface_radius(
        scene["surface"]["kernel"],
        float(ball["radius"]),
        float(ball.get("strength", 1.0)),
        scene["surface"]["threshold"],
    )
    image, camera, material = scene["image"], scene["camera"], scene["material"]
    kind = material["type"]
    volumetric = kind == "glass" and any(material.get("absorption", [0, 0, 0]))
    if kind == "diffuse":
        bsdf = {"type": "diffuse", "reflectance": rgb(material["color"])}
    elif kind == "glass":
        bsdf = {"type": "dielectric", "int_ior": material["ior"], "ext_ior": 1.0}
    else:
        raise SystemExit(f"{path}: no Mitsuba reference for the {kind} material")
    ball_shape = {"type": "sphere", "center": center, "radius": radius, "bsdf": bsdf}
    if volumetric:
        # (An RGB value is a reflectance in [0, 1]: the largest coefficient goes to `scale`.)
        largest = max(material["absorption"])
        ball_shape["interior"] = {
            "type": "homogeneous",
            "albedo": 0.0,
            "sigma_t": rgb([c / largest for c in material["absorption"]]),
            "scale": largest,
        }
    ground = scene["ground"]
    (floor_color, other) = ground["colors"]
    assert floor_color == other, "the references take a floor of one colour"
    T = mi.ScalarTransform4f
    shapes = {
        "ball": ball_shape,
        # A square of 2 km: infinite as far as this camera sees.
        "floor": {
            "type": "rectangle",
            "to_world": T().translate([0.0, ground["height"], 0.0])
            @ T().rotate([1.0, 0.0, 0.0], -90.0)
            @ T().scale(1000.0),
            "bsdf": {"type": "diffuse", "reflectance": rgb(floor_color)},
        },
        "sky": {"type": "constant", "radiance": rgb(scene["environment"]["radiance"])},
    }
    for k, light in enumerate(scene["lights"]):
        shapes[f"light{k}"] = {
            "type": "sphere",
            "center": light["position"],
            "radius": light["radius"],
            "bsdf": {"type": "diffuse", "reflectance": rgb([0.0, 0.0, 0.0])},
            "emitter": {"type": "area", "radiance": rgb(light["radiance"])},
        }
    return {
        "type": "scene",
        "integrator": {
            "type": "volpath" if volumetric else "path",
            "max_depth": image["max_depth"] + 1,
        },
        "sensor": {
            "type": "perspective",
            "fov": camera["fov"],
            "fov_axis": "y",
            "to_world": T().look_at(
                origin=camera["position"], target=camera["look_at"], up=camera["up"]
            ),
            "film": {
                "type": "hdrfilm",
                "width": image["width"],
                "height": image["height"],
                "rfilter": {"type": "box"},
                "pixel_format": "rgb",
            },
            "sampler": {"type": "independent", "sample_count": spp},
        },
        **shapes,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spp", type=int, default=4096)
    parser.add_argument("scenes", nargs="*", default=SCENES)
    args = parser.parse_args()
    mi.set_variant("scalar_rgb")
    for name in args.scenes:
        scene = mi.load_dict(mitsuba_scene(HERE / f"{name}.toml", args.spp))
        start = time.perf_counter()
        image = mi.render(scene, spp=args.spp)
        seconds = time.perf_counter() - start
        pixels = image.shape[0] * image.shape[1]
        print(
            f"{name}: {args.spp} spp in {seconds:.2f} s, "
            f"{pixels * args.spp / seconds / 1e6:.2f} M samples/s (Mitsuba {mi.__version__} scalar_rgb)"
        )
        mi.Bitmap(image).write(str(HERE / f"{name}.exr"))


if __name__ == "__main__":
    main()
