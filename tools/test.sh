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
