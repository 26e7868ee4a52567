#!/usr/bin/env python3
"""Writes the synthetic sample sweep shipped in tests/data/sample.bin.

Not KITTI data (which may not be copied into this repository): a flat ground seen by a
64-beam spinning LiDAR 1.73 m above it, a few box-shaped cars and a wall, in the KITTI
velodyne format (little-endian float32 x, y, z, reflectance per point). Standard
library only, deterministic: the same bytes on every run.
"""
import argparse
import math
import random
import struct

SENSOR_HEIGHT = 1.73
# (x, y, yaw, length, width, height) of the box obstacles, metres / radians.
CARS = [(12.0, -3.0, 0.0, 4.2, 1.7, 1.5), (20.0, 4.0, 0.3, 4.5, 1.8, 1.5), (35.0, -6.0, -1.2, 3.9, 1.6, 1.4)]
WALL_X = 60.0


def hit_box(ox, oy, oz, dx, dy, dz, box):
    """Ray parameter t of the first hit with an oriented box standing on the ground, or None."""
    bx, by, yaw, l, w, h = box
    c, s = math.cos(-yaw), math.sin(-yaw)
    px, py = c * (ox - bx) - s * (oy - by), s * (ox - bx) + c * (oy - by)
    vx, vy = c * dx - s * dy, s * dx + c * dy
    ground = -SENSOR_HEIGHT
    lo, hi = [-l / 2, -w / 2, ground], [l / 2, w / 2, ground + h]
    t0, t1 = 0.0, math.inf
    for p, v, a, b in ((px, vx, lo[0], hi[0]), (py, vy, lo[1], hi[1]), (oz, dz, lo[2], hi[2])):
        if abs(v) < 1e-12:
            if p < a or p > b:
                return None
            continue
        ta, tb = sorted(((a - p) / v, (b - p) / v))
        t0, t1 = max(t0, ta), min(t1, tb)
        if t0 > t1:
            return None
    return t0 if t0 > 0 else None


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="tests/data/sample.bin")
    ap.add_argument("--azimuth-steps", type=int, default=900)
    args = ap.parse_args()
    rng = random.Random(2018)
    points = []
    for beam in range(64):
        elevation = math.radians(2.0 - 26.8 * beam / 63)
        for k in range(args.azimuth_steps):
            azimuth = 2 * math.pi * k / args.azimuth_steps
            dx, dy, dz = math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth), math.sin(elevation)
            best, reflectance = math.inf, 0.0
            if dz < 0:
                best, reflectance = -SENSOR_HEIGHT / dz, 0.25
            for car in CARS:
                t = hit_box(0.0, 0.0, 0.0, dx, dy, dz, car)
                if t is not None and t < best:
                    best, reflectance = t, 0.6
            if dx > 0 and WALL_X / dx < best and -SENSOR_HEIGHT < dz * WALL_X / dx < 3.0:
                best, reflectance = WALL_X / dx, 0.4
            if best > 120.0:
                continue
            r = best + rng.gauss(0.0, 0.02)
            points.append((r * dx, r * dy, r * dz, min(1.0, max(0.0, reflectance + rng.gauss(0.0, 0.05)))))
    with open(args.out, "wb") as f:
        for p in points:
            f.write(struct.pack("<4f", *p))
    print(f"wrote {args.out}: {len(points)} points")


if __name__ == "__main__":
    main()
