#!/usr/bin/env python3
"""End-to-end reference for `pixor detect --dump`: voxelizer, decoding and NMS.

For each frame: the dumped network input must equal tools/voxelize_reference.py's
tensor bit for bit; the detections written by `pixor detect` must equal those obtained
from the dumped cls/reg maps by this file's decoding (written from the contract below)
followed by the shapely greedy NMS of tools/nms_reference.py.

Decoding contract (pixor.config): cells whose score is greater than the threshold; the
pre_nms_top_k best by descending score, ties by ascending row-major cell index; reg
de-normalized as v * std + mean; theta = atan2(sin, cos); centre = the output cell's
reference point (its centre for cell_anchor "center", its lower corner for "corner",
the cell being resolution.xy * output_stride wide) + (dx, dy); w, l = exp(log w),
exp(log l). Arithmetic in float64 on the config's float32 values.
"""
import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from nms_reference import greedy_nms  # noqa: E402
from voxelize_reference import Grid, read_bin  # noqa: E402

# Differences may come only from libm's and numpy's exp/atan2 (an ulp or two):
# |ours - ref| <= BOX_REL_TOL * max(1, |ref|) per field.
BOX_REL_TOL = 1e-9


def f32(v):
    return np.float64(np.float32(v))


def decode(config, cls, reg, threshold):
    h, w = cls.shape[2], cls.shape[3]
    scores = cls.reshape(-1)
    cells = np.flatnonzero(scores > np.float32(threshold))
    order = cells[np.lexsort((cells, -scores[cells].astype(np.float64)))][: config["pre_nms_top_k"]]
    mean = np.array([f32(v) for v in config["target_mean"]])[:, None]
    std = np.array([f32(v) for v in config["target_std"]])[:, None]
    v = reg.reshape(6, h * w)[:, order].astype(np.float64) * std + mean
    cell = f32(config["resolution"]["xy"]) * config["output_stride"]
    offset = 0.5 * cell if config["cell_anchor"] == "center" else 0.0
    rows, cols = order // w, order % w
    x = f32(config["roi"]["x"][0]) + offset + cols * cell + v[2]
    y = f32(config["roi"]["y"][0]) + offset + rows * cell + v[3]
    boxes = np.stack([x, y, np.arctan2(v[1], v[0]), np.exp(v[4]), np.exp(v[5])], axis=1)
    return boxes, scores[order]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--dump", required=True, help="the --dump folder of pixor detect")
    ap.add_argument("--detections", required=True, help="the --out folder of pixor detect (JSON)")
    ap.add_argument("--score-threshold", type=float)
    ap.add_argument("--nms-iou", type=float)
    ap.add_argument("bins", nargs="+")
    args = ap.parse_args()
    import onnx

    model = onnx.load(args.model)
    config = json.loads({p.key: p.value for p in model.metadata_props}["pixor.config"])
    threshold = config["score_threshold"] if args.score_threshold is None else args.score_threshold
    nms_iou = f32(config["nms_iou"] if args.nms_iou is None else args.nms_iou)
    grid = Grid(config)
    report = {"ok": True, "frames": {}}
    for path in args.bins:
        frame = Path(path).stem
        r = report["frames"][frame] = {}
        bev, _ = grid.voxelize(read_bin(path))
        dumped = np.load(Path(args.dump) / f"{frame}.bev.npy")
        differ = np.flatnonzero(bev.view(np.uint32).reshape(-1) != dumped.view(np.uint32).reshape(-1))
        r["bev_cells_differing"] = int(differ.size)
        if differ.size:
            r["bev_first_differing"] = [int(i) for i in differ[:5]]
        cls = np.load(Path(args.dump) / f"{frame}.cls.npy")
        reg = np.load(Path(args.dump) / f"{frame}.reg.npy")
        boxes, scores = decode(config, cls, reg, threshold)
        kept = greedy_nms(boxes, scores, nms_iou)
        expected = [(boxes[i], scores[i]) for i in kept]
        ours = json.loads((Path(args.detections) / f"{frame}.json").read_text())
        r["candidates"] = len(scores)
        r["expected"] = len(expected)
        r["ours"] = len(ours)
        worst = 0.0
        score_mismatch = 0
        if len(ours) == len(expected):
            for d, (b, s) in zip(ours, expected):
                worst = max(worst, max(abs(d[k] - b[i]) / max(1.0, abs(b[i])) for i, k in enumerate(["x", "y", "yaw", "w", "l"])))
                score_mismatch += np.float32(d["score"]) != s
        r["worst_box_relative_difference"] = worst
        r["score_mismatches"] = int(score_mismatch)
        r["ok"] = bool(differ.size == 0 and len(ours) == len(expected) and worst <= BOX_REL_TOL and score_mismatch == 0)
        report["ok"] &= r["ok"]
    print(json.dumps(report, indent=1))
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
