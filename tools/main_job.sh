#!/usr/bin/env bash
# The main job (README): build, export the paper's model, inspect it, and run
# `pixor detect` on the sample sweep shipped in tests/data.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -p pixor-cli
mkdir -p out
./target/release/pixor export --config models/pixor-kitti.toml --out out/pixor-kitti.onnx --seed 0
./target/release/pixor inspect out/pixor-kitti.onnx --summary-only
./target/release/pixor detect --model out/pixor-kitti.onnx --out out/detections --timings tests/data/sample.bin
echo "detections: out/detections/sample.json"
