#!/usr/bin/env python3
"""Independent reference check of an exported PIXOR model.

Runs onnx's full checker on the model, reads its `pixor.config` metadata, runs it in
onnxruntime on a given input, and compares onnxruntime's outputs with another
runtime's (e.g. tract's, written by the Rust tests as .npy). Prints one JSON report;
exits 1 when the checker fails, the metadata is incomplete or a comparison is out of
tolerance.

Tolerance: |ours - ort| <= ATOL + RTOL * max|ort| over each output (float32 networks
of ~60 layers accumulate rounding differences relative to the output's scale).
"""
import argparse
import json
import sys

import numpy as np
import onnx
import onnxruntime as ort

RTOL = 1e-4
ATOL = 1e-5
REQUIRED_CONFIG_KEYS = [
    "profile", "roi", "resolution", "channels", "output_stride", "target_mean", "target_std",
    "cell_anchor", "yaw_convention", "score_threshold", "nms_iou", "pre_nms_top_k",
]


def declared_shape(value_info):
    return [d.dim_value if d.HasField("dim_value") else None for d in value_info.type.tensor_type.shape.dim]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model")
    ap.add_argument("--input", help="bev input .npy (float32, the model's input shape)")
    ap.add_argument("--compare", action="append", default=[], metavar="OUTPUT=FILE.npy",
                    help="another runtime's value of an output, to compare with onnxruntime's")
    ap.add_argument("--write-outputs", metavar="PREFIX", help="save onnxruntime's outputs as PREFIX<name>.npy")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()

    report = {"model": args.model, "ok": True, "problems": []}

    def problem(msg):
        report["ok"] = False
        report["problems"].append(msg)

    model = onnx.load(args.model)
    try:
        onnx.checker.check_model(model, full_check=True)
        report["checker"] = "passed"
    except Exception as e:  # the checker raises several types
        report["checker"] = "failed"
        problem(f"onnx.checker: {e}")
    report["ir_version"] = model.ir_version
    report["opset"] = {o.domain or "ai.onnx": o.version for o in model.opset_import}
    report["ops"] = sorted({n.op_type for n in model.graph.node})
    meta = {p.key: p.value for p in model.metadata_props}
    if "pixor.config" not in meta:
        problem("no pixor.config metadata")
        config = {}
    else:
        config = json.loads(meta["pixor.config"])
        missing = [k for k in REQUIRED_CONFIG_KEYS if k not in config]
        if missing:
            problem(f"pixor.config lacks {missing}")
    report["inputs"] = {i.name: declared_shape(i) for i in model.graph.input}
    report["outputs"] = {o.name: declared_shape(o) for o in model.graph.output}

    if args.input:
        bev = np.load(args.input)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = args.threads
        sess = ort.InferenceSession(args.model, sess_options=opts, providers=["CPUExecutionProvider"])
        names = [o.name for o in sess.get_outputs()]
        values = dict(zip(names, sess.run(names, {sess.get_inputs()[0].name: bev})))
        for name, v in values.items():
            if list(v.shape) != report["outputs"].get(name):
                problem(f"output {name}: onnxruntime gives {list(v.shape)}, declared {report['outputs'].get(name)}")
            if args.write_outputs:
                np.save(f"{args.write_outputs}{name}.npy", v)
        report["comparisons"] = {}
        for spec in args.compare:
            name, path = spec.split("=", 1)
            ours = np.load(path)
            ref = values[name]
            if ours.shape != ref.shape:
                problem(f"{name}: shape {ours.shape} vs onnxruntime {ref.shape}")
                continue
            diff = np.abs(ours.astype(np.float64) - ref.astype(np.float64))
            scale = float(np.max(np.abs(ref)))
            tol = ATOL + RTOL * scale
            max_abs = float(diff.max())
            max_rel = float((diff / np.maximum(np.abs(ref), 1e-6)).max())
            report["comparisons"][name] = {"max_abs": max_abs, "max_rel": max_rel, "scale": scale, "tolerance": tol}
            if not np.isfinite(ours).all():
                problem(f"{name}: non-finite values")
            if max_abs > tol:
                problem(f"{name}: max |diff| {max_abs:.3g} exceeds {tol:.3g} (ATOL {ATOL} + RTOL {RTOL} x scale {scale:.3g})")
    print(json.dumps(report, indent=1))
    return 0 if report["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
