#!/usr/bin/env python3
"""Checks self-contained PIXOR exports (`pixor export --with-preprocess --with-decode`) in
other runtimes, stage by stage, against independent references.

Each model must pass onnx's full checker (shape inference included). For each model
(both stages inside) and each `.bin` frame, in each runtime named
(tools/pixor_runtimes adapters), the graph runs on the points read straight from the
file, with its inner BEV tensor and its `cls`/`reg` maps exposed, and:

* bev: equal bit for bit to tools/voxelize_reference.py, and, with --dump DIR, to the
  runtime's own voxelizer (`<frame>.bev.npy` of `pixor detect --dump DIR`). A runtime
  without float64 (its adapter's FLOAT64 = False: OpenVINO's CPU plugin) computes the
  reflectance sums in float32: there the mean-reflectance channel is held to
  MEAN_ULPS_FLOAT32_RUNTIME units in the last place, the occupancy channels still bit
  for bit.
* scores, boxes: equal to a float64 numpy decoder applied to the same run's maps
  (scores bit for bit, boxes within DECODE_TOL metres / radians), and, with
  --candidates DIR, the rows above the model's score threshold equal to the runtime's
  decoder's (`<frame>.candidates.npy` of `pixor detect --backend ort --dump DIR`, run on
  onnxruntime's maps: checked for runtime onnxruntime only), after checking that the
  numpy decoder reproduces those candidates from the dumped maps.

Prints one line per frame and runtime, then `OK` or the failures; exit status 1 on any.
"""

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import pixor_runtimes  # noqa: E402
import voxelize_reference  # noqa: E402

# Metres for x, y, w, l and radians for yaw: the graph decodes in float32.
DECODE_TOL = 1e-5
# The numpy decoder against the runtime's (both float64).
DECODER_AGREEMENT = 1e-9
# Mean reflectance in a runtime without float64: sums in float32, then the division.
MEAN_ULPS_FLOAT32_RUNTIME = 32


def decode_reference(config, cls, reg, k):
    """The runtime's decoder in float64 numpy: the k best cells, ties by cell index."""
    (_, _, height, width) = cls.shape
    scores = cls.reshape(-1)
    order = np.argsort(-scores, kind="stable")[:k]
    values = reg.reshape(6, -1)[:, order].astype(np.float64)
    values = values * np.array(config["target_std"], np.float32).astype(np.float64)[:, None]
    values = values + np.array(config["target_mean"], np.float32).astype(np.float64)[:, None]
    cell = np.float64(np.float32(config["resolution"]["xy"])) * config["output_stride"]
    offset = 0.5 * cell if config["cell_anchor"] == "center" else 0.0
    x0 = np.float64(np.float32(config["roi"]["x"][0])) + offset
    y0 = np.float64(np.float32(config["roi"]["y"][0])) + offset
    rows, cols = order // width, order % width
    boxes = np.stack(
        [
            x0 + cols * cell + values[2],
            y0 + rows * cell + values[3],
            np.arctan2(values[1], values[0]),
            np.exp(values[4]),
            np.exp(values[5]),
        ],
        axis=1,
    )
    return scores[order], boxes


def box_error(a, b):
    """Largest difference of two (K, 5) box arrays, yaw compared around the circle."""
    if len(a) == 0:
        return 0.0
    d = np.abs(a.astype(np.float64) - b.astype(np.float64))
    yaw = d[:, 2] % (2 * math.pi)
    d[:, 2] = np.minimum(yaw, 2 * math.pi - yaw)
    return float(d.max())


def ulps(a, b):
    """Units in the last place between two float32 arrays of finite values."""
    ia = a.view(np.int32).astype(np.int64)
    ib = b.view(np.int32).astype(np.int64)
    ia = np.where(ia < 0, -(ia & 0x7FFFFFFF), ia)
    ib = np.where(ib < 0, -(ib & 0x7FFFFFFF), ib)
    return int(np.abs(ia - ib).max()) if a.size else 0


