"""Writes the KITTI-metric fixture sets of crates/pixor-eval/tests/devkit/ (labels, calib,
predictions): simulated scenes and hand-made ones, all ours to commit.

    python3 make_fixtures.py --sim SIM_DIR --out crates/pixor-eval/tests/devkit

SIM_DIR is a `pixor simulate` folder with the default model's KITTI detections in
SIM_DIR/pred (make_fixtures.sh makes it). Deterministic: the same SIM_DIR gives the same
files. Sets (each a folder with label_2/, calib/ and one or more prediction folders,
pred/ or pred-*/):

- sim: 40 simulated frames; pred-model: the default model's detections, as they are;
  pred-noisy: jittered copies of Cars and Vans (IoUs on both sides of 0.7), misses,
  duplicates, strays, other classes and boxes too short for a difficulty, with scores on
  a 0.05 grid (many ties).
- few: four frames, six cars (one empty label file, one empty prediction file): fewer
  counted ground truths than the devkit's 41 recall samples.
- boundaries: every difficulty limit met exactly and missed by a little (height 25/40 px,
  occlusion, truncation) for ground truths and detection heights, Van/Truck/Pedestrian/
  DontCare labels, non-Car detections, and an Easy level with no ground truth.
- no-easy: every Car partly occluded, so Easy counts no ground truth (the devkit
  prints 0 there; `pixor eval` says none).
- ties: two score levels shared by true and false positives.
"""

import argparse
import math
import os
import random
import shutil

FOCAL, CU, CV = 721.5377, 609.5593, 172.854
GROUND_Y = 1.65


def label_line(kind, trunc, occ, box2d, h, w, l, x, y, z, ry, score=None):
    alpha = ry - math.atan2(x, z)
    fields = [kind, f"{trunc:.2f}", str(occ), f"{alpha:.4f}"]
    fields += [f"{v:.4f}" for v in box2d]
    fields += [f"{v:.4f}" for v in (h, w, l, x, y, z, ry)]
    if score is not None:
        fields.append(f"{score:.6f}")
    return " ".join(fields)


def image_box(x, z, h, w, l, height=None):
    """A plausible image box of a car at (x, z); `height` forces its pixel height."""
    half = FOCAL * 0.5 * max(w, l) / z
    u = FOCAL * x / z + CU
    bottom = FOCAL * GROUND_Y / z + CV
    top = bottom - (FOCAL * h / z if height is None else height)
    return (u - half, top, u + half, bottom)


class Car:
    def __init__(self, x, z, ry, h=1.5, w=1.7, l=4.0):
        self.x, self.z, self.ry, self.h, self.w, self.l = x, z, ry, h, w, l

    def gt(self, kind="Car", trunc=0.0, occ=0, height=None):
        return label_line(kind, trunc, occ, image_box(self.x, self.z, self.h, self.w, self.l, height),
                          self.h, self.w, self.l, self.x, GROUND_Y, self.z, self.ry)

    def det(self, score, kind="Car", dx=0.0, dz=0.0, dry=0.0, scale=1.0, height=None):
        x, z, ry = self.x + dx, self.z + dz, self.ry + dry
        w, l = self.w * scale, self.l * scale
        return label_line(kind, -1, -1, image_box(x, z, self.h, w, l, height),
                          self.h, w, l, x, GROUND_Y, z, ry, score)


def write_set(out, name, frames, calib_text, **more_predictions):
    """frames: list of (labels, predictions), each a list of lines, written to label_2/
    and pred/; more_predictions: pred_<name> = per-frame lists, written to pred-<name>/."""
    root = os.path.join(out, name)
    shutil.rmtree(root, ignore_errors=True)
    folders = {"label_2": [f[0] for f in frames]}
    if any(f[1] is not None for f in frames):
        folders["pred"] = [f[1] for f in frames]
    for key, preds in more_predictions.items():
        folders[key.replace("_", "-")] = preds
    for sub, per_frame in list(folders.items()) + [("calib", [None] * len(frames))]:
        os.makedirs(os.path.join(root, sub))
        for i, lines in enumerate(per_frame):
            with open(os.path.join(root, sub, f"{i:06d}.txt"), "w") as f:
                f.write(calib_text if lines is None else "".join(line + "\n" for line in lines))


def parse(line):
    p = line.split()
    return p[0], [float(v) for v in p[1:]]


def sim_noisy(sim, rng):
    frames = []
    for stem in sorted(os.listdir(os.path.join(sim, "label_2"))):
        labels = open(os.path.join(sim, "label_2", stem)).read().splitlines()
        preds = []
        for line in labels:
            kind, v = parse(line)
            if kind not in ("Car", "Van"):
                continue
            car = Car(v[10], v[12], v[13], v[7], v[8], v[9])
            copies = 0 if rng.random() < 0.2 else (2 if rng.random() < 0.2 else 1)
            for _ in range(copies):
                score = round(rng.random() * 20) / 20
                det_kind = "Car" if rng.random() < 0.92 else rng.choice(["Van", "Pedestrian"])
                height = 20.0 if rng.random() < 0.05 else None
                preds.append(car.det(score, det_kind, rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3),
                                     rng.uniform(-0.1, 0.1), rng.uniform(0.95, 1.05), height))
        for _ in range(rng.randrange(0, 4)):
            stray = Car(rng.uniform(-15, 15), rng.uniform(5, 60), rng.uniform(-math.pi, math.pi))
            preds.append(stray.det(round(rng.random() * 20) / 20))
        rng.shuffle(preds)
        frames.append((labels, preds))
    return frames


