#!/usr/bin/env bash
# The Python package's tests: installs `pixor` into .venv with the README's command,
# `pip install ./crates/pixor-py` (maturin, here with the workspace's dev profile and target
# directory), and runs its pytest suite (crates/pixor-py/tests) against the `pixor` binary
# the cargo tests built (PIXOR_BIN, default target/debug/pixor). Arguments go to pytest.
#
# Run after `cargo test --workspace`: the wheel's build then compiles only PyO3, numpy's
# bindings and the package itself. Should it compile tract again (the workspace's features
# changed, see the feature alignment in crates/pixor-py/Cargo.toml), this says so.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
    python3 -m venv .venv
fi
if ! .venv/bin/python -c "import numpy, pytest" 2>/dev/null; then
    .venv/bin/pip install --quiet --disable-pip-version-check -r tools/requirements.txt
fi
# pixor.ray's tests need Ray (a large install, so only here); PIXOR_REQUIRE_RAY=1 makes
# its absence a failure where installing it failed.
if ! .venv/bin/python -c "import ray.data" 2>/dev/null; then
    .venv/bin/pip install --quiet --disable-pip-version-check -r tools/requirements-ray.txt \
        || echo "pixor python: ray could not be installed; the Ray job's tests will skip" >&2
fi
# The workspace's dev profile (its dependencies optimized, as the cargo tests need), so
# that the wheel's build reuses what `cargo test --workspace` compiled instead of
# compiling tract again for the release profile a plain `pip install` uses.
export MATURIN_PEP517_ARGS="${MATURIN_PEP517_ARGS:---profile dev}"
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
# -v: pip shows cargo's lines only then; they are kept for the check below.
if ! .venv/bin/pip install -v --disable-pip-version-check ./crates/pixor-py > "$log" 2>&1; then
    cat "$log" >&2
    echo "pixor python: pip install ./crates/pixor-py failed" >&2
    exit 1
fi
compiled=$(grep -oE 'Compiling [A-Za-z0-9_-]+' "$log" | cut -d' ' -f2 | sort -u | tr '\n' ' ' || true)
echo "pixor python: installed; the wheel's build compiled: ${compiled:-nothing}"
if grep -q 'Compiling tract-' "$log"; then
    echo "pixor python: note: the wheel's build compiled tract again: the feature alignment in crates/pixor-py/Cargo.toml no longer matches the workspace's features" >&2
fi
export PIXOR_BIN="${PIXOR_BIN:-$PWD/target/debug/pixor}"
# No cache folder in the work tree.
exec .venv/bin/python -m pytest -p no:cacheprovider -q -rs crates/pixor-py/tests "$@"
