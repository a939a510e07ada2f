#!/usr/bin/env bash
# What the test suite needs beyond `pip install -e '.[test]'`:
# - MAVProxy, the ground station the SITL test connects, into the project's venv ($VENV, default .venv)
#   without its declared dependencies: they include opencv-python (the GUI build, which would overwrite
#   the project's opencv-python-headless) and vtk, neither needed by `mavproxy.py --non-interactive`;
#   what it does need (pymavlink, pyserial, numpy, matplotlib) the project already installs, plus the
#   two small packages named below;
# - Debian's chromium, driven headless by the dashboard's browser test through playwright.
# Idempotent and quiet; fails loudly when a package cannot be installed.
# Never downloads a browser of its own (no `playwright install`).
set -euo pipefail
cd "$(dirname "$0")/.."

VENV=${VENV:-.venv}
if [ ! -x "$VENV/bin/mavproxy.py" ]; then
    "$VENV/bin/pip" install -q --no-deps 'MAVProxy>=1.8,<2' 'pynmeagps>=1.0' 'defusedxml>=0.7'
fi

if command -v chromium >/dev/null 2>&1 && [ -x /usr/bin/chromium ]; then
    exit 0
fi

if [ "$(id -u)" -eq 0 ]; then
    SUDO=()
elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
    SUDO=(sudo -n)
else
    echo "error: chromium is missing and installing it needs root (or password-less sudo): apt-get install chromium" >&2
    exit 1
fi

export DEBIAN_FRONTEND=noninteractive
log=$(mktemp)
trap 'rm -f "$log"' EXIT
if ! { "${SUDO[@]}" apt-get update -qq && "${SUDO[@]}" apt-get install -y -qq --no-install-recommends chromium; } >"$log" 2>&1; then
    cat "$log" >&2
    echo "error: could not install chromium with apt-get (output above)" >&2
    exit 1
fi
if [ ! -x /usr/bin/chromium ]; then
    echo "error: apt-get installed chromium but /usr/bin/chromium is not there" >&2
    exit 1
fi
