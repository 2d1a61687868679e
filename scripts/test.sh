#!/usr/bin/env bash
# Set up (if needed; with the test extras, Chromium and mesa for the browser tests), lint, and run the
# whole test suite (slow physics checks included).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/phase.sh
bash scripts/setup.sh --test
phase "lint" .venv/bin/ruff check .
phase "tests" .venv/bin/python -m pytest -q "$@"
