#!/usr/bin/env python3
"""splashsurf's surface of a particle file as a mask, for metaray's SPH test.

Reconstructs the surface with `pysplashsurf reconstruct` (marching cubes over splashsurf's
volume-weighted level set, no smoothing), then rasterises the mesh through metaray's pinhole
camera: a pixel is in the mask when its centre lies inside a triangle's projection, as metaray's
`--aov mask` samples a pixel at its centre. The mask is written as an 8-bit grey PNG (255 inside).

    pip install pysplashsurf numpy
    scripts/splashsurf_reference.py tests/data/ParticleData_Fluid_50.bgeo \\
        tests/data/ParticleData_Fluid_50.splashsurf-mask.png

The camera and the reconstruction's parameters are the defaults below, which
`crates/metaray/tests/sph_surface.rs` renders with metaray.
"""

import argparse
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import zlib

import numpy as np

CAMERA_POS = (0.0, 2.6, 3.4)
LOOK_AT = (0.0, 0.0, 0.0)
UP = (0.0, 1.0, 0.0)
FOV_Y_DEGREES = 45.0
WIDTH, HEIGHT = 320, 240


def reconstruct(particles, radius, smoothing, cube, threshold, out_obj):
    """Runs splashsurf's reconstruction into `out_obj`."""
    tool = shutil.which("pysplashsurf", path=os.path.dirname(sys.executable)) or shutil.which(
        "pysplashsurf"
    )
    if tool is None:
        sys.exit("pysplashsurf is not installed: pip install pysplashsurf")
    subprocess.run(
        [tool, "reconstruct", particles, "-r", str(radius), "-l", str(smoothing), "-c", str(cube),
         "-t", str(threshold), "-n", "1", "-q", "-o", out_obj],
        check=True,
    )


def read_obj(path):
    """The vertices (n × 3) and triangles (m × 3, 0-based) of an OBJ of triangles."""
    vertices, faces = [], []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                vertices.append(line[2:].split())
            elif line.startswith("f "):
                faces.append([int(v.split("/")[0]) - 1 for v in line[2:].split()])
    return np.array(vertices, dtype=np.float64), np.array(faces, dtype=np.int64)


def project(vertices):
    """Pixel coordinates (x right, y down, (0, 0) the top-left corner) and depth along the
    view: metaray's `Camera::frame` and `CameraFrame::ray`."""
    position, look_at, up = (np.array(v, dtype=np.float64) for v in (CAMERA_POS, LOOK_AT, UP))
    forward = look_at - position
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    half_height = np.tan(np.radians(FOV_Y_DEGREES) / 2)
    half_width = half_height * WIDTH / HEIGHT
    d = vertices - position
    depth = d @ forward
    u = (d @ right) / depth
    v = (d @ true_up) / depth
    x = (u / half_width + 1) * WIDTH / 2
    y = (1 - v / half_height) * HEIGHT / 2
    return np.stack([x, y], axis=1), depth


def rasterise(points, depth, faces):
    """The mask of pixel centres inside any triangle in front of the camera."""
    mask = np.zeros((HEIGHT, WIDTH), dtype=bool)
    faces = faces[(depth[faces] > 0).all(axis=1)]
    a, b, c = (points[faces[:, k]] for k in range(3))
    lo = np.minimum(np.minimum(a, b), c)
    hi = np.maximum(np.maximum(a, b), c)
    # The pixel centres (i + ½) a triangle's box can hold.
    first = np.ceil(lo - 0.5).astype(np.int64)
    last = np.floor(hi - 0.5).astype(np.int64)
    span = (last - first).max(axis=1)

    def cross(p, q, r):
        return (q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0])

    small = span < 16
    for dy in range(16):
        for dx in range(16):
            px = first[:, 0] + dx
            py = first[:, 1] + dy
            take = small & (px <= last[:, 0]) & (py <= last[:, 1])
            take &= (px >= 0) & (px < WIDTH) & (py >= 0) & (py < HEIGHT)
            if not take.any():
                continue
            centre = np.stack([px[take] + 0.5, py[take] + 0.5], axis=1)
            ta, tb, tc = a[take], b[take], c[take]
            e0, e1, e2 = cross(ta, tb, centre), cross(tb, tc, centre), cross(tc, ta, centre)
            inside = ((e0 >= 0) & (e1 >= 0) & (e2 >= 0)) | ((e0 <= 0) & (e1 <= 0) & (e2 <= 0))
            mask[py[take][inside], px[take][inside]] = True
    for k in np.nonzero(~small)[0]:
        xs = np.arange(max(first[k, 0], 0), min(last[k, 0], WIDTH - 1) + 1)
        ys = np.arange(max(first[k, 1], 0), min(last[k, 1], HEIGHT - 1) + 1)
        gx, gy = np.meshgrid(xs, ys)
        centre = np.stack([gx.ravel() + 0.5, gy.ravel() + 0.5], axis=1)
        n = len(centre)
        ta, tb, tc = (np.repeat(p[k][None], n, axis=0) for p in (a, b, c))
        e0, e1, e2 = cross(ta, tb, centre), cross(tb, tc, centre), cross(tc, ta, centre)
        inside = ((e0 >= 0) & (e1 >= 0) & (e2 >= 0)) | ((e0 <= 0) & (e1 <= 0) & (e2 <= 0))
        mask[gy.ravel()[inside], gx.ravel()[inside]] = True
    return mask


def write_png(path, mask):
    """An 8-bit grey PNG, 255 inside the mask."""
    rows = b"".join(b"\0" + bytes(row) for row in (mask.astype(np.uint8) * 255))

    def chunk(kind, data):
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", WIDTH, HEIGHT, 8, 0, 0, 0, 0)
    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header)
    png += chunk(b"IDAT", zlib.compress(rows, 9)) + chunk(b"IEND", b"")
    with open(path, "wb") as f:
        f.write(png)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("particles")
    parser.add_argument("mask_png")
    parser.add_argument("-r", "--particle-radius", type=float, default=0.025)
    parser.add_argument("-l", "--smoothing-length", type=float, default=2.0)
    parser.add_argument("-c", "--cube-size", type=float, default=0.25)
    parser.add_argument("-t", "--surface-threshold", type=float, default=0.6)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        obj = os.path.join(tmp, "surface.obj")
        reconstruct(args.particles, args.particle_radius, args.smoothing_length, args.cube_size,
                    args.surface_threshold, obj)
        vertices, faces = read_obj(obj)
    points, depth = project(vertices)
    mask = rasterise(points, depth, faces)
    write_png(args.mask_png, mask)
    print(f"{args.mask_png}: {len(faces)} triangles, {mask.sum()} of {mask.size} pixels inside")


if __name__ == "__main__":
    main()
