"""Reference for pixor-eval (crates/pixor-eval): the paper's range AP and KITTI's BEV AP.

Written from the metric definitions (crates/pixor-eval/src/lib.rs) and the KITTI devkit's
evaluate_object.cpp, not from the Rust code. numpy only: oriented-box IoU is convex
polygon clipping (Sutherland-Hodgman) and the shoelace area.

Input: --pred DIR of KITTI result files (<frame>.txt, 16 fields, camera frame), --gt
DIR (label_2), --calib DIR, --image-sizes CSV. Output: JSON on stdout with
ap_by_iou {"0.50": {"0-30": ap|null, ...}, ...} and kitti_bev {"r11"|"r40": {"easy", ...}}.
"""

import argparse
import json
import math
import os

import numpy as np

ROI_X, ROI_Y = (0.0, 70.0), (-40.0, 40.0)
BINS = [("0-30", 0.0, 30.0), ("30-50", 30.0, 50.0), ("50-70", 50.0, 70.0), ("0-70", 0.0, 70.0)]
IOUS = [0.5 + 0.05 * k for k in range(10)]
IGNORED = {"van", "truck", "tram"}
DONTCARE_OVERLAP = 0.7
MIN_DEPTH = 1e-3
# name, min height, max occlusion, max truncation
DIFFICULTIES = [("easy", 40, 0, 0.15), ("moderate", 25, 1, 0.3), ("hard", 25, 2, 0.5)]
KITTI_OVERLAP = 0.7


def read_labels(path):
    labels = []
    with open(path) as f:
        for line in f:
            t = line.split()
            if not t:
                continue
            v = [float(x) for x in t[1:]]
            labels.append({"kind": t[0], "trunc": v[0], "occ": int(t[2]), "bbox": v[3:7], "h": v[7], "w": v[8],
                           "l": v[9], "loc": np.array(v[10:13]), "ry": v[13], "score": v[14] if len(v) > 14 else None})
    return labels


def read_calib(path):
    values = {}
    with open(path) as f:
        for line in f:
            if ":" in line:
                key, rest = line.split(":", 1)
                values[key.strip()] = np.array([float(x) for x in rest.split()])
    p2 = values["P2"].reshape(3, 4)
    r0 = values["R0_rect"].reshape(3, 3)
    tr = values["Tr_velo_to_cam"].reshape(3, 4)
    return p2, r0 @ tr[:, :3], r0 @ tr[:, 3]


def to_lidar(label, calib):
    """Box centre, yaw, w, l in the LiDAR frame (the convention of the data's NOTICE.md)."""
    _, rot, trans = calib
    bottom = np.linalg.solve(rot, label["loc"] - trans)
    centre = bottom + np.array([0.0, 0.0, label["h"] / 2.0])
    yaw = -label["ry"] - math.pi / 2.0
    return centre, (centre[0], centre[1], yaw, label["w"], label["l"])


def centre_in_image(centre, calib, size):
    p2, rot, trans = calib
    h = p2 @ np.append(rot @ centre + trans, 1.0)
    if h[2] <= MIN_DEPTH:
        return False
    u, v = h[0] / h[2], h[1] / h[2]
    return 0.0 <= u < size[0] and 0.0 <= v < size[1]


def corners(x, y, yaw, w, l):
    c, s = math.cos(yaw), math.sin(yaw)
    return [(x + a * c - b * s, y + a * s + b * c) for a, b in
            [(l / 2, w / 2), (-l / 2, w / 2), (-l / 2, -w / 2), (l / 2, -w / 2)]]


def area(poly):
    return 0.5 * sum(poly[i][0] * poly[(i + 1) % len(poly)][1] - poly[(i + 1) % len(poly)][0] * poly[i][1]
                     for i in range(len(poly))) if len(poly) >= 3 else 0.0


def clip(subject, clipper):
    """Sutherland-Hodgman: the part of convex `subject` inside convex ccw `clipper`."""
    out = subject
    for i in range(len(clipper)):
        a, b = clipper[i], clipper[(i + 1) % len(clipper)]
        inside = lambda p: (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= 0
        src, out = out, []
        for j in range(len(src)):
            p, q = src[j], src[(j + 1) % len(src)]
            if inside(q):
                if not inside(p):
                    out.append(cross(a, b, p, q))
                out.append(q)
            elif inside(p):
                out.append(cross(a, b, p, q))
        if not out:
            return []
    return out


def cross(a, b, p, q):
    """Intersection of segment pq with the line ab."""
    d1 = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
    d2 = (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0])
    t = d1 / (d1 - d2)
    return (p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]))


