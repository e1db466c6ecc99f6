#!/usr/bin/env python3
"""Writes examples/sky.hdr: a small equirectangular sky for the path tracer (Radiance RGBE, y up).

A clear sky without a sun disc's fine detail: blue overhead, hazy and bright towards the horizon,
a warm sun 35° above the horizon with a glow around it, and a dim brown ground below the horizon.
Made here so that the repository needs no downloaded map; any equirectangular .hdr or .exr with y
up does the same job (`--environment FILE`). The map's centre column looks down −z.

    python3 scripts/make_sky.py [OUT.hdr]
"""

import math
import pathlib
import sys

WIDTH, HEIGHT = 256, 128
SUN_ELEVATION = math.radians(35.0)
SUN_AZIMUTH = math.radians(-50.0)  # from −z towards +x
SUN_RADIUS = math.radians(8.0)


def direction(u, v):
    """The map's direction at (u, v) in [0, 1]²: u = ½ + atan2(x, −z)/2π, v = acos(y)/π."""
    phi = (u - 0.5) * 2.0 * math.pi
    theta = v * math.pi
    return (math.sin(theta) * math.sin(phi), math.cos(theta), -math.sin(theta) * math.cos(phi))


def sky(d):
    x, y, z = d
    sun = (
        math.cos(SUN_ELEVATION) * math.sin(SUN_AZIMUTH),
        math.sin(SUN_ELEVATION),
        -math.cos(SUN_ELEVATION) * math.cos(SUN_AZIMUTH),
    )
    cos_sun = max(-1.0, min(1.0, x * sun[0] + y * sun[1] + z * sun[2]))
    angle = math.acos(cos_sun)
    if y < 0.0:
        # The ground: a dim warm grey, darker straight down.
        shade = 0.25 + 0.1 * (1.0 + y)
        return (0.32 * shade, 0.27 * shade, 0.22 * shade)
    haze = (1.0 - y) ** 4
    zenith = (0.18, 0.34, 0.75)
    horizon = (0.85, 0.9, 1.0)
    base = [z_ * (1.0 - haze) + h_ * haze for z_, h_ in zip(zenith, horizon)]
    glow = 0.9 * math.exp(-angle / math.radians(12.0))
    color = [b + glow * c for b, c in zip(base, (1.0, 0.85, 0.6))]
    if angle < SUN_RADIUS:
        # A sun of 8°: bright enough to cast shadows, wide enough to keep them soft and the
        # light it sends through water (which only BSDF samples find) quiet.
        color = [c + s for c, s in zip(color, (26.0, 22.0, 17.0))]
    return color


def rgbe(color):
    largest = max(color)
    if largest < 1e-32:
        return bytes((0, 0, 0, 0))
    mantissa, exponent = math.frexp(largest)
    scale = mantissa * 256.0 / largest
    return bytes([int(c * scale) for c in color] + [exponent + 128])


def main():
    out = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "examples/sky.hdr")
    rows = []
    for j in range(HEIGHT):
        row = bytearray()
        for i in range(WIDTH):
            row += rgbe(sky(direction((i + 0.5) / WIDTH, (j + 0.5) / HEIGHT)))
        rows.append(bytes(row))
    header = f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {HEIGHT} +X {WIDTH}\n".encode()
    out.write_bytes(header + b"".join(rows))
    print(f"wrote {out} ({WIDTH}×{HEIGHT})")


if __name__ == "__main__":
    main()
