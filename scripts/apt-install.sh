# Sourced by ensure-chromium.sh and ensure-egl.sh (`. scripts/apt-install.sh`): defines
#   apt_install PACKAGE...
# which installs Debian/Ubuntu packages with apt-get where apt-get exists and this user is root
# or may sudo without a password (apt's output on stderr), and returns 1 without trying
# anywhere else: nothing is ever installed on a system without apt-get.
apt_install() {
    command -v apt-get >/dev/null 2>&1 || return 1
    _sudo=""
    if [ "$(id -u)" -ne 0 ]; then
        if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
            _sudo="sudo -n"
        else
            return 1
        fi
    fi
    $_sudo apt-get update >&2 || return 1
    DEBIAN_FRONTEND=noninteractive $_sudo apt-get install -y "$@" >&2
}
