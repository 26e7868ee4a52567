#!/usr/bin/env python3
"""Writes a golden bundle: a fixed sparse BEV input and onnxruntime's outputs on a model.

The bundle (`.npz` with `bev`, `cls`, `reg`) lets `cargo test` check tract against
onnxruntime where Python is absent. The input is drawn from a fixed numpy seed: about
3% of occupancy cells set and a reflectance in [0, 1) where a column is occupied.
"""
import argparse
import json

import numpy as np
import onnx
import onnxruntime as ort


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model")
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=2018)
    args = ap.parse_args()
    config = json.loads({p.key: p.value for p in onnx.load(args.model).metadata_props}["pixor.config"])
    _, c, h, w = config["input_shape"]
    rng = np.random.default_rng(args.seed)
    bev = (rng.random((1, c, h, w)) < 0.03).astype(np.float32)
    occupied = bev[0, :-1].max(axis=0) > 0
    bev[0, -1] = np.where(occupied, rng.random((h, w)), 0.0).astype(np.float32)
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    sess = ort.InferenceSession(args.model, sess_options=opts, providers=["CPUExecutionProvider"])
    cls, reg = sess.run(["cls", "reg"], {"bev": bev})
    np.savez_compressed(args.out, bev=bev, cls=cls, reg=reg)
    print(f"wrote {args.out}: onnxruntime {ort.__version__}, cls {cls.shape}, reg {reg.shape}")


if __name__ == "__main__":
    main()
