#!/usr/bin/env python3
"""OpenVINO's CPU time on an exported PIXOR network, beside onnxruntime's in the same run.

A further anchor for `pixor-bench network` (BENCHMARKS.md): both runtimes load the same
ONNX file and run the same BEV tensor (written by `pixor detect --dump`), alternating
run by run at each thread count; the medians, their spread and OpenVINO/onnxruntime are
printed, with the largest difference between the two runtimes' outputs.

    pixor detect --dump /tmp/dump ../shared/data/kitti/velodyne/000000.bin
    .venv/bin/pip install openvino
    .venv/bin/python tools/bench_openvino.py /tmp/paper.onnx /tmp/dump/000000.bev.npy

`--max-isa avx2` caps OpenVINO's kernels (oneDNN's ONEDNN_MAX_CPU_ISA, set before the
import) so that an AVX-512 host gives an AVX2 anchor for `pixor-bench network --kernels
avx2`; onnxruntime has no such cap and runs what the CPU has.
"""

import argparse
import os
import statistics
import sys
import time

import numpy as np


def parse_args():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", help="exported ONNX file")
    parser.add_argument("bev", help="the network's input as .npy (shape 1×C×H×W, float32)")
    parser.add_argument("--threads", default="1,2", help="thread counts, comma-separated")
    parser.add_argument("--runs", type=int, default=7, help="timed runs per runtime and thread count")
    parser.add_argument("--warmup", type=int, default=1, help="untimed runs first")
    parser.add_argument("--max-isa", choices=["avx2", "avx512_core"],
                        help="the widest instruction set OpenVINO may use (default: what the CPU has)")
    return parser.parse_args()


def onnxruntime_session(model, threads):
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    session = ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])
    name = session.get_inputs()[0].name
    outputs = [o.name for o in session.get_outputs()]
    return lambda x: dict(zip(outputs, session.run(outputs, {name: x})))


def openvino_session(model, threads):
    import openvino as ov

    core = ov.Core()
    compiled = core.compile_model(
        model,
        "CPU",
        {
            "INFERENCE_NUM_THREADS": threads,
            "PERFORMANCE_HINT": "LATENCY",
            "NUM_STREAMS": 1,
            # FP32 as the other runtimes: on CPUs with bf16 (AMX, AVX512_BF16) OpenVINO
            # would otherwise run in bf16, faster and to about 1e-2.
            "INFERENCE_PRECISION_HINT": "f32",
        },
    )
    request = compiled.create_infer_request()
    outputs = [o.get_any_name() for o in compiled.outputs]

    def run(x):
        result = request.infer([x])
        return {name: np.asarray(result[compiled.output(name)]) for name in outputs}

    return run


def main():
    args = parse_args()
    if args.max_isa:
        os.environ["ONEDNN_MAX_CPU_ISA"] = args.max_isa.upper()
    try:
        import openvino  # noqa: F401
    except ImportError:
        sys.exit("bench_openvino.py: openvino is not installed (pip install openvino)")
    x = np.load(args.bev)
    if x.dtype != np.float32 or x.ndim != 4:
        sys.exit(f"{args.bev}: expected a float32 array of 4 dimensions, got {x.dtype} {x.shape}")
    x = np.ascontiguousarray(x)
    cap = f"openvino capped at {args.max_isa}" if args.max_isa else "openvino"
    print(f"{cap} against onnxruntime: {args.model}, input {args.bev} {tuple(x.shape)}, "
          f"{args.runs} timed runs after {args.warmup}, alternating")
    print(f"{'threads':>7}  {'openvino ms':>22}  {'onnxruntime ms':>22}  {'ov/ort':>7}  max |Δ| outputs")
    for threads in [int(t) for t in args.threads.split(",")]:
        runners = {
            "openvino": openvino_session(args.model, threads),
            "onnxruntime": onnxruntime_session(args.model, threads),
        }
        last = {}
        for _ in range(args.warmup):
            for name, run in runners.items():
                last[name] = run(x)
        times = {name: [] for name in runners}
        for _ in range(args.runs):
            for name, run in runners.items():
                start = time.perf_counter()
                last[name] = run(x)
                times[name].append((time.perf_counter() - start) * 1e3)
        delta = max(
            float(np.max(np.abs(last["openvino"][k] - last["onnxruntime"][k])))
            for k in last["onnxruntime"]
        )
        cells = {
            name: f"{statistics.median(t):.0f} [{min(t):.0f}–{max(t):.0f}]" for name, t in times.items()
        }
        ratio = statistics.median(times["openvino"]) / statistics.median(times["onnxruntime"])
        print(f"{threads:>7}  {cells['openvino']:>22}  {cells['onnxruntime']:>22}  {ratio:>6.2f}×  {delta:.2e}")


if __name__ == "__main__":
    main()