def check_bev(float64, bev, expected):
    """(problems, note) comparing a graph's BEV tensor with the expected one."""
    if bev.shape != expected.shape:
        return [f"bev shape {bev.shape}, expected {expected.shape}"], ""
    occupancy_diff = int((bev[:, :-1].view(np.uint32) != expected[:, :-1].view(np.uint32)).sum())
    mean_diff = int((bev[:, -1].view(np.uint32) != expected[:, -1].view(np.uint32)).sum())
    problems = []
    if occupancy_diff:
        problems.append(f"{occupancy_diff} occupancy value(s) differ")
    note = ""
    if mean_diff:
        worst = ulps(bev[:, -1], expected[:, -1])
        note = f"mean reflectance: {mean_diff} value(s) within {worst} ulp"
        if float64 or worst > MEAN_ULPS_FLOAT32_RUNTIME:
            problems.append(f"{mean_diff} mean-reflectance value(s) differ, by up to {worst} ulp")
    return problems, note


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--model", action="append", required=True, help="a self-contained export (repeatable)")
    parser.add_argument("--runtime", action="append", required=True, help="an adapter's name (repeatable)")
    parser.add_argument("--adapters", type=Path, help="a folder of further adapters, <runtime>.py each")
    parser.add_argument("--dump", type=Path, action="append", default=[], help="pixor detect --dump folder, one per --model, '-' for none")
    parser.add_argument("--candidates", type=Path, action="append", default=[], help="pixor detect --backend ort --dump folder, one per --model, '-' for none")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("bins", nargs="+", type=Path)
    args = parser.parse_args()
    if args.adapters is not None:
        pixor_runtimes.add_adapters(args.adapters)
    for flag, dirs in (("--dump", args.dump), ("--candidates", args.candidates)):
        if dirs and len(dirs) != len(args.model):
            parser.error(f"{flag} must be given once per --model")

    failures = []
    for m, model_path in enumerate(args.model):
        model = Path(model_path).read_bytes()
        import onnx

        try:
            onnx.checker.check_model(onnx.load_from_string(model), full_check=True)
        except onnx.checker.ValidationError as e:
            print(f"FAILED: {model_path}: onnx checker: {' '.join(str(e).split())}")
            return 1
        config, stages = pixor_runtimes.metadata(model)
        if stages != ["preprocess", "network", "decode"]:
            parser.error(f"{model_path}: stages {stages}; export it with --with-preprocess --with-decode")
        grid = voxelize_reference.Grid(config)
        k = min(config["pre_nms_top_k"], (grid.ny // config["output_stride"]) * (grid.nx // config["output_stride"]))
        threshold = np.float32(config["score_threshold"])
        exposed = pixor_runtimes.expose(model, ["bev", "cls", "reg"])
        dump = args.dump[m] if args.dump and str(args.dump[m]) != "-" else None
        candidates = args.candidates[m] if args.candidates and str(args.candidates[m]) != "-" else None
        for runtime in args.runtime:
            module = pixor_runtimes.adapter(runtime)
            float64 = pixor_runtimes.computes_float64(module)
            run = module.open_model(exposed, args.threads)
            for path in args.bins:
                frame = path.stem
                points = voxelize_reference.read_bin(path)
                out = run({"points": points})
                expected, _ = grid.voxelize(points)
                problems, note = check_bev(float64, out["bev"], expected)
                if dump is not None:
                    ours = np.load(dump / f"{frame}.bev.npy")
                    if ours.tobytes() != expected.tobytes():
                        problems.append("the runtime's voxelizer differs from voxelize_reference.py")
                    if float64 and out["bev"].tobytes() != ours.tobytes():
                        problems.append("bev differs from the runtime's voxelizer")
                ref_scores, ref_boxes = decode_reference(config, out["cls"], out["reg"], k)
                if out["scores"].shape != (k,) or out["boxes"].shape != (k, 5):
                    problems.append(f"scores {out['scores'].shape} / boxes {out['boxes'].shape}, expected ({k},) / ({k}, 5)")
                else:
                    if out["scores"].tobytes() != ref_scores.tobytes():
                        problems.append("scores differ from the top-k of the run's cls map")
                    err = box_error(out["boxes"], ref_boxes)
                    if not err <= DECODE_TOL:
                        problems.append(f"boxes differ from the float64 decoder of the run's maps by {err:.3g}")
                if candidates is not None and runtime == "onnxruntime":
                    theirs = np.load(candidates / f"{frame}.candidates.npy")
                    cls = np.load(candidates / f"{frame}.cls.npy")
                    reg = np.load(candidates / f"{frame}.reg.npy")
                    s, b = decode_reference(config, cls, reg, k)
                    above = s > threshold
                    finite = np.isfinite(b).all(axis=1)
                    rows = above & finite
                    if len(theirs) != rows.sum() or box_error(b[rows], theirs[:, 1:]) > DECODER_AGREEMENT:
                        problems.append("the numpy decoder does not reproduce the runtime decoder's candidates")
                    graph_rows = (out["scores"] > threshold) & np.isfinite(out["boxes"]).all(axis=1)
                    mine = np.concatenate([out["scores"][graph_rows, None], out["boxes"][graph_rows]], axis=1)
                    if mine.shape != theirs.shape:
                        problems.append(f"{len(mine)} candidates above the threshold, the runtime's decoder has {len(theirs)}")
                    elif (mine[:, 0].astype(np.float32) != theirs[:, 0].astype(np.float32)).any():
                        problems.append("candidate scores differ from the runtime decoder's")
                    elif box_error(mine[:, 1:], theirs[:, 1:]) > DECODE_TOL:
                        problems.append(f"candidate boxes differ from the runtime decoder's by {box_error(mine[:, 1:], theirs[:, 1:]):.3g}")
                above = int((out["scores"] > threshold).sum())
                status = "ok" if not problems else "FAIL " + "; ".join(problems)
                extra = f" ({note})" if note else ""
                print(f"{config['profile']} {runtime} {frame}: points={len(points)} above_threshold={above} {status}{extra}")
                if problems:
                    failures.append(f"{model_path} {runtime} {frame}")
    if failures:
        print(f"FAILED: {len(failures)}: {', '.join(failures)}")
        return 1
    print("OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
