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

# The C example through the C API, linked against the shared and the static library, on
# the committed sweep and two real frames: its boxes must be `pixor detect`'s, bit for
# bit; a truncated sweep is reported and the batch goes on.
cargo build --workspace --lib --bins --locked --quiet
kitti="${PIXOR_KITTI_DIR:-../shared/data/kitti}"
frames=(tests/data/sample.bin "$kitti/velodyne/000008.bin" "$kitti/velodyne/001545.bin")
cflags=(-std=c11 -Wall -Wextra -Werror -I crates/pixor-capi/include)
cc "${cflags[@]}" examples/c/detect.c -L target/debug -lpixor_capi -o "$out/detect_c"
cc "${cflags[@]}" examples/c/detect.c target/debug/libpixor_capi.a -lpthread -ldl -lm -Wl,-z,noexecstack -o "$out/detect_c_static"
target/debug/pixor detect --threads 2 --out "$out/cli" "${frames[@]}" > /dev/null
LD_LIBRARY_PATH=target/debug "$out/detect_c" models/pixor-sim.onnx 2 "${frames[@]}" > "$out/c.txt"
.venv/bin/python tools/compare_c_example.py "$out/c.txt" "$out/cli"
"$out/detect_c_static" models/pixor-sim.onnx 1 "${frames[@]}" > "$out/c_static.txt"
.venv/bin/python tools/compare_c_example.py "$out/c_static.txt" "$out/cli"
head -c 100 tests/data/sample.bin > "$out/truncated.bin"
if LD_LIBRARY_PATH=target/debug "$out/detect_c" models/pixor-sim.onnx 1 "$out/truncated.bin" \
    tests/data/sample.bin > "$out/c_bad.txt" 2> "$out/c_bad.err"; then
    echo "run_examples: the C example exited 0 on a truncated sweep" >&2
    exit 1
fi
grep -q "truncated.bin: 100 bytes is not a whole number" "$out/c_bad.err"
grep -q "^tests/data/sample.bin " "$out/c_bad.txt"
echo "C example: boxes equal to pixor detect's (shared and static library); a bad sweep reported, the batch went on"

# The README's Python example: a self-contained export in onnxruntime, NMS by shapely,
# no pixor code; its boxes must match `pixor detect`'s within pixor verify's tolerances.
target/debug/pixor export --from-model models/pixor-sim.onnx --with-preprocess --with-decode \
    --out "$out/self_contained.onnx" 2> /dev/null
.venv/bin/python examples/python/self_contained.py "$out/self_contained.onnx" "$out/py" "${frames[@]}" > /dev/null
.venv/bin/python tools/compare_runs.py --boxes-only "$out/py" "$out/cli"
echo "Python example: a self-contained export's boxes match pixor detect's"
