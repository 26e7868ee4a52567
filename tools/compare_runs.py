#!/usr/bin/env python3
"""Compares two `pixor detect --dump` runs of the same frames (say x86-64 and aarch64).

For every frame of the reference run: the dumped input tensors must be equal bit for
bit (the voxelizer is exact on every kernel path), the cls and reg maps within
`pixor verify`'s tolerance (|ours - ref| <= 1e-5 + 1e-4 * max|ref|), and the boxes
matched one to one with `pixor verify`'s thresholds (IoU >= 0.99, score within 1.1e-4,
centre within 1 mm; crates/pixor-verify/src/detections.rs). IoU by shapely, as in
tools/iou_reference.py. With --boxes-only, two folders of `<frame>.json` alone (say
`pixor detect` and another runtime's program): the boxes only. Prints a line per frame;
exits 1 if any frame differs.
"""
import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from iou_reference import box_polygons  # noqa: E402

MAP_ATOL = 1e-5
MAP_RTOL = 1e-4
MATCH_IOU = 0.99
SCORE_TOL = 1.1e-4
CENTRE_TOL_M = 1e-3


def boxes(path):
    return [(d["x"], d["y"], d["yaw"], d["w"], d["l"], d["score"]) for d in json.loads(path.read_text())]


def iou(a, b):
    pa, pb = box_polygons(np.array([a[:5], b[:5]]))
    if pa is None or pb is None:
        return 0.0
    union = pa.union(pb).area
    return pa.intersection(pb).area / union if union > 0 else 0.0


def compare_frame(frame, ours, ref, boxes_only=False):
    suffixes = (".json",) if boxes_only else (".bev.npy", ".cls.npy", ".reg.npy", ".json")
    missing = [
        f"{folder / (frame + suffix)}"
        for folder in (ours, ref)
        for suffix in suffixes
        if not (folder / (frame + suffix)).is_file()
    ]
    if missing:
        return [f"missing {', '.join(missing)}"], {}, 0
    problems = []
    worst = {}
    if not boxes_only:
        problems, worst = compare_maps(frame, ours, ref)
    ours_boxes, ref_boxes = boxes(ours / f"{frame}.json"), boxes(ref / f"{frame}.json")
    unmatched = list(range(len(ref_boxes)))
    for a in ours_boxes:
        best = max(unmatched, key=lambda j: iou(a, ref_boxes[j]), default=None)
        if best is None or iou(a, ref_boxes[best]) < MATCH_IOU:
            problems.append(f"box {a[:2]} has no match")
            continue
        b = ref_boxes[best]
        unmatched.remove(best)
        if abs(a[5] - b[5]) > SCORE_TOL or np.hypot(a[0] - b[0], a[1] - b[1]) > CENTRE_TOL_M:
            problems.append(f"box {a[:2]} off its match {b[:2]}")
    problems.extend(f"reference box {ref_boxes[j][:2]} has no match" for j in unmatched)
    return problems, worst, len(ours_boxes)


def compare_maps(frame, ours, ref):
    problems = []
    a = np.load(ours / f"{frame}.bev.npy")
    b = np.load(ref / f"{frame}.bev.npy")
    if a.shape != b.shape or not np.array_equal(a.view(np.uint32), b.view(np.uint32)):
        problems.append("input tensors differ")
    worst = {}
    for name in ["cls", "reg"]:
        a = np.load(ours / f"{frame}.{name}.npy").astype(np.float64)
        b = np.load(ref / f"{frame}.{name}.npy").astype(np.float64)
        if a.shape != b.shape:
            problems.append(f"{name} shapes {a.shape} and {b.shape}")
            continue
        if not a.size:
            problems.append(f"{name} is empty")
            continue
        diff = float(np.max(np.abs(a - b)))
        worst[name] = diff
        if diff > MAP_ATOL + MAP_RTOL * float(np.max(np.abs(b))):
            problems.append(f"{name} differs by {diff:.3e}")
    return problems, worst


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ours", type=Path, help="folder with <frame>.{bev,cls,reg}.npy and <frame>.json")
    ap.add_argument("reference", type=Path)
    ap.add_argument("--boxes-only", action="store_true", help="compare <frame>.json files alone")
    args = ap.parse_args()
    suffix = ".json" if args.boxes_only else ".bev.npy"
    frames = sorted(p.name[: -len(suffix)] for p in args.reference.glob(f"*{suffix}"))
    if not frames:
        sys.exit(f"{args.reference}: no dumped frames")
    failed = 0
    for frame in frames:
        problems, worst, count = compare_frame(frame, args.ours, args.reference, args.boxes_only)
        maps = ", ".join(f"max |d{k}| {v:.2e}" for k, v in worst.items())
        verdict = "ok" if not problems else "FAIL: " + "; ".join(problems)
        print(f"{frame}: {count} box(es), {maps}: {verdict}")
        failed += bool(problems)
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