def iou(box_a, box_b):
    if min(box_a[3], box_a[4], box_b[3], box_b[4]) <= 0:
        return 0.0
    pa, pb = corners(*box_a), corners(*box_b)
    inter = abs(area(clip(pa, pb)))
    union = box_a[3] * box_a[4] + box_b[3] * box_b[4] - inter
    return inter / union if union > 0 else 0.0


def overlap_of_first(a, b):
    w, h = min(a[2], b[2]) - max(a[0], b[0]), min(a[3], b[3]) - max(a[1], b[1])
    return 0.0 if w <= 0 or h <= 0 else w * h / ((a[2] - a[0]) * (a[3] - a[1]))


def all_point_ap(outcomes, n_gt):
    if n_gt == 0:
        return None
    outcomes = sorted(outcomes, key=lambda o: -o[0])
    recall, precision, tp, fp = [], [], 0, 0
    for i, (score, hit) in enumerate(outcomes):
        tp, fp = tp + hit, fp + (not hit)
        if i + 1 == len(outcomes) or outcomes[i + 1][0] != score:
            recall.append(tp / n_gt)
            precision.append(tp / (tp + fp))
    ap, previous = 0.0, 0.0
    for i, r in enumerate(recall):
        ap += (r - previous) * max(precision[i:])
        previous = r
    return ap


def paper_metric(frames):
    result = {}
    for threshold in IOUS:
        row = {}
        for name, lo, hi in BINS:
            outcomes, n_gt = [], 0
            for f in frames:
                gts = []  # (box, counted here)
                for g in f["gt"]:
                    kind = g["kind"].lower()
                    if kind != "car" and kind not in IGNORED:
                        continue
                    centre, box = to_lidar(g, f["calib"])
                    counted = (kind == "car" and ROI_X[0] <= box[0] <= ROI_X[1] and ROI_Y[0] <= box[1] <= ROI_Y[1]
                               and centre_in_image(centre, f["calib"], f["size"])
                               and lo <= math.hypot(box[0], box[1]) < hi)
                    gts.append((box, counted))
                    n_gt += counted
                dontcare = [g["bbox"] for g in f["gt"] if g["kind"].lower() == "dontcare"]
                dets = []
                for d in f["pred"]:
                    centre, box = to_lidar(d, f["calib"])
                    if d["kind"].lower() != "car" or not (ROI_X[0] <= box[0] <= ROI_X[1] and ROI_Y[0] <= box[1] <= ROI_Y[1]):
                        continue
                    if centre_in_image(centre, f["calib"], f["size"]) and lo <= math.hypot(box[0], box[1]) < hi:
                        dets.append((d["score"], box, d["bbox"]))
                dets.sort(key=lambda t: -t[0])
                taken = [False] * len(gts)
                for score, box, bbox in dets:
                    overlaps = [iou(box, g[0]) for g in gts]
                    free = [k for k, g in enumerate(gts) if g[1] and not taken[k] and overlaps[k] > threshold]
                    if free:
                        taken[max(free, key=lambda k: overlaps[k])] = True
                        outcomes.append((score, True))
                    elif not any(not g[1] and overlaps[k] > threshold for k, g in enumerate(gts)) and \
                            not any(overlap_of_first(bbox, dc) > DONTCARE_OVERLAP for dc in dontcare):
                        outcomes.append((score, False))
            row[name] = all_point_ap(outcomes, n_gt)
        result["%.2f" % threshold] = row
    return result


def camera_box(label):
    """The devkit's ground polygon: (t1, t3) centre, R = [[c, s], [-s, c]] on (l, w) corners."""
    return (label["loc"][0], label["loc"][2], -label["ry"], label["w"], label["l"])


def kitti_clean(f, difficulty):
    _, min_h, max_occ, max_trunc = difficulty
    ignored_gt, n_gt = [], 0
    for g in f["gt"]:
        kind = g["kind"].lower()
        valid = 1 if kind == "car" else (0 if kind == "van" else -1)
        hard = g["occ"] > max_occ or g["trunc"] > max_trunc or (g["bbox"][3] - g["bbox"][1]) < min_h
        if valid == 1 and not hard:
            ignored_gt.append(0)
            n_gt += 1
        elif valid == 0 or (valid == 1 and hard):
            ignored_gt.append(1)
        else:
            ignored_gt.append(-1)
    ignored_det = []
    for d in f["pred"]:
        height = int(abs(d["bbox"][1] - d["bbox"][3]))
        ignored_det.append(1 if height < min_h else (0 if d["kind"].lower() == "car" else -1))
    return ignored_gt, ignored_det, n_gt


