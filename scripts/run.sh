#!/usr/bin/env bash
# Set up (if needed) and run the default scenario (koro-table2) into recordings/koro-table2.rrd.
# Extra arguments go to `trackviz run`, e.g. ./scripts/run.sh --speed 100 --csv recordings/run.csv
# Prints one line per phase with its time (set-up, compile, the run). Needs no browser.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/phase.sh
t0=$(date +%s.%N)
bash scripts/setup.sh
phase "run: koro-table2 recorded" .venv/bin/trackviz run koro-table2 -o recordings/koro-table2.rrd "$@"
awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "total: %.1f s\n", b - a > "/dev/stderr" }'
