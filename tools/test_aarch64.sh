#!/usr/bin/env bash
# The aarch64 checks, cross-built and run under user-mode qemu (emulated: no timing here
# means anything): every kernel of the runtime on the NEON path against its scalar
# definition (the runtime's unit tests), then `pixor detect --dump` with the default
# model on two real frames, on aarch64 and on this host, compared by
# tools/compare_runs.py (inputs bit for bit, maps within `pixor verify`'s tolerance,
# boxes one to one). Needs the Rust target aarch64-unknown-linux-gnu, Debian's
# gcc-aarch64-linux-gnu and qemu-user (.ci/run installs them; .cargo/config.toml names
# the linker and the runner).
set -euo pipefail
cd "$(dirname "$0")/.."
target=aarch64-unknown-linux-gnu
# The NEON path must run there; what x86 lacks there is no news. pixor-cli is selected
# with the runtime so that both commands resolve the same features and tract is built
# for aarch64 once (its unit tests run too, quickly).
PIXOR_REQUIRE_ISA=neon PIXOR_SKIP_LOG= cargo test -p pixor-runtime -p pixor-cli --target "$target" --locked --lib --bins
cargo build -p pixor-cli --target "$target" --locked
kitti="${PIXOR_KITTI_DIR:-../shared/data/kitti}"
frames=("$kitti/velodyne/000008.bin" "$kitti/velodyne/001545.bin")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# The host's binary as the tests built it (building it alone could resolve other features).
target/debug/pixor detect --threads 2 --out "$work/host" --dump "$work/host" "${frames[@]}"
qemu-aarch64 -L /usr/aarch64-linux-gnu "target/$target/debug/pixor" detect --threads 2 \
    --out "$work/aarch64" --dump "$work/aarch64" "${frames[@]}"
.venv/bin/python tools/compare_runs.py "$work/aarch64" "$work/host"
