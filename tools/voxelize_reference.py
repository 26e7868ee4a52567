#!/usr/bin/env python3
"""Reference for the PIXOR runtime's BEV voxelizer (crates/pixor-runtime/src/voxelize).

Written from the voxelizer contract, vectorized with numpy, so that the Rust tensor
can be checked against it bit for bit:

* A point is (x, y, z, reflectance) float32 in the LiDAR frame, in file order. Points
  with any non-finite value (reflectance included) are dropped and counted.
* Per axis the cell index is floor((v - min) / res) in float32, subtract then divide.
  A point is in the x-y grid iff 0 <= ix < nx and 0 <= iy < ny, where
  n = round((max - min) / res) (float32 quotient, rounded half away from zero).
  The height slice iz = floor((z - zmin) / res_z) likewise; a point is "below" if
  iz < 0 and "above" if iz >= nz: by index, not by comparing z with zmax.
* The tensor is (1, C, H, W) float32, H = ny indexes y, W = nx indexes x.
  Channel k < nz is 1.0 where a point of the column lies in slice k. With the
  channels below_z_min / above_z_max (the paper's layout), channel nz flags a point
  below and nz + 1 one above, and every in-grid point counts in the mean; without
  them (philip-huang's layout) points below or above are dropped. The last channel
  is the mean reflectance of the column's kept points: summed in float64 in file
  order, divided in float64 by the count, stored as float32.

The configuration is the detector config JSON (`DetectorConfig::to_json()`), read
from a file (--config) or from an exported model's ONNX metadata key `pixor.config`
(--model). For each input `.bin` (little-endian float32 quads) the script writes
`<stem>.bev.npy` into --out and prints one line
`STATS <stem> points=N non_finite=N outside_grid=N outside_height=N occupied_columns=N`
(outside_height counts in-grid points below or above, flagged or dropped).
"""

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

METADATA_KEY = "pixor.config"
BELOW, ABOVE, REFLECTANCE = "below_z_min", "above_z_max", "reflectance_mean"


def fail(message):
    raise SystemExit(f"voxelize_reference.py: {message}")


def load_config(args):
    if args.config is not None:
        try:
            return json.loads(Path(args.config).read_text())
        except (OSError, ValueError) as e:
            fail(f"{args.config}: {e}")
    import onnx

    try:
        model = onnx.load(args.model, load_external_data=False)
    except Exception as e:  # onnx raises several unrelated types on a bad file
        fail(f"{args.model}: {e}")
    for prop in model.metadata_props:
        if prop.key == METADATA_KEY:
            return json.loads(prop.value)
    fail(f"{args.model}: no metadata_props key {METADATA_KEY!r}")


def axis_cells(lo, hi, res):
    """round((max - min) / res) with a float32 quotient, halves away from zero."""
    quotient = (np.float32(hi) - np.float32(lo)) / np.float32(res)
    # The float32 quotient plus 0.5 is exact in float64, so floor gives round-half-up.
    return math.floor(float(quotient) + 0.5)


