#!/usr/bin/env bash
# Set up (if needed) and run the default scenario (koro-table2) into recordings/koro-table2.rrd.
# Extra arguments go to `trackviz run`, e.g. ./scripts/run.sh --speed 100 --csv recordings/run.csv
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/trackviz run koro-table2 -o recordings/koro-table2.rrd "$@"
