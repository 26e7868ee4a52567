#!/usr/bin/env bash
# The gates the test command runs before the tests: formatting, lints, documentation
# and packaging. One target directory and the workspace's profiles throughout, so that
# the dependencies are checked once for clippy and rustdoc alike.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all --check
cargo clippy --workspace --all-targets --all-features --locked -- -D warnings
# The runtime's aarch64 code (the NEON kernels) where the cross target is installed.
if rustup target list --installed 2>/dev/null | grep -qx aarch64-unknown-linux-gnu; then
    cargo clippy -p pixor-runtime --target aarch64-unknown-linux-gnu --all-targets --locked -- -D warnings
fi
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --all-features --locked
# Every publishable crate packages with its files (the CLI's default model and numpy
# reference included; the benchmarks and the test support are not published).
# --no-verify: building each package again would build tract again, and the tests build
# the same sources right after.
cargo package --workspace --exclude pixor-bench --exclude pixor-testkit \
    --locked --allow-dirty --no-verify --quiet
