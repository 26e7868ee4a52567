#!/usr/bin/env bash
# Regenerates tests/golden/: the tiny model exported with fixed seeds, and
# onnxruntime's outputs on a fixed input. Run after an intended change of the export.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo run --quiet --locked -p pixor-cli -- export --config tests/golden/pixor-tiny.toml \
    --out tests/golden/pixor-tiny.onnx --seed 7 --random-bn-stats 8
.venv/bin/python tools/make_golden.py tests/golden/pixor-tiny.onnx --out tests/golden/pixor-tiny.npz
