#!/usr/bin/env python3
"""Checks of the training tool's augmentation (numpy only; run by a cargo test in CI's venv).

Points and boxes are moved by the same rigid motion: every point inside a box before the
augmentation is inside the moved box after it, and `inverse_xy` undoes the motion."""

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from pixor_train.frames import Augmentation  # noqa: E402
from pixor_train.targets import Encoder  # noqa: E402

# float32 points moved in float64 and stored as float32: ~4e-6 m at 70 m.
POSITION_TOLERANCE = 1e-5


def main():
    rng = np.random.default_rng(7)
    failures = 0
    for trial in range(200):
        box = (rng.uniform(0, 70), rng.uniform(-40, 40), rng.uniform(-math.pi, math.pi), rng.uniform(1.4, 1.9), rng.uniform(3.2, 4.9))
        # Points inside the box, shrunk a little so float32 rounding cannot move one out.
        u, v = rng.uniform(-0.49, 0.49, 500) * box[4], rng.uniform(-0.49, 0.49, 500) * box[3]
        c, s = math.cos(box[2]), math.sin(box[2])
        pts = np.zeros((500, 4), dtype=np.float32)
        pts[:, 0], pts[:, 1] = box[0] + u * c - v * s, box[1] + u * s + v * c
        aug = Augmentation.random(rng, 5.0)
        moved, moved_box = aug.points(pts), aug.box(box)
        if not Encoder.covers(moved_box, moved[:, 0].astype(np.float64), moved[:, 1].astype(np.float64)).all():
            print(f"trial {trial}: points left the box under flip={aug.flip} angle={aug.angle}")
            failures += 1
        back_x, back_y = aug.inverse_xy(moved[:, 0].astype(np.float64), moved[:, 1].astype(np.float64))
        error = max(np.abs(back_x - pts[:, 0]).max(), np.abs(back_y - pts[:, 1]).max())
        if error > POSITION_TOLERANCE:
            print(f"trial {trial}: inverse_xy is off by {error} m")
            failures += 1
    if failures:
        raise SystemExit(f"self_test.py: {failures} failures")
    print("augmentation ok")


if __name__ == "__main__":
    main()
