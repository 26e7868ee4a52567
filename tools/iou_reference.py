"""Reference for pixor-geometry's oriented BEV box IoU (crates/pixor-geometry/src/iou.rs).

A box is (x, y, yaw, w, l): centre, heading counter-clockwise from +x, width across
and length along the heading. Its four corners are computed in numpy float64,
counter-clockwise from front-left, and become a shapely Polygon; the IoU of a pair
is intersection.area / union.area, computed by shapely (GEOS).

Rules shared with the Rust side, where shapely has no answer of its own:
  * a box with a non-finite field or a negative size overlaps nothing (IoU 0);
  * a pair whose union has no area (both boxes degenerate) has IoU 0.

Input: a CSV (comma-separated, '#' comments) or .npy of shape (N, 10), one pair per
row: ax, ay, ayaw, aw, al, bx, by, byaw, bw, bl.
Output: one IoU per pair and line, printed with repr (round-trips float64), to
--output or stdout.
"""

import argparse
import sys

import numpy as np
import shapely
from shapely.geometry import Polygon

BOX_FIELDS = 5


def box_corners(boxes: np.ndarray) -> np.ndarray:
    """(N, 5) boxes -> (N, 4, 2) corners, counter-clockwise from front-left."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, BOX_FIELDS)
    x, y, yaw, w, l = (boxes[:, k] for k in range(BOX_FIELDS))
    local = np.array([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]])
    along = local[None, :, 0] * l[:, None]
    across = local[None, :, 1] * w[:, None]
    cos, sin = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    corner_x = x[:, None] + along * cos - across * sin
    corner_y = y[:, None] + along * sin + across * cos
    return np.stack([corner_x, corner_y], axis=-1)


def valid_boxes(boxes: np.ndarray) -> np.ndarray:
    """Every field finite and both sizes non-negative."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, BOX_FIELDS)
    return np.isfinite(boxes).all(axis=1) & (boxes[:, 3] >= 0) & (boxes[:, 4] >= 0)


def box_polygons(boxes: np.ndarray) -> np.ndarray:
    """An object array of shapely Polygons, None where a box is invalid."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, BOX_FIELDS)
    corners = box_corners(boxes)
    valid = valid_boxes(boxes)
    polygons = np.empty(len(boxes), dtype=object)
    for i in range(len(boxes)):
        polygons[i] = Polygon(corners[i]) if valid[i] else None
    return polygons


def pair_iou(pairs: np.ndarray) -> np.ndarray:
    """(N, 10) pairs -> (N,) IoU, intersection.area / union.area of each pair."""
    pairs = np.asarray(pairs, dtype=np.float64).reshape(-1, 2 * BOX_FIELDS)
    first = box_polygons(pairs[:, :BOX_FIELDS])
    second = box_polygons(pairs[:, BOX_FIELDS:])
    result = np.zeros(len(pairs))
    present = np.array([a is not None and b is not None for a, b in zip(first, second)], dtype=bool)
    if present.any():
        inter = shapely.area(shapely.intersection(first[present], second[present]))
        union = shapely.area(shapely.union(first[present], second[present]))
        with np.errstate(divide="ignore", invalid="ignore"):
            result[present] = np.where(union > 0, inter / union, 0.0)
    return result


def load_rows(path: str, columns: int) -> np.ndarray:
    """A (N, columns) float64 array from a .npy or CSV file."""
    if path.endswith(".npy"):
        rows = np.load(path)
    else:
        rows = np.loadtxt(path, delimiter=",", comments="#", ndmin=2, dtype=np.float64)
    rows = np.asarray(rows, dtype=np.float64)
    if rows.size == 0:
        return rows.reshape(0, columns)
    if rows.ndim != 2 or rows.shape[1] != columns:
        raise SystemExit(f"{path}: expected shape (N, {columns}), got {rows.shape}")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("pairs", help="CSV or .npy of box pairs, (N, 10)")
    parser.add_argument("--output", default="-", help="where to write the IoUs (default stdout)")
    args = parser.parse_args()
    ious = pair_iou(load_rows(args.pairs, 2 * BOX_FIELDS))
    text = "".join(f"{v!r}\n" for v in ious.tolist())
    if args.output == "-":
        sys.stdout.write(text)
    else:
        with open(args.output, "w") as out:
            out.write(text)


if __name__ == "__main__":
    main()
