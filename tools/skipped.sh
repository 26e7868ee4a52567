#!/usr/bin/env bash
# Prints the checks a test run skipped, from the log pixor_testkit::skip appends to:
# one line per check and missing requirement, with how many tests skipped it.
set -euo pipefail
log="$1"
if [ ! -s "$log" ]; then
    echo "pixor tests: no check skipped on this host"
    exit 0
fi
echo "pixor tests: checks this host could not run (PIXOR_REQUIRE_ISA / PIXOR_REQUIRE_PYTHON make them fail):"
cut -f1,2 "$log" | sort | uniq -c | while read -r count check_and_missing; do
    check="${check_and_missing%$'\t'*}"
    missing="${check_and_missing##*$'\t'}"
    echo "  skipped: ${check} (needs ${missing}; ${count} time(s))"
done
