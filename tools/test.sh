#!/usr/bin/env bash
# The test command (README): sets up the Python verification environment if it is
# missing, runs the gates (tools/check.sh), every Rust and Python test with the
# references required, the Python package's tests (tools/test_python.sh), the examples
# (the C one among them), the aarch64 build under qemu (tools/test_aarch64.sh), and ends
# with the list of checks this host could not run.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c "import onnx, onnxruntime, numpy, shapely, openvino" 2>/dev/null; then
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
# The Python package, installed with the README's command, and its pytest suite.
bash tools/test_python.sh
bash tools/run_examples.sh
# The aarch64 run where the cross toolchain is installed; a skip elsewhere, a failure
# where PIXOR_REQUIRE_AARCH64=1 (as .ci/run sets it).
if rustup target list --installed 2>/dev/null | grep -qx aarch64-unknown-linux-gnu \
    && command -v aarch64-linux-gnu-gcc >/dev/null && command -v qemu-aarch64 >/dev/null; then
    bash tools/test_aarch64.sh
elif [ "${PIXOR_REQUIRE_AARCH64:-}" = 1 ]; then
    echo "pixor tests: PIXOR_REQUIRE_AARCH64=1 but the aarch64 cross toolchain or qemu-aarch64 is missing" >&2
    exit 1
else
    printf 'aarch64 kernels and detect under qemu\tneon (aarch64 cross toolchain and qemu-user)\tnot installed\n' >> "$PIXOR_SKIP_LOG"
fi
bash tools/skipped.sh "$PIXOR_SKIP_LOG"
