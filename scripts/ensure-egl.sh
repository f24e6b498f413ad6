#!/bin/sh
# Makes sure MuJoCo can render offscreen here (stepstone render, the video endpoint, their
# tests): runs stepstone.render's own probe (an EGL context, MUJOCO_GL=egl on a headless
# Linux). If it fails and apt-get exists and this user is root or may sudo without a
# password, it installs Mesa's EGL and software GL drivers (libegl1 libegl-mesa0
# libgl1-mesa-dri) and probes again; anywhere else it says what is missing and exits 1.
# Usage: sh scripts/ensure-egl.sh [PYTHON]     (default .venv/bin/python)
set -eu
PY="${1:-.venv/bin/python}"

probe() {
    "$PY" -c "from stepstone import render; render.check_available()"
}

if probe 2>/dev/null; then
    exit 0
fi

echo "ensure-egl: MuJoCo cannot render; installing Mesa's EGL with apt-get, if this system can" >&2
case "$0" in */*) HERE=${0%/*} ;; *) HERE=. ;; esac  # (no dirname: the tests run it on a bare PATH)
. "$HERE/apt-install.sh"
if apt_install libegl1 libegl-mesa0 libgl1-mesa-dri && probe; then
    exit 0
fi
probe || true
echo "ensure-egl: MuJoCo cannot render offscreen here, so the rendering tests cannot run (see the message above)" >&2
exit 1