class Grid:
    def __init__(self, config):
        roi, res = config["roi"], config["resolution"]
        self.x_min, self.y_min, self.z_min = (np.float32(roi[a][0]) for a in "xyz")
        self.res_xy, self.res_z = np.float32(res["xy"]), np.float32(res["z"])
        self.nx = axis_cells(roi["x"][0], roi["x"][1], res["xy"])
        self.ny = axis_cells(roi["y"][0], roi["y"][1], res["xy"])
        self.nz = axis_cells(roi["z"][0], roi["z"][1], res["z"])
        names = list(config["channels"])
        slices = 0
        while slices < len(names) and names[slices] == f"occupancy_z{slices:02d}":
            slices += 1
        rest = names[slices:]
        if rest == [BELOW, ABOVE, REFLECTANCE]:
            self.flag_out_of_height = True
        elif rest == [REFLECTANCE]:
            self.flag_out_of_height = False
        else:
            fail(f"unsupported channel layout from channel {slices}: {rest[:3]}")
        if slices != self.nz:
            fail(f"channels name {slices} height slices but roi.z / resolution.z gives {self.nz}")
        self.channels = len(names)
        expected = [1, self.channels, self.ny, self.nx]
        if list(config["input_shape"]) != expected:
            fail(f"input_shape {config['input_shape']} disagrees with roi/resolution/channels: {expected}")

    def shape(self):
        return (1, self.channels, self.ny, self.nx)

    def voxelize(self, points):
        """Returns the BEV tensor and the statistics of one (N, 4) float32 cloud."""
        nx, ny, nz = self.nx, self.ny, self.nz
        cells = nx * ny
        x, y, z, reflectance = (points[:, k] for k in range(4))
        finite = np.isfinite(points).all(axis=1)
        with np.errstate(over="ignore", invalid="ignore"):
            tx = np.floor((x - self.x_min) / self.res_xy)
            ty = np.floor((y - self.y_min) / self.res_xy)
            tz = np.floor((z - self.z_min) / self.res_z)
        for t in (tx, ty, tz):
            assert t.dtype == np.float32, "index arithmetic must stay in float32"
        in_grid = finite & (tx >= 0) & (tx < np.float32(nx)) & (ty >= 0) & (ty < np.float32(ny))
        below = tz < 0
        above = tz >= np.float32(nz)
        out_of_height = in_grid & (below | above)
        kept = in_grid if self.flag_out_of_height else in_grid & ~out_of_height

        # Kept points have finite in-grid x and y indices; their z index may be +-inf,
        # so it is clipped to [-1, nz] before the cast.
        cell = ty[kept].astype(np.int64) * nx + tx[kept].astype(np.int64)
        iz = np.clip(tz[kept], np.float32(-1), np.float32(nz)).astype(np.int64)
        slot = np.where(iz < 0, nz, np.where(iz >= nz, nz + 1, iz))

        bev = np.zeros(self.channels * cells, dtype=np.float32)
        bev[slot * cells + cell] = 1.0
        # bincount accumulates weights in input order, and boolean masking keeps file
        # order, so each column's float64 sum is taken in file order.
        counts = np.bincount(cell, minlength=cells)
        sums = np.bincount(cell, weights=reflectance[kept].astype(np.float64), minlength=cells)
        occupied = np.flatnonzero(counts)
        means = sums[occupied] / counts[occupied].astype(np.float64)
        bev[(self.channels - 1) * cells + occupied] = means.astype(np.float32)

        stats = {
            "points": len(points),
            "non_finite": int((~finite).sum()),
            "outside_grid": int((finite & ~in_grid).sum()),
            "outside_height": int(out_of_height.sum()),
            "occupied_columns": len(occupied),
        }
        return bev.reshape(self.shape()), stats


def read_bin(path):
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        fail(f"{path}: {e}")
    if len(data) % 16 != 0:
        fail(f"{path}: {len(data)} bytes is not a whole number of 16-byte point records")
    return np.frombuffer(data, dtype="<f4").astype(np.float32).reshape(-1, 4)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--config", help="detector config JSON (DetectorConfig::to_json())")
    source.add_argument("--model", help="exported ONNX model carrying metadata key pixor.config")
    parser.add_argument("--out", required=True, help="directory for the <stem>.bev.npy files")
    parser.add_argument("bins", nargs="+", help="velodyne .bin files (little-endian float32 x, y, z, r)")
    args = parser.parse_args()

    grid = Grid(load_config(args))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stems = [Path(b).stem for b in args.bins]
    duplicates = sorted({s for s in stems if stems.count(s) > 1})
    if duplicates:
        fail(f"several inputs share the stem(s) {duplicates}; their outputs would collide in {out}")
    for path, stem in zip(args.bins, stems):
        bev, stats = grid.voxelize(read_bin(path))
        np.save(out / f"{stem}.bev.npy", bev)
        fields = " ".join(f"{k}={v}" for k, v in stats.items())
        print(f"STATS {stem} {fields}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
