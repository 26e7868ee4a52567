#!/usr/bin/env python3
"""Trains the PIXOR network that `pixor export` builds, from scratch or from a model, on KITTI-format scenes.

One architecture definition: the graph is exported by the Rust builder from a profile,
converted to torch by onnx2torch, trained, and its weights written back under the ONNX
initializer names (safetensors with the regression statistics in the metadata), which
`pixor export --weights` takes. The recipe is the paper's (3.4): focal loss (alpha 0.25,
gamma 2) on the score, smooth L1 on the six geometry channels over positive cells, an
ignore band around each car, targets normalized by training-set statistics, rotation
within +-5 degrees about z and flips across the x axis.

    tools/train.py --profile models/pixor-sim.toml --data DIR --out RUN --steps 8000
    tools/train.py --profile models/pixor-sim.toml --init models/pixor-sim.onnx \
        --data KITTI_DIR --out RUN --steps 2000 --lr 2e-4

With --init the run starts from that model's weights and keeps its regression statistics
(its `pixor.config`), so the pretrained head's scale stays valid: fine-tuning, e.g. the
default model on real KITTI frames. The model must be a plain export of --profile (the
graph `pixor export --config` writes, BatchNorms not folded).

RUN receives init.onnx, target_stats.json, checkpoint.pt (every --checkpoint-every
steps; rerun with --resume to continue), losses.csv, loss.png, weights.safetensors and,
at the end, model.onnx. Needs tools/requirements-train.txt (not CI's venv).
"""

import argparse
import json
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import onnx
import torch
from tqdm import tqdm

from pixor_train import checkpoint, export_check, frames
from pixor_train.losses import pixor_loss
from pixor_train.network import TrainableGraph

REPO = Path(__file__).resolve().parent.parent
SCORE_PRIOR = 0.01
WARMUP_STEPS = 200
MIN_STD = 1e-3


def parse_args():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--profile", required=True, help="architecture profile TOML (models/)")
    p.add_argument("--data", required=True, help="KITTI-format folder (pixor simulate --out)")
    p.add_argument("--out", required=True, help="run folder")
    p.add_argument("--init", help="start from this model's weights and regression statistics (a plain export of --profile)")
    p.add_argument("--steps", type=int, default=8000)
    p.add_argument("--batch", type=int, default=2)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--weight-decay", type=float, default=1e-4)
    p.add_argument("--seed", type=int, default=0, help="initialization and sampling seed")
    p.add_argument("--threads", type=int, default=2, help="CPU threads of torch")
    p.add_argument("--device", default="cpu", help="torch device: cpu, cuda, cuda:1, ...")
    p.add_argument("--ignore-scale", type=float, default=1.2, help="ignore band: box scaled by this, minus the box")
    p.add_argument("--rotate-degrees", type=float, default=5.0)
    p.add_argument("--stats-frames", type=int, default=200, help="frames the target mean/std are computed on")
    p.add_argument("--checkpoint-every", type=int, default=250)
    p.add_argument("--resume", action="store_true", help="continue from RUN/checkpoint.pt")
    p.add_argument("--pixor", default=str(REPO / "target/release/pixor"), help="the pixor binary")
    return p.parse_args()


def run_pixor(args, *cli):
    result = subprocess.run([args.pixor, *cli], capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(f"train: pixor {' '.join(cli)} failed: {result.stderr.strip()}")


def check_init(args, fresh_export):
    """--init must have exactly the parameters of a fresh export of --profile."""
    def shapes(path):
        model = onnx.load(str(path))
        return {i.name: tuple(i.dims) for i in model.graph.initializer}

    try:
        wanted, given = shapes(fresh_export), shapes(args.init)
    except Exception as e:  # onnx raises its own types for unreadable files
        raise SystemExit(f"train: --init {args.init}: cannot read it as ONNX: {e}")
    if wanted != given:
        differ = sorted(set(wanted.items()) ^ set(given.items()))[:3]
        raise SystemExit(f"train: --init {args.init}: not a plain export of {args.profile} (first differences: {differ})")


def target_statistics(maker, data, frame_list, count):
    """Mean and std of the raw regression values over the positive cells of the first frames."""
    values = []
    for name, size in frame_list[:count]:
        _, _, raw, positive = maker.raw_targets(frames.Scene(data, name, size))
        values.append(raw[:, positive])
    values = np.concatenate(values, axis=1)
    if values.shape[1] == 0:
        raise SystemExit("train: no positive cells in the statistics frames (no cars?)")
    return values.mean(axis=1), np.maximum(values.std(axis=1), MIN_STD), values.shape[1]


def learning_rate(args, step):
    if step < WARMUP_STEPS:
        return args.lr * (step + 1) / WARMUP_STEPS
    progress = (step - WARMUP_STEPS) / max(1, args.steps - WARMUP_STEPS)
    return args.lr * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * progress)))


