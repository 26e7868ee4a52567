#!/usr/bin/env bash
# Computes KITTI's own BEV Car AP (R11 and R40) for prediction folders, with the object
# devkit's C++ evaluator, to make the reference numbers the eval tests hold `pixor eval` to.
#
#   tools/kitti_devkit/run.sh DEVKIT_SRC GT_DIR PRED_DIR [GT_DIR PRED_DIR ...]
#
# DEVKIT_SRC holds prclibo/kitti_eval (evaluate_object_3d_offline.cpp and mail.h; the
# `fetch` tool or `git clone https://github.com/prclibo/kitti_eval` brings it). Needs g++
# and the Boost headers (Debian: libboost-dev). Two evaluators are built from it in a
# temporary folder, changed only where said:
#   r11: the file as kept, with its AP sums in double instead of float;
#   r40: the same with the 40-point average (samples 1..40 of the 41, divided by 40),
#        the definition of KITTI's 2019 update (Simonelli et al.).
# and the gnuplot/pdf calls removed (output only). For each pair of a label_2 folder and
# a PRED_DIR (KITTI result .txt files, one per frame to evaluate) it prints one line:
#   PRED_DIR r11 EASY MOD HARD r40 EASY MOD HARD
# in percent with six decimals, as the devkit prints them.
set -euo pipefail
[ $# -ge 3 ] && [ $(($# % 2)) -eq 1 ] || { sed -n 2,16p "$0" >&2; exit 2; }
src=$1; shift
[ -f "$src/evaluate_object_3d_offline.cpp" ] || { echo "$src: no evaluate_object_3d_offline.cpp" >&2; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp "$src/mail.h" "$work/"
# double sums; no plotting (the program runs gnuplot, ps2pdf, pdfcrop through system()).
sed -e 's/float sum\[3\] = {0, 0, 0};/double sum[3] = {0, 0, 0};/' \
    -e 's/^\(\s*\)system(command);/\1(void)command;/' \
    "$src/evaluate_object_3d_offline.cpp" >"$work/r11.cpp"
sed -e 's/for (int i = 0; i < vals\[v\].size(); i = i + 4)/for (int i = 1; i < vals[v].size(); i++)/' \
    -e 's|sum\[0\] / 11 \* 100, sum\[1\] / 11 \* 100, sum\[2\] / 11 \* 100|sum[0] / 40 * 100, sum[1] / 40 * 100, sum[2] / 40 * 100|' \
    "$work/r11.cpp" >"$work/r40.cpp"
for v in r11 r40; do
  grep -q 'double sum\[3\]' "$work/$v.cpp" || { echo "$v: the AP sum was not found to patch" >&2; exit 1; }
  g++ -O2 -w -DBOOST_ALLOW_DEPRECATED_HEADERS -o "$work/$v" "$work/$v.cpp"
done
grep -q 'sum\[0\] / 40' "$work/r40.cpp" || { echo "r40: the average was not found to patch" >&2; exit 1; }
while [ $# -gt 0 ]; do
  gt=$1 pred=$2; shift 2
  line="$pred"
  for v in r11 r40; do
    run="$work/run-$v"
    rm -rf "$run" && mkdir -p "$run/data"
    cp "$pred"/*.txt "$run/data/"
    ap=$("$work/$v" "$gt" "$run" | sed -n 's/^car_detection_ground AP: //p')
    [ -n "$ap" ] || ap="- - -"   # the devkit evaluates a class only when it is detected
    line="$line $v $ap"
  done
  echo "$line"
done
