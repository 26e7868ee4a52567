"""Reference for pixor-geometry's greedy NMS (crates/pixor-geometry/src/nms.rs).

Contract: candidates with a NaN score are dropped; the rest are visited by
descending score, equal scores by ascending index; a candidate is kept unless its
IoU with an already kept box is strictly greater than the threshold (equal keeps).
The kept indices are returned in the order they were kept. Boxes are the shapely
polygons of iou_reference.py (same corners, same rule that an invalid box overlaps
nothing); IoU is shapely's intersection area over area(a) + area(b) - intersection,
as a shapely-based NMS usually computes it, with IoU 0 where that union is 0.

Importable: greedy_nms(boxes (N, 5), scores (N,), threshold) -> list[int].

CLI input: a CSV ('#' comments) or .npy of shape (N, 6): x, y, yaw, w, l, score;
scores are read as float32, as the detector produces them. One output line per
--threshold, in the order given: the kept indices separated by spaces.
"""

import argparse
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import shapely  # noqa: E402
from iou_reference import BOX_FIELDS, box_polygons, load_rows  # noqa: E402


def iou_with_kept(candidate, candidate_area: float, kept: np.ndarray, kept_areas: np.ndarray) -> np.ndarray:
    """IoU of one polygon (or None) with each kept polygon (or None)."""
    result = np.zeros(len(kept))
    present = np.array([p is not None for p in kept], dtype=bool)
    if candidate is None or not present.any():
        return result
    inter = shapely.area(shapely.intersection(candidate, kept[present]))
    union = candidate_area + kept_areas[present] - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        result[present] = np.where(union > 0, inter / union, 0.0)
    return result


def greedy_nms(boxes: np.ndarray, scores: np.ndarray, threshold: float) -> list[int]:
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, BOX_FIELDS)
    scores = np.asarray(scores).reshape(-1)
    if len(boxes) != len(scores):
        raise ValueError(f"greedy_nms: {len(boxes)} boxes but {len(scores)} scores")
    if math.isnan(threshold):
        raise ValueError("greedy_nms: the IoU threshold is NaN")
    index = np.flatnonzero(~np.isnan(scores))
    # lexsort: the last key is the primary one; -0.0 and 0.0 compare equal.
    order = index[np.lexsort((index, -scores[index]))]
    polygons = box_polygons(boxes)
    areas = np.array([0.0 if p is None else p.area for p in polygons])
    kept: list[int] = []
    kept_polygons = np.empty(len(order), dtype=object)
    kept_areas = np.zeros(len(order))
    for candidate in order.tolist():
        ious = iou_with_kept(polygons[candidate], areas[candidate], kept_polygons[: len(kept)], kept_areas[: len(kept)])
        if not (ious > threshold).any():
            kept_polygons[len(kept)] = polygons[candidate]
            kept_areas[len(kept)] = areas[candidate]
            kept.append(candidate)
    return kept


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("candidates", help="CSV or .npy of x, y, yaw, w, l, score rows, (N, 6)")
    parser.add_argument("--threshold", type=float, action="append", required=True,
                        help="IoU threshold; repeat for several runs over the same candidates")
    args = parser.parse_args()
    rows = load_rows(args.candidates, BOX_FIELDS + 1)
    boxes, scores = rows[:, :BOX_FIELDS], rows[:, BOX_FIELDS].astype(np.float32)
    for threshold in args.threshold:
        print(" ".join(str(i) for i in greedy_nms(boxes, scores, threshold)))


if __name__ == "__main__":
    main()
