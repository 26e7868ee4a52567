#!/usr/bin/env python3
"""Training targets on the output map: the Python statement of crates/pixor-runtime/src/encode.rs.

numpy only, so that the cargo test `encode_reference` (crates/pixor-runtime/tests) can run
it in CI's venv and keep it equal to the Rust `Encoder`, whose inverse is the decoder:

* Output cell (row r, column c) has its reference point at
  (x_min + off + c·s, y_min + off + r·s), s = resolution.xy × output_stride, off = s/2
  for cell_anchor "center" and 0 for "corner". Rows run along y, columns along x.
* The six targets of a box (x, y, yaw, w, l) at a cell are
  (cos yaw, sin yaw, x − ref_x, y − ref_y, ln w, ln l), each as (v − mean) / std in
  float64, stored as float32.
* A box covers the cells whose reference point lies inside it, borders included.

Training labels (the paper's recipe, 3.4): cells a car covers are positive, cells covered
by the car scaled by `ignore_scale` (1.2) but not by the car are ignored, and so are the
cells a caller masks out (e.g. outside the camera's view, where KITTI labels nothing).
A cell covered by several cars takes the one whose centre is nearest.

Run as a script (for the cargo test): `targets.py REQUEST.json`, where the request is
{"config": DetectorConfig JSON, "boxes": [[x, y, yaw, w, l], ...]}; prints, per box, its
covered cells and their targets as JSON.
"""

import json
import math
import sys

import numpy as np


class Encoder:
    def __init__(self, config):
        _, _, height, width = config["input_shape"]
        stride = config["output_stride"]
        self.height, self.width = height // stride, width // stride
        self.cell_size = float(np.float32(config["resolution"]["xy"])) * stride
        offset = 0.5 * self.cell_size if config["cell_anchor"].lower() == "center" else 0.0
        self.origin = (float(np.float32(config["roi"]["x"][0])) + offset,
                       float(np.float32(config["roi"]["y"][0])) + offset)
        self.mean = np.array(config["target_mean"], dtype=np.float32).astype(np.float64)
        self.std = np.array(config["target_std"], dtype=np.float32).astype(np.float64)
        cols = self.origin[0] + np.arange(self.width, dtype=np.float64) * self.cell_size
        rows = self.origin[1] + np.arange(self.height, dtype=np.float64) * self.cell_size
        self._reference = np.meshgrid(cols, rows)

    def reference_points(self):
        """(H, W) arrays of every cell's reference x and y, metres (computed once)."""
        return self._reference

    def raw_values(self, box, ref_x, ref_y):
        """The six unnormalized targets of `box` at reference points ref_x, ref_y."""
        x, y, yaw, w, l = box
        ones = np.ones_like(ref_x)
        return np.stack([ones * math.cos(yaw), ones * math.sin(yaw), x - ref_x, y - ref_y,
                         ones * math.log(w), ones * math.log(l)])

    def normalize(self, raw):
        return ((raw - self.mean[:, None]) / self.std[:, None]).astype(np.float32)

    def encode(self, box, row, col):
        ref_x = self.origin[0] + col * self.cell_size
        ref_y = self.origin[1] + row * self.cell_size
        raw = self.raw_values(box, np.array([ref_x]), np.array([ref_y]))
        return self.normalize(raw)[:, 0]

    @staticmethod
    def covers(box, ref_x, ref_y, scale=1.0):
        """Boolean map of the reference points inside `box` scaled by `scale` about its centre."""
        x, y, yaw, w, l = box
        cos, sin = math.cos(yaw), math.sin(yaw)
        dx, dy = ref_x - x, ref_y - y
        along = np.abs(dx * cos + dy * sin)
        across = np.abs(dy * cos - dx * sin)
        return (along <= 0.5 * l * scale) & (across <= 0.5 * w * scale)

    def cells_covered(self, box):
        ref_x, ref_y = self.reference_points()
        rows, cols = np.nonzero(self.covers(box, ref_x, ref_y))
        return list(zip(rows.tolist(), cols.tolist()))

    def label_maps(self, boxes, ignore_scale=1.2, ignore_mask=None):
        """Score targets (H, W) in {0, 1}, a validity mask (H, W) (False = ignored), the
        raw unnormalized regression values (6, H, W) and the positive mask."""
        ref_x, ref_y = self.reference_points()
        shape = ref_x.shape
        best = np.full(shape, np.inf)
        raw = np.zeros((6,) + shape)
        ignored = np.zeros(shape, dtype=bool) if ignore_mask is None else ignore_mask.copy()
        for box in boxes:
            inside = self.covers(box, ref_x, ref_y)
            ignored |= self.covers(box, ref_x, ref_y, ignore_scale) & ~inside
            distance = np.hypot(ref_x - box[0], ref_y - box[1])
            take = inside & (distance < best)
            best[take] = distance[take]
            raw[:, take] = self.raw_values(box, ref_x[take], ref_y[take])
        positive = np.isfinite(best)
        valid = positive | ~ignored
        return positive.astype(np.float32), valid, raw, positive


def main():
    if len(sys.argv) != 2:
        raise SystemExit("usage: targets.py REQUEST.json")
    with open(sys.argv[1]) as f:
        request = json.load(f)
    encoder = Encoder(request["config"])
    result = []
    for box in request["boxes"]:
        cells = encoder.cells_covered(box)
        result.append({"cells": cells, "targets": [encoder.encode(box, r, c).tolist() for r, c in cells]})
    json.dump(result, sys.stdout)


if __name__ == "__main__":
    main()
