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

    /tmp/mi/bin/python scripts/mitsuba_reference.py --bench target/release/metaray [--spp 256]

measures instead: each scene rendered by Mitsuba and by metaray in turn, three rounds, on the same
cores; it prints samples per second (the best round of each) and their ratio, and writes nothing.
metaray's time is its trace (`trace_ms`), Mitsuba's is `mi.render`: neither counts start-up.
"""

import argparse
import csv
import math
import os
import pathlib
import re
import subprocess
import tempfile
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


def bench(metaray, names, spp):
    print(f"| scene | Mitsuba {mi.__version__} scalar_rgb (M samples/s) | metaray (M samples/s) | metaray / Mitsuba |")
    print("|---|---|---|---|")
    for name in names:
        path = HERE / f"{name}.toml"
        scene = mi.load_dict(mitsuba_scene(path, spp))
        image = tomllib.loads(path.read_text())["image"]
        samples = image["width"] * image["height"] * spp
        best_mitsuba = best_metaray = 0.0
        for _ in range(3):
            start = time.perf_counter()
            mi.render(scene, spp=spp)
            best_mitsuba = max(best_mitsuba, samples / (time.perf_counter() - start))
            with tempfile.TemporaryDirectory() as folder:
                out = subprocess.run(
                    [metaray, "render", str(path), "--spp", str(spp), "-o", os.path.join(folder, "x.exr")],
                    capture_output=True,
                    text=True,
                    check=True,
                )
            trace_ms = float(re.search(r"trace_ms=([0-9.]+)", out.stderr + out.stdout).group(1))
            best_metaray = max(best_metaray, samples / (trace_ms / 1e3))
        print(
            f"| {name} | {best_mitsuba / 1e6:.2f} | {best_metaray / 1e6:.2f} | {best_metaray / best_mitsuba:.2f} |"
        )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spp", type=int, default=None, help="4096 for references, 256 for --bench")
    parser.add_argument("--bench", metavar="METARAY", help="measure against this metaray binary")
    parser.add_argument("scenes", nargs="*", default=SCENES)
    args = parser.parse_args()
    mi.set_variant("scalar_rgb")
    if args.bench:
        bench(args.bench, args.scenes, args.spp or 256)
        return
    spp = args.spp or 4096
    for name in args.scenes:
        scene = mi.load_dict(mitsuba_scene(HERE / f"{name}.toml", spp))
        start = time.perf_counter()
        image = mi.render(scene, spp=spp)
        seconds = time.perf_counter() - start
        pixels = image.shape[0] * image.shape[1]
        print(
            f"{name}: {spp} spp in {seconds:.2f} s, "
            f"{pixels * spp / seconds / 1e6:.2f} M samples/s (Mitsuba {mi.__version__} scalar_rgb)"
        )
        mi.Bitmap(image).write(str(HERE / f"{name}.exr"))


if __name__ == "__main__":
    main()
