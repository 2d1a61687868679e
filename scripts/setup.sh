#!/usr/bin/env bash
# Creates .venv and installs what a run needs (trackviz and its dependencies), then compiles the step
# loop once. Safe to run again. Prints one line per phase with its time.
#   bash scripts/setup.sh          what ./scripts/run.sh needs
#   bash scripts/setup.sh --test   also the test extras (pytest, ruff, Playwright) and, as root with apt,
#                                  Debian's chromium and mesa's Vulkan drivers for the browser tests
#                                  (./scripts/test.sh; CI starts from a fresh machine)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/phase.sh
PY=${PYTHON:-python3}
TEST=0
case "${1:-}" in
  --test) TEST=1 ;;
  "") ;;
  *) echo "setup.sh: unknown option $1 (allowed: --test)" >&2; exit 2 ;;
esac

browser_packages() {
  # The panel's browser test drives Debian's Chromium with Playwright (no browser download); the viewer's
  # browser test and scripts/screenshot.py run the Rerun web viewer in it under software rendering
  # (mesa's Vulkan drivers are what this machine had when that was checked).
  if [ -x /usr/bin/chromium ] && dpkg -s mesa-vulkan-drivers >/dev/null 2>&1; then
    return 0
  fi
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    apt-get update -qq &&
      DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium mesa-vulkan-drivers >/dev/null
  else
    echo "setup: chromium or mesa-vulkan-drivers is missing (apt-get install -y chromium mesa-vulkan-drivers" \
         "as root); without chromium the browser tests skip" >&2
  fi
}

python_packages() {  # (errexit does not reach into a function run by `phase`: each step is chained)
  # uv (Astral's installer, from PyPI) downloads in parallel and installs the same packages as pip, about
  # ten times faster on a fresh machine (the test set with empty caches: 4.5 s against 48 s). It trusts the
  # system's certificates, as pip here does; pip does the work if uv cannot be had or fails.
  local what=.
  [ "$TEST" = 1 ] && what=".[test]"
  if .venv/bin/python -m pip install -q --disable-pip-version-check uv &&
     .venv/bin/uv pip install -q --system-certs --python .venv/bin/python -e "$what"; then
    return 0
  fi
  echo "setup: uv could not install the packages; installing with pip (slower)" >&2
  .venv/bin/python -m pip install -q --upgrade pip && .venv/bin/python -m pip install -q -e "$what"
}

if [ "$TEST" = 1 ]; then
  phase "setup: chromium and mesa (apt, for the browser tests)" browser_packages
fi
if [ ! -x .venv/bin/python ]; then
  phase "setup: .venv" "$PY" -m venv .venv
fi
phase "setup: python packages" python_packages
# compile the step loop once now, so that no first run waits for it (numba caches it in solver/__pycache__;
# the loop of cases stepped together compiles on the first batch, or here for the tests, whose parallel
# workers would each compile it)
phase "setup: step loop compiled (cached after the first time)" \
  .venv/bin/python -c "from solver.jit_cache import main; main(batch=$TEST == 1)"
