"""Cars from a self-contained PIXOR model with nothing but onnxruntime and shapely.

    pixor export --from-model models/pixor-sim.onnx --with-preprocess --with-decode --out m.onnx
    python examples/python/self_contained.py m.onnx OUT_DIR FRAME.bin...

The graph turns a sweep's points into the best cells' scores and boxes; what is left is
the score threshold and oriented NMS, which ONNX has no operator for. Writes
OUT_DIR/<frame>.json as `pixor detect` does.
"""

import json
import sys
from pathlib import Path

import numpy as np
import onnx
import onnxruntime
from shapely.geometry import Polygon


def polygon(x, y, yaw, w, l):
    """The box's corners: l along the heading yaw, w across it."""
    c, s = np.cos(yaw), np.sin(yaw)
    corners = [(l / 2, w / 2), (-l / 2, w / 2), (-l / 2, -w / 2), (l / 2, -w / 2)]
    return Polygon([(x + c * u - s * v, y + s * u + c * v) for u, v in corners])


def detect(session, config, points):
    scores, boxes = session.run(["scores", "boxes"], {"points": points})
    # Rows come best first; a box that is not finite is no detection.
    keep = (scores > config["score_threshold"]) & np.isfinite(boxes).all(axis=1)
    kept = []
    for score, box in zip(scores[keep], boxes[keep].astype(np.float64)):
        p = polygon(*box)
        if all(p.intersection(q).area / p.union(q).area <= config["nms_iou"] for q, _, _ in kept):
            kept.append((p, box, score))
    fields = ("x", "y", "yaw", "w", "l")
    return [dict(zip(fields, map(float, box)), score=float(score)) for _, box, score in kept]


def main():
    model, out, frames = sys.argv[1], Path(sys.argv[2]), sys.argv[3:]
    meta = {p.key: p.value for p in onnx.load(model, load_external_data=False).metadata_props}
    config = json.loads(meta["pixor.config"])
    session = onnxruntime.InferenceSession(model, providers=["CPUExecutionProvider"])
    out.mkdir(parents=True, exist_ok=True)
    for frame in frames:
        points = np.fromfile(frame, dtype="<f4").reshape(-1, 4)
        detections = detect(session, config, points)
        (out / f"{Path(frame).stem}.json").write_text(json.dumps(detections, indent=2))
        print(f"{frame}: {len(detections)} car(s)")


if __name__ == "__main__":
    main()
