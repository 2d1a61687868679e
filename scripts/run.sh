#!/usr/bin/env bash
# Set up (if needed) and run the default scenario; output goes to recordings/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
.venv/bin/python -m solver koro-table2 --out recordings/koro-table2.npz "$@"
