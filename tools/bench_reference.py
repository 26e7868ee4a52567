#!/usr/bin/env python3
"""In-process timings of the Python references, for crates/pixor-bench.

The benchmark program compares the Rust voxelizer and NMS with the references in
this folder. Timing the reference's command line would count the interpreter's
start, the imports and file I/O; this script imports the references and times only
the call being compared, with time.perf_counter, after a warm-up.

  voxelize --config CONFIG.json [--warmup W] [--repeats R] BIN...
      times voxelize_reference.Grid(config).voxelize(points) per frame; the points
      are read (and the Grid built) before the clock starts.
  nms --threshold T [--warmup W] [--repeats R] CANDIDATES.npy...
      times nms_reference.greedy_nms(boxes, scores, T) per file of (N, 6) rows
      x, y, yaw, w, l, score (scores as float32, as the detector produces them).

Output: one JSON object on stdout, {"items": [{"name", "seconds": [...], ...}]},
with the voxelizer's statistics or the kept indices beside each item's times, so
the caller can check that both sides computed the same thing.
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from nms_reference import greedy_nms  # noqa: E402
from voxelize_reference import Grid, read_bin  # noqa: E402


def fail(message):
    raise SystemExit(f"bench_reference.py: {message}")


def timed(call, warmup, repeats):
    """The call's result and the wall seconds of each of `repeats` calls after `warmup`."""
    result = None
    for _ in range(warmup):
        result = call()
    seconds = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = call()
        seconds.append(time.perf_counter() - start)
    return result, seconds


def bench_voxelize(args):
    try:
        config = json.loads(Path(args.config).read_text())
    except (OSError, ValueError) as e:
        fail(f"{args.config}: {e}")
    grid = Grid(config)
    items = []
    for path in args.inputs:
        points = read_bin(path)
        (_, stats), seconds = timed(lambda: grid.voxelize(points), args.warmup, args.repeats)
        items.append({"name": Path(path).stem, "seconds": seconds, "stats": stats})
    return items


def bench_nms(args):
    items = []
    for path in args.inputs:
        try:
            rows = np.load(path)
        except (OSError, ValueError) as e:
            fail(f"{path}: {e}")
        if rows.ndim != 2 or rows.shape[1] != 6:
            fail(f"{path}: expected (N, 6) rows x, y, yaw, w, l, score, got shape {rows.shape}")
        boxes, scores = rows[:, :5].astype(np.float64), rows[:, 5].astype(np.float32)
        kept, seconds = timed(lambda: greedy_nms(boxes, scores, args.threshold), args.warmup, args.repeats)
        items.append({"name": Path(path).stem, "candidates": len(rows), "seconds": seconds, "kept": kept})
    return items


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    vox = sub.add_parser("voxelize", help="time voxelize_reference.Grid.voxelize per frame")
    vox.add_argument("--config", required=True, help="detector config JSON (DetectorConfig::to_json())")
    nms = sub.add_parser("nms", help="time nms_reference.greedy_nms per candidate file")
    nms.add_argument("--threshold", type=float, required=True, help="IoU threshold")
    for p in (vox, nms):
        p.add_argument("--warmup", type=int, default=1, help="untimed calls first (default 1)")
        p.add_argument("--repeats", type=int, default=5, help="timed calls (default 5)")
        p.add_argument("inputs", nargs="+")
    args = parser.parse_args()
    if args.repeats < 1 or args.warmup < 0:
        fail(f"--repeats must be at least 1 and --warmup at least 0 (got {args.repeats}, {args.warmup})")
    items = bench_voxelize(args) if args.what == "voxelize" else bench_nms(args)
    json.dump({"items": items}, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
