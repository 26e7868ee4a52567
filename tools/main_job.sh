#!/usr/bin/env bash
# The main job (README): build, then run `pixor detect` with the built-in default model
# (models/pixor-sim.onnx, trained on simulated scenes) on the sample sweep shipped in
# tests/data; then detect, evaluate and draw a freshly simulated scene, and export the
# paper's network (the compiler half).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --locked -p pixor-cli
pixor=./target/release/pixor
mkdir -p out
$pixor inspect models/pixor-sim.onnx --summary-only
$pixor detect --out out/detections --timings tests/data/sample.bin
echo "detections: out/detections/sample.json"

# A scene with exact ground truth, of a seed the model was not trained on.
$pixor simulate --out out/sim --frames 4 --seed 2027 --force
$pixor detect --out out/sim-detections --format kitti --calib-dir out/sim/calib \
    --image-sizes out/sim/image_2_sizes.csv out/sim/velodyne
$pixor eval --pred out/sim-detections --gt out/sim/label_2 --calib out/sim/calib \
    --image-sizes out/sim/image_2_sizes.csv --json out/sim-eval.json
$pixor render --points out/sim/velodyne/000000.bin --pred out/sim-detections/000000.txt \
    --gt out/sim/label_2/000000.txt --calib out/sim/calib/000000.txt --model models/pixor-sim.onnx \
    --out out/sim-000000.png
echo "simulated scene: out/sim-eval.json, out/sim-000000.png"

# The compiler half: the paper's network with seeded random weights, as ONNX.
$pixor export --config models/pixor-kitti.toml --out out/pixor-kitti.onnx --seed 0
$pixor inspect out/pixor-kitti.onnx --summary-only
