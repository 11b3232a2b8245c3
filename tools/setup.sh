#!/usr/bin/env bash
# Idempotent set-up: Debian packages, a pinned virtual environment, the C
# foreign library. Called by every Makefile target through the stamp files;
# safe to run again at any time.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
cd "$here"

need_apt=()
command -v swipl >/dev/null 2>&1 || need_apt+=(swi-prolog-nox)
[ -f /usr/include/zmq.h ] || need_apt+=(libzmq3-dev)
command -v pkg-config >/dev/null 2>&1 || need_apt+=(pkg-config)
command -v cc >/dev/null 2>&1 || need_apt+=(gcc)
command -v c++ >/dev/null 2>&1 || need_apt+=(g++)
# Debian's headless-capable Chromium: only the view's browser tests use it
# (tests/test_view_browser.py); PHOENIX_NO_BROWSER=1 leaves it out.
if [ "${PHOENIX_NO_BROWSER:-0}" != 1 ]; then
  command -v chromium >/dev/null 2>&1 || need_apt+=(chromium)
fi
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "setup: installing Debian packages: ${need_apt[*]}"
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${need_apt[@]}"
fi

py=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv"
  "$py" -m venv .venv
fi
if ! cmp -s requirements.txt .venv/.requirements.installed 2>/dev/null; then
  echo "setup: installing pinned Python packages"
  # python -m pip: the venv's own pip, whatever its script's first line says
  .venv/bin/python -m pip install -q --disable-pip-version-check -r requirements.txt
  cp requirements.txt .venv/.requirements.installed
fi