def kitti_statistics(f, ig, idet, overlaps, thresh):
    compute_fp = thresh is not None
    dets, gts = f["pred"], f["gt"]
    low = [compute_fp and d["score"] < thresh for d in dets]
    assigned = [False] * len(dets)
    tp = fp = 0
    scores = []
    for i in range(len(gts)):
        if ig[i] == -1:
            continue
        det_idx, valid, max_overlap, assigned_ignored = -1, -1e7, 0.0, False
        for j in range(len(dets)):
            if idet[j] == -1 or assigned[j] or low[j]:
                continue
            o = overlaps[j][i]
            if not compute_fp and o > KITTI_OVERLAP and dets[j]["score"] > valid:
                det_idx, valid = j, dets[j]["score"]
            elif compute_fp and o > KITTI_OVERLAP and (o > max_overlap or assigned_ignored) and idet[j] == 0:
                max_overlap, det_idx, valid, assigned_ignored = o, j, 1, False
            elif compute_fp and o > KITTI_OVERLAP and valid == -1e7 and idet[j] == 1:
                det_idx, valid, assigned_ignored = j, 1, True
        if valid == -1e7:
            continue
        if ig[i] == 1 or idet[det_idx] == 1:
            assigned[det_idx] = True
        else:
            tp += 1
            scores.append(dets[det_idx]["score"])
            assigned[det_idx] = True
    if compute_fp:
        fp = sum(1 for j in range(len(dets)) if not (assigned[j] or idet[j] != 0 or low[j]))
    return tp, fp, scores


N_SAMPLE_PTS = 41


def thresholds(scores, n_gt):
    """getThresholds: one score per recall sample, the true positive nearest to it."""
    scores = sorted(scores, reverse=True)
    out, current = [], 0.0
    for i, s in enumerate(scores):
        left = (i + 1) / n_gt
        last = i == len(scores) - 1
        right = left if last else (i + 2) / n_gt
        if (right - current) < (current - left) and not last:
            continue
        out.append(s)
        current += 1.0 / (N_SAMPLE_PTS - 1.0)
    return out


def kitti_metric(frames):
    """R11: every fourth of the 41 samples, over 11 (prclibo/kitti_eval); R40: 1..40 over 40."""
    overlaps = [[[iou(camera_box(d), camera_box(g)) for g in f["gt"]] for d in f["pred"]] for f in frames]
    result = {"r11": {}, "r40": {}}
    for difficulty in DIFFICULTIES:
        cleaned = [kitti_clean(f, difficulty) for f in frames]
        n_gt = sum(c[2] for c in cleaned)
        if n_gt == 0:
            result["r11"][difficulty[0]] = result["r40"][difficulty[0]] = None
            continue
        scores = [s for f, c, o in zip(frames, cleaned, overlaps) for s in kitti_statistics(f, c[0], c[1], o, None)[2]]
        ts = thresholds(scores, n_gt)[:N_SAMPLE_PTS]
        precision = [0.0] * N_SAMPLE_PTS
        for t, th in enumerate(ts):
            tp = fp = 0
            for f, c, o in zip(frames, cleaned, overlaps):
                a, b, _ = kitti_statistics(f, c[0], c[1], o, th)
                tp, fp = tp + a, fp + b
            precision[t] = tp / (tp + fp) if tp + fp else 0.0
        for t in range(len(ts)):
            precision[t] = max(precision[t:])
        result["r11"][difficulty[0]] = sum(precision[0::4]) / 11.0
        result["r40"][difficulty[0]] = sum(precision[1:]) / 40.0
    return result


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    for flag in ["--pred", "--gt", "--calib", "--image-sizes"]:
        parser.add_argument(flag, required=True)
    args = parser.parse_args()
    sizes = {}
    with open(args.image_sizes) as f:
        header = f.readline().strip().split(",")
        for line in f:
            row = dict(zip(header, line.strip().split(",")))
            sizes[row["frame"]] = (int(row["width"]), int(row["height"]))
    frames = []
    for name in sorted(n[:-4] for n in os.listdir(args.gt) if n.endswith(".txt")):
        pred_path = os.path.join(args.pred, name + ".txt")
        frames.append({"gt": read_labels(os.path.join(args.gt, name + ".txt")),
                       "pred": read_labels(pred_path) if os.path.exists(pred_path) else [],
                       "calib": read_calib(os.path.join(args.calib, name + ".txt")),
                       "size": sizes.get(name, (1242, 375))})
    print(json.dumps({"ap_by_iou": paper_metric(frames), "kitti_bev": kitti_metric(frames)}, indent=1))


if __name__ == "__main__":
    main()