def few():
    a, b, c = Car(-3.0, 12.0, -1.5), Car(2.5, 18.0, -1.6), Car(-4.0, 25.0, 0.1)
    d, e, f = Car(3.0, 10.0, -1.55), Car(-2.0, 30.0, -1.5), Car(4.0, 22.0, 1.5)
    return [
        ([a.gt(), b.gt(occ=1)], [a.det(0.9, dx=0.1), b.det(0.6, dz=0.2), Car(6.0, 40.0, 0.0).det(0.8)]),
        ([], [Car(1.0, 20.0, 0.0).det(0.7)]),
        ([c.gt(), d.gt(), e.gt(occ=2)], []),
        ([f.gt()], [f.det(0.6, dry=0.05), f.det(0.5, dx=0.3)]),
    ]


def boundaries(rng):
    frames = []
    limits = [  # (trunc, occ, forced height) around every difficulty's limits
        (0.15, 0, 40.0), (0.16, 0, 40.0), (0.0, 0, 39.99), (0.3, 1, 25.0), (0.31, 1, 30.0),
        (0.0, 1, 24.99), (0.5, 2, 25.0), (0.51, 2, 30.0), (0.0, 3, 50.0), (0.0, 2, 26.0),
    ]
    for i in range(24):
        labels, preds = [], []
        for j, (trunc, occ, height) in enumerate(limits):
            car = Car(-12.0 + 2.6 * j, 8.0 + 2.0 * j + 0.3 * i, rng.uniform(-math.pi, math.pi))
            labels.append(car.gt(trunc=trunc, occ=occ, height=height))
            r = rng.random()
            if r < 0.75:
                det_height = rng.choice([None, None, 24.99, 25.5, 39.9, 40.0])
                preds.append(car.det(rng.random(), dx=rng.uniform(-0.3, 0.3), dz=rng.uniform(-0.3, 0.3),
                                     height=det_height))
        for kind in ("Van", "Truck", "Pedestrian"):
            other = Car(rng.uniform(-10, 10), rng.uniform(35, 60), rng.uniform(-3, 3))
            labels.append(other.gt(kind=kind))
            if rng.random() < 0.6:
                preds.append(other.det(rng.random(), kind=rng.choice(["Car", "Car", kind])))
        labels.append("DontCare -1 -1 -10 500.00 170.00 560.00 200.00 -1 -1 -1 -1000 -1000 -1000 -10")
        if rng.random() < 0.5:
            preds.append(Car(rng.uniform(-10, 10), rng.uniform(10, 50), 0.0).det(rng.random(), kind="Cyclist"))
        frames.append((labels, preds))
    return frames


def no_easy(rng):
    """Every Car partly occluded: Easy has no counted ground truth."""
    frames = []
    for i in range(6):
        cars = [Car(rng.uniform(-10, 10), rng.uniform(8, 40), rng.uniform(-3, 3)) for _ in range(4)]
        labels = [c.gt(occ=1) for c in cars]
        preds = [c.det(rng.random(), dx=rng.uniform(-0.2, 0.2)) for c in cars[:3]]
        frames.append((labels, preds))
    return frames


def ties(rng):
    frames = []
    for i in range(20):
        cars = [Car(-8.0 + 5.0 * j, 10.0 + 3.0 * j + i * 0.5, rng.uniform(-3, 3)) for j in range(3)]
        labels = [c.gt() for c in cars]
        preds = []
        for c in cars:
            if rng.random() < 0.8:
                preds.append(c.det(rng.choice([0.5, 0.8]), dx=rng.uniform(-0.2, 0.2)))
        for _ in range(rng.randrange(0, 3)):
            preds.append(Car(rng.uniform(-10, 10), rng.uniform(10, 50), 0.0).det(rng.choice([0.5, 0.8])))
        frames.append((labels, preds))
    return frames


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sim", required=True)
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    rng = random.Random(20261220)
    calib_text = open(os.path.join(args.sim, "calib", "000000.txt")).read()
    sim_frames = []
    for stem in sorted(os.listdir(os.path.join(args.sim, "label_2"))):
        labels = open(os.path.join(args.sim, "label_2", stem)).read().splitlines()
        pred_path = os.path.join(args.sim, "pred", stem)
        preds = open(pred_path).read().splitlines() if os.path.exists(pred_path) else []
        sim_frames.append((labels, preds))
    noisy = sim_noisy(args.sim, rng)
    write_set(args.out, "sim", [(labels, None) for labels, _ in sim_frames], calib_text,
              pred_model=[p for _, p in sim_frames], pred_noisy=[p for _, p in noisy])
    write_set(args.out, "few", few(), calib_text)
    write_set(args.out, "boundaries", boundaries(rng), calib_text)
    write_set(args.out, "no-easy", no_easy(rng), calib_text)
    write_set(args.out, "ties", ties(rng), calib_text)


if __name__ == "__main__":
    main()
