#!/usr/bin/env bash
# Set up (if needed; with the test extras, Chromium and mesa for the browser tests), lint, and run the
# whole test suite (slow physics checks included).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/phase.sh
bash scripts/setup.sh --test
phase "lint" .venv/bin/ruff check .
# two workers (pytest-xdist), a test file per worker at a time: the suite's CPU-bound physics checks share the
# cores; one worker per core, at most 2, so a busy machine is not oversubscribed further
WORKERS=$(.venv/bin/python -c "import os; print(max(1, min(2, len(os.sched_getaffinity(0)))))")
phase "tests" .venv/bin/python -m pytest -q -n "$WORKERS" --dist loadfile "$@"
