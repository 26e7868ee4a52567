#!/usr/bin/env bash
# The test command (README): sets up the Python verification environment if it is
# missing, runs the gates (tools/check.sh), every Rust and Python test with the
# references required and the examples, and ends with the list of checks this host
# could not run (an instruction set it lacks).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c "import onnx, onnxruntime, numpy, shapely" 2>/dev/null; then
    python3 -m venv .venv
    .venv/bin/pip install --quiet --disable-pip-version-check -r tools/requirements.txt
fi
bash tools/check.sh
export PIXOR_REQUIRE_PYTHON=1
# Every skipped check appends a line here (pixor_testkit::skip); PIXOR_REQUIRE_ISA
# (e.g. avx512,avx2) turns a skip of the instruction sets it names into a failure.
PIXOR_SKIP_LOG="$(mktemp)"
export PIXOR_SKIP_LOG
trap 'rm -f "$PIXOR_SKIP_LOG"' EXIT
cargo test --workspace --locked
bash tools/run_examples.sh
bash tools/skipped.sh "$PIXOR_SKIP_LOG"
