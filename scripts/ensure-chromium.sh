#!/bin/sh
# Finds a Chromium-family browser for the dashboard's browser tests (tests/test_dashboard.py)
# and prints its path. Looked for, in order: $STEPSTONE_CHROMIUM, then chromium,
# chromium-browser, google-chrome, google-chrome-stable on PATH (and the macOS app bundles).
# None found: where apt-get exists and this user is root or may sudo without a password, it
# installs Debian's/Ubuntu's `chromium` package; anywhere else it says what to install and
# exits 1. Nothing is ever installed on a system without apt-get.
# Usage: sh scripts/ensure-chromium.sh      (prints the path; exit 0 when one is found)
set -eu

find_chromium() {
    if [ -n "${STEPSTONE_CHROMIUM:-}" ]; then
        if [ -x "$STEPSTONE_CHROMIUM" ] && [ ! -d "$STEPSTONE_CHROMIUM" ]; then
            echo "$STEPSTONE_CHROMIUM"
            return 0
        fi
        echo "ensure-chromium: STEPSTONE_CHROMIUM=$STEPSTONE_CHROMIUM is not an executable file" >&2
        exit 1
    fi
    for name in chromium chromium-browser google-chrome google-chrome-stable; do
        if found=$(command -v "$name" 2>/dev/null); then
            echo "$found"
            return 0
        fi
    done
    for app in "/Applications/Chromium.app/Contents/MacOS/Chromium" \
               "/Applications/Google Chrome.app/Contents/MacOS/Google Chrome"; do
        if [ -x "$app" ]; then
            echo "$app"
            return 0
        fi
    done
    return 1
}

if find_chromium; then
    exit 0
fi

case "$0" in */*) HERE=${0%/*} ;; *) HERE=. ;; esac  # (no dirname: the tests run it on a bare PATH)
echo "ensure-chromium: no Chromium found; installing the chromium package with apt-get, if this system can" >&2
. "$HERE/apt-install.sh"
if apt_install chromium && find_chromium; then
    exit 0
fi

cat >&2 <<'MSG'
ensure-chromium: no Chromium or Google Chrome found, so the dashboard's browser tests
(tests/test_dashboard.py) cannot run. Install one of them, e.g.
  Debian / Ubuntu:  sudo apt-get install chromium   (Ubuntu: chromium-browser)
  Fedora:           sudo dnf install chromium
  Arch:             sudo pacman -S chromium
  macOS:            brew install --cask chromium    (or Google Chrome)
  anywhere:         .venv/bin/playwright install chromium, then set STEPSTONE_CHROMIUM to the browser it prints
or point STEPSTONE_CHROMIUM at any Chromium-based browser's executable.
MSG
exit 1
