#!/usr/bin/env python3
"""Holds the C example's boxes (examples/c/detect.c) to `pixor detect`'s JSON, bit for bit.

    compare_c_example.py C_OUTPUT.txt DETECT_DIR

C_OUTPUT.txt has one line per box, `<frame file> x y yaw w l score`, numbers printed to
round-trip; DETECT_DIR holds `pixor detect`'s `<frame>.json` for the same frames. Every
frame's boxes must be the same, in the same order, with equal numbers (x..l as f64, the
score as f32). Prints one line per frame and exits 1 on any difference.
"""

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

FIELDS = ("x", "y", "yaw", "w", "l")


def c_boxes(path):
    frames = defaultdict(list)
    for number, line in enumerate(Path(path).read_text().splitlines(), 1):
        parts = line.split()
        if len(parts) != 7:
            sys.exit(f"{path}:{number}: expected 7 fields, got {len(parts)}")
        frame = Path(parts[0]).stem
        frames[frame].append([float(v) for v in parts[1:6]] + [np.float32(parts[6])])
    return frames


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__.strip().splitlines()[2].strip())
    from_c = c_boxes(sys.argv[1])
    detect_dir = Path(sys.argv[2])
    problems = 0
    expected_frames = sorted(p.stem for p in detect_dir.glob("*.json"))
    if not expected_frames:
        sys.exit(f"{detect_dir}: no pixor detect output")
    for frame in expected_frames:
        expected = [
            [d[f] for f in FIELDS] + [np.float32(d["score"])]
            for d in json.loads((detect_dir / f"{frame}.json").read_text())
        ]
        got = from_c.pop(frame, [])
        if got == expected:
            print(f"{frame}: {len(got)} boxes, equal to pixor detect's")
        else:
            problems += 1
            print(f"{frame}: FAIL: C gave {len(got)} boxes, pixor detect {len(expected)}")
            for a, b in zip(got, expected):
                if a != b:
                    print(f"  first difference: C {a} against {b}")
                    break
    for frame in from_c:
        problems += 1
        print(f"{frame}: FAIL: boxes from C for a frame pixor detect has no output for")
    sys.exit(1 if problems else 0)


if __name__ == "__main__":
    main()
