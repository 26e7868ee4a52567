#!/usr/bin/env python3
"""Checks that an exported model computes what the trained torch module computes.

`pixor detect --dump` runs the exported model.onnx (tract, the deploy path) on a sweep and
writes its input and output maps; the torch module, loaded from the run's checkpoint and
put in eval mode, runs on that same input. The maps must agree within the tolerances
below, or the weights did not survive the trip through safetensors and `pixor export`.

    python -m pixor_train.export_check --run RUN --frame F.bin   (from tools/)
"""

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

# float32 accumulation in different orders (tract's kernels vs torch's) through ~40 layers:
# observed 9e-7 on the score and 1e-5 on the regression maps of the default model.
SCORE_TOLERANCE = 1e-5
REGRESSION_TOLERANCE = 1e-4


def check(pixor, model_onnx, module, frame):
    with tempfile.TemporaryDirectory() as work:
        dump, out = Path(work) / "dump", Path(work) / "out"
        result = subprocess.run([str(pixor), "detect", "--model", str(model_onnx), "--plain-graph", "--dump", str(dump),
                                 "--out", str(out), str(frame)], capture_output=True, text=True)
        if result.returncode != 0:
            raise SystemExit(f"export_check: pixor detect failed: {result.stderr.strip()}")
        stem = Path(frame).stem
        bev, cls, reg = (np.load(dump / f"{stem}.{k}.npy") for k in ("bev", "cls", "reg"))
    module.eval()
    with torch.no_grad():
        logits, torch_reg = module(torch.from_numpy(bev))
    torch_cls = torch.sigmoid(logits).numpy()
    score_error = float(np.abs(torch_cls - cls).max())
    regression_error = float(np.abs(torch_reg.numpy() - reg).max())
    ok = score_error <= SCORE_TOLERANCE and regression_error <= REGRESSION_TOLERANCE
    print(f"export check on {frame}: max |score difference| {score_error:.2e} (tolerance {SCORE_TOLERANCE:.0e}), "
          f"max |regression difference| {regression_error:.2e} (tolerance {REGRESSION_TOLERANCE:.0e}): {'ok' if ok else 'FAILED'}")
    return ok


def main():
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from pixor_train import checkpoint
    from pixor_train.network import TrainableGraph

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run", required=True, help="run folder of tools/train.py (init.onnx, checkpoint.pt, model.onnx)")
    p.add_argument("--frame", required=True, help="a velodyne .bin")
    p.add_argument("--model", help="the exported model to check (default RUN/model.onnx)")
    p.add_argument("--pixor", default=str(Path(__file__).resolve().parents[2] / "target/release/pixor"))
    args = p.parse_args()
    run = Path(args.run)
    graph = TrainableGraph(run / "init.onnx")
    graph.module.load_state_dict(checkpoint.load(run / "checkpoint.pt")["module"])
    if not check(args.pixor, args.model or run / "model.onnx", graph.module, args.frame):
        raise SystemExit(1)


if __name__ == "__main__":
    main()
