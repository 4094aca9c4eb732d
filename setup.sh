#!/usr/bin/env bash
# Set up arena on a fresh machine: a virtual environment in .venv with the project and its test tools.
# Re-running it is cheap (pip skips what is installed). Options via environment:
#   PYTHON=python3.11      interpreter to build the venv with
#   ARENA_NO_BROWSER=1     skip installing Chromium (only the browser tests need it)
set -euo pipefail
cd "$(dirname "$0")"
PYTHON=${PYTHON:-python3.11}
command -v "$PYTHON" >/dev/null || PYTHON=python3

if [ ! -x .venv/bin/python ]; then
  echo "==> creating .venv with $($PYTHON --version)"
  "$PYTHON" -m venv .venv
fi
PIP=".venv/bin/python -m pip"
$PIP install --quiet --upgrade pip
# torch first, pinned, so pip takes the CPU build where one is at hand instead of a multi-GB CUDA build.
echo "==> installing torch (CPU build where available)"
$PIP install --quiet "torch==2.13.0"
echo "==> installing arena and its test and benchmark tools"
$PIP install --quiet -e '.[test,bench]'
echo "==> compiling the simulator's kernels (numba; cached in sim/__pycache__)"
.venv/bin/python -c "from sim.step_kernel import warm_up; warm_up()"

# Headless Chromium for the dashboard's browser tests (Playwright drives the system browser).
if [ -z "${ARENA_NO_BROWSER:-}" ] && ! command -v chromium >/dev/null; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "==> installing Chromium (Debian package)"
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
      || echo "warning: could not install chromium; browser tests will be skipped"
  else
    echo "note: install Chromium (e.g. 'apt-get install chromium') to run the browser tests"
  fi
fi
echo "==> ready: .venv/bin/arena --help"
