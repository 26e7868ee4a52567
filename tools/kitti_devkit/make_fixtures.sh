#!/usr/bin/env bash
# Remakes crates/pixor-eval/tests/devkit/: the fixture sets (make_fixtures.py) and their
# reference numbers from KITTI's own evaluator (run.sh), written to expected.tsv, one row
# per prediction folder (SET/PRED), in percent as the devkit prints them.
#
#   tools/kitti_devkit/make_fixtures.sh DEVKIT_SRC
#
# DEVKIT_SRC: a checkout of prclibo/kitti_eval (see run.sh). Run from the repository root
# with a release build of pixor (cargo build --release -p pixor-cli); the simulated set
# is `pixor simulate --seed 20261220` with the built-in model's detections.
set -euo pipefail
[ $# -eq 1 ] || { sed -n 2,10p "$0" >&2; exit 2; }
src=$1
here=$(cd "$(dirname "$0")" && pwd)
out=crates/pixor-eval/tests/devkit
pixor=./target/release/pixor
sim=$(mktemp -d)
trap 'rm -rf "$sim"' EXIT
"$pixor" simulate --out "$sim" --frames 40 --seed 20261220 >/dev/null
"$pixor" detect --format kitti --calib-dir "$sim/calib" --image-sizes "$sim/image_2_sizes.csv" \
    --out "$sim/pred" "$sim/velodyne" >/dev/null 2>&1
rm -rf "$out"/*/
python3 "$here/make_fixtures.py" --sim "$sim" --out "$out"
pairs=()
for pred in "$out"/*/pred*/; do
  pairs+=("$(dirname "$pred")/label_2" "${pred%/}")
done
{
  printf 'set\tr11_easy\tr11_moderate\tr11_hard\tr40_easy\tr40_moderate\tr40_hard\n'
  "$here/run.sh" "$src" "${pairs[@]}" | while read -r pred _ a b c _ d e f; do
    set=${pred#"$out"/}
    printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$set" "$a" "$b" "$c" "$d" "$e" "$f"
  done
} >"$out/expected.tsv.tmp"
mv "$out/expected.tsv.tmp" "$out/expected.tsv"
cat "$out/expected.tsv"
