#!/usr/bin/env bash
# Fuzzes one target for a while, with its input size limit and the committed seeds:
#   fuzz/run.sh <target> [seconds] [extra libFuzzer flags...]
# New inputs go to fuzz/corpus/<target> (ignored by git), crashes to fuzz/artifacts/<target>.
set -euo pipefail
target=$1
seconds=${2:-90}
shift $(($# < 2 ? $# : 2))
case $target in
  velodyne) max_len=1048576 ;;                 # 65,536 points
  safetensors | onnx_model) max_len=262144 ;;  # the golden tiny model is 137 kB
  *) max_len=65536 ;;                          # text formats
esac
cd "$(dirname "$0")/.."
mkdir -p "fuzz/corpus/$target"
# cargo-fuzz passes nightly-only flags (-Zsanitizer, sancov); RUSTC_BOOTSTRAP lets stable take them.
RUSTC_BOOTSTRAP=1 nice -n 19 cargo fuzz run "$target" "fuzz/corpus/$target" "fuzz/seeds/$target" -- \
  -max_total_time="$seconds" -rss_limit_mb=2048 -max_len="$max_len" -timeout=30 -print_final_stats=1 "$@"
