#!/usr/bin/env bash
# Runs the examples the README shows, as built by the test command (target/debug), on
# the committed model and sweep; each must exit 0.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --workspace --examples --locked --quiet
examples=target/debug/examples
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
"$examples/detect" models/pixor-sim.onnx tests/data/sample.bin 2
"$examples/export" tests/golden/pixor-ph-torch.toml tests/golden/pixor-ph-torch.safetensors "$out/ph.onnx"
target/debug/pixor inspect --summary-only "$out/ph.onnx" > /dev/null
ort_lib=$(ls .venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so.* | head -n 1)
"$examples/cross_runtime" models/pixor-sim.onnx tests/data/sample.bin "$ort_lib"
