#!/usr/bin/env bash
# A fuzzing campaign: every target in turn for MINUTES each (default 20), one after another,
# appending each run's final libFuzzer statistics to fuzz/campaign.log (ignored by git) as
#   <date> <target> <seconds> <executions> <coverage> <result>
# so that the runs table in fuzz/README.md can be written from it:
#   fuzz/campaign.sh [minutes] [target...]
set -uo pipefail
cd "$(dirname "$0")/.."
minutes=${1:-20}
shift $(($# < 1 ? $# : 1))
targets=("$@")
if [ ${#targets[@]} -eq 0 ]; then
  targets=($(ls fuzz/fuzz_targets | sed 's/\.rs$//'))
fi
for target in "${targets[@]}"; do
  log=$(mktemp)
  started=$(date +%s)
  if bash fuzz/run.sh "$target" $((minutes * 60)) >"$log" 2>&1; then result=none; else result="CRASH (see fuzz/artifacts/$target)"; fi
  seconds=$(($(date +%s) - started))
  executions=$(grep -o 'stat::number_of_executed_units: [0-9]*' "$log" | tail -1 | awk '{print $2}')
  coverage=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | awk '{print $2}')
  echo "$(date -u +%FT%TZ) $target $seconds ${executions:-?} ${coverage:-?} $result" | tee -a fuzz/campaign.log
  rm -f "$log"
done
