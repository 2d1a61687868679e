#!/usr/bin/env bash
# Creates .venv and installs trackviz with the test extras. Safe to run again.
# The panel's browser test (tests/test_panel_browser.py) drives Debian's Chromium with Playwright
# (no browser download): install the chromium package when /usr/bin/chromium is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x /usr/bin/chromium ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
  else
    echo "setup: /usr/bin/chromium is missing (apt-get install -y chromium as root); the browser test will skip" >&2
  fi
fi
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[test]"
# compile the step loop once now, so that no first run waits for it (numba caches it in solver/__pycache__)
.venv/bin/python -c 'from solver.jit_cache import main; main()'