def batch(args, maker, frame_list, step):
    rng = np.random.default_rng([args.seed, step])
    parts = []
    for index in rng.choice(len(frame_list), size=args.batch, replace=False):
        name, size = frame_list[index]
        scene = frames.Scene(args.data, name, size)
        parts.append(maker.sample(scene, frames.Augmentation.random(rng, args.rotate_degrees)))
    bev, score, valid, reg, positive = (torch.from_numpy(np.stack(x)) for x in zip(*parts))
    bev = bev.contiguous(memory_format=torch.channels_last)
    return bev, score, valid.float(), reg, positive.float()


def main():
    args = parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    init_onnx, stats_path, ckpt_path = out / "init.onnx", out / "target_stats.json", out / "checkpoint.pt"
    if not args.resume or not init_onnx.exists():
        run_pixor(args, "export", "--config", args.profile, "--seed", str(args.seed), "--out", str(init_onnx))
        if args.init:
            check_init(args, init_onnx)
            shutil.copyfile(args.init, init_onnx)

    graph = TrainableGraph(init_onnx)
    maker = frames.SampleMaker(graph.config, args.ignore_scale)
    frame_list = frames.list_frames(args.data)

    if args.resume and stats_path.exists():
        stats = json.loads(stats_path.read_text())
    elif args.init:
        stats = {"target_mean": graph.config["target_mean"], "target_std": graph.config["target_std"],
                 "from": str(args.init)}
        stats_path.write_text(json.dumps(stats, indent=2) + "\n")
    else:
        mean, std, cells = target_statistics(maker, args.data, frame_list, args.stats_frames)
        stats = {"target_mean": mean.tolist(), "target_std": std.tolist(), "positive_cells": int(cells)}
        stats_path.write_text(json.dumps(stats, indent=2) + "\n")
    maker.encoder.mean = np.array(stats["target_mean"])
    maker.encoder.std = np.array(stats["target_std"])

    device = torch.device(args.device)
    module = graph.module.to(device=device, memory_format=torch.channels_last)
    optimizer = torch.optim.AdamW(module.parameters(), lr=args.lr, weight_decay=args.weight_decay)
    start = 0
    if args.resume and ckpt_path.exists():
        state = checkpoint.load(ckpt_path)
        module.load_state_dict(state["module"])
        optimizer.load_state_dict(state["optimizer"])
        start = state["step"]
    elif not args.init:
        graph.set_score_prior(SCORE_PRIOR)
    log = checkpoint.LossLog(out / "losses.csv", start)
    (out / "run.json").write_text(json.dumps({**vars(args), "frames": len(frame_list)}, indent=2) + "\n")

    def save_all(step):
        checkpoint.save(ckpt_path, module=module.state_dict(), optimizer=optimizer.state_dict(), step=step)
        graph.save_weights(out / "weights.safetensors", stats["target_mean"], stats["target_std"])
        log.plot(out / "loss.png")

    module.train()
    started = time.time()
    bar = tqdm(range(start, args.steps), initial=start, total=args.steps, unit="step", dynamic_ncols=True)
    for step in bar:
        lr = learning_rate(args, step)
        for group in optimizer.param_groups:
            group["lr"] = lr
        bev, score, valid, reg_target, positive = (t.to(device) for t in batch(args, maker, frame_list, step))
        cls, reg = module(bev)
        loss, cls_loss, geo_loss = pixor_loss(cls, reg, score, valid, reg_target, positive)
        if not torch.isfinite(loss):
            raise SystemExit(f"train: loss became {loss.item()} at step {step}; the last checkpoint is {ckpt_path}")
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        log.append(step=step, loss=loss.item(), score=cls_loss.item(), geometry=geo_loss.item(), lr=lr)
        bar.set_postfix(loss=f"{loss.item():.3f}", score=f"{cls_loss.item():.3f}", geo=f"{geo_loss.item():.3f}")
        if (step + 1) % args.checkpoint_every == 0:
            save_all(step + 1)
    save_all(args.steps)
    module.eval()
    run_pixor(args, "export", "--config", args.profile, "--weights", str(out / "weights.safetensors"),
              "--out", str(out / "model.onnx"))
    first_frame = Path(args.data) / "velodyne" / f"{frame_list[0][0]}.bin"
    if not export_check.check(args.pixor, out / "model.onnx", module.to("cpu"), first_frame):
        raise SystemExit("train: the exported model does not compute what the trained module computes")
    print(f"trained {args.steps - start} steps in {(time.time() - started) / 3600:.2f} h; wrote {out / 'model.onnx'}")


if __name__ == "__main__":
    sys.exit(main())
