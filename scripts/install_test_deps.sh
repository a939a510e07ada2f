#!/usr/bin/env bash
# System packages the test suite needs beyond the Python ones (pip install -e '.[test]'):
# Debian's chromium, driven headless by the dashboard's browser test through playwright.
# Idempotent and quiet; fails loudly when a package cannot be installed.
# Never downloads a browser of its own (no `playwright install`).
set -euo pipefail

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
