#!/usr/bin/env bash
# The test command (README): sets up the Python verification environment if it is
# missing, then runs every Rust and Python test with the references required.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c "import onnx, onnxruntime, numpy, shapely" 2>/dev/null; then
    python3 -m venv .venv
    .venv/bin/pip install --quiet --disable-pip-version-check -r tools/requirements.txt
fi
export PIXOR_REQUIRE_PYTHON=1
cargo test --workspace --locked
# The voxelizer's path is chosen once a process: run its whole-frame tests again on the
# SSE4.1 and the portable paths, which CPUs without AVX-512 (or not x86) take
# (--workspace, as above: the same features, so nothing is built again).
for simd in sse4.1 none; do
    PIXOR_VOXELIZE_SIMD=$simd cargo test --workspace --locked --test voxelize_reference --test voxelize_props
done
