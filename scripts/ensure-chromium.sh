#!/bin/sh
# Installs Debian's Chromium for the dashboard's browser tests, when missing.
# Usage: scripts/ensure-chromium.sh   (needs root or sudo; a no-op when installed)
set -eu
CHROMIUM=${CHROMIUM:-/usr/bin/chromium}
if [ -x "$CHROMIUM" ]; then
    exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1; then
        SUDO="sudo"
    else
        echo "ensure-chromium: $CHROMIUM is missing and this user cannot install it (no root, no sudo)" >&2
        exit 1
    fi
fi
echo "ensure-chromium: installing chromium with apt-get" >&2
$SUDO apt-get update
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y chromium
"$CHROMIUM" --version
