#!/usr/bin/env bash
# System set-up for headless rendering (run as root; idempotent).
#
# What it does, and why:
#   * MiniWorld renders through OpenGL on an EGL surface: installs Mesa's EGL/GL/GLU
#     (libegl1 libegl-mesa0 libgl1-mesa-dri libglu1-mesa).
#   * ManiSkill 3 (SAPIEN) renders through Vulkan. On a machine without a GPU that means
#     Mesa's lavapipe driver, which must be Mesa >= 23 (Debian 12's Mesa 22.3 fails with
#     "failed to find a rendering device"; docs/reference.md §7). On Debian 12 the newer Mesa
#     comes from the bookworm-backports suite, which is added by appending the suite to
#     the existing Debian sources entry (no new host is written); on Debian 13+ the stock
#     package is new enough.
#   * The tests run one command without root's permission override (setpriv, from
#     util-linux: essential on Debian, checked here all the same).
#   * The HTML report's browser test (tests/report/test_report.py) opens the page in
#     Debian's Chromium (package chromium: /usr/bin/chromium), driven by Playwright; no
#     browser is downloaded.
# Nothing else on the system is changed. Re-running it installs nothing new.
set -euo pipefail

die() { echo "setup-system: $*" >&2; exit 2; }
say() { echo "setup-system: $*" >&2; }

export DEBIAN_FRONTEND=noninteractive
GL_PKGS="libegl1 libegl-mesa0 libgl1-mesa-dri libglu1-mesa libgl1 libglx-mesa0"
VK_PKGS="mesa-vulkan-drivers libvulkan1"
TOOL_PKGS="util-linux"
BROWSER_PKGS="chromium"

mesa_vk_ok() {
    local v
    v=$(dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null || true)
    [ -n "$v" ] && dpkg --compare-versions "$v" ge 23
}
all_installed() {
    local p
    for p in "$@"; do
        dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || return 1
    done
}

if all_installed $GL_PKGS $VK_PKGS $TOOL_PKGS $BROWSER_PKGS && mesa_vk_ok; then
    say "Mesa EGL/GL, lavapipe $(dpkg-query -W -f='${Version}' mesa-vulkan-drivers) and Chromium already installed; nothing to do"
    exit 0
fi

[ "$(id -u)" -eq 0 ] || die "must run as root (apt-get installs system packages); try: sudo bash $0"
[ -r /etc/os-release ] || die "cannot read /etc/os-release; this script supports Debian 12 and 13 only"
# shellcheck disable=SC1091
. /etc/os-release
[ "${ID:-}" = "debian" ] || die "this script supports Debian 12/13 only (found '${PRETTY_NAME:-unknown}'); install Mesa EGL and a Mesa >= 23 lavapipe Vulkan driver by hand"
command -v apt-get >/dev/null || die "apt-get not found"

case "${VERSION_ID:-}" in
    12)
        SRC=/etc/apt/sources.list.d/debian.sources
        if [ -f "$SRC" ]; then
            if ! grep -qE '^Suites:.*bookworm-backports' "$SRC"; then
                say "adding the bookworm-backports suite to the existing entry in $SRC"
                cp "$SRC" "$SRC.fgbench.bak"
                # Only the entry that already lists 'bookworm bookworm-updates' (not -security).
                sed -i -E '/^Suites:.*\bbookworm-updates\b/ s/$/ bookworm-backports/' "$SRC"
                grep -qE '^Suites:.*bookworm-backports' "$SRC" \
                    || die "could not find a 'Suites: bookworm bookworm-updates' entry in $SRC to extend"
            fi
        elif [ -f /etc/apt/sources.list ]; then
            if ! grep -qE '^deb .*bookworm-backports' /etc/apt/sources.list; then
                say "adding bookworm-backports next to the existing bookworm line of /etc/apt/sources.list"
                cp /etc/apt/sources.list /etc/apt/sources.list.fgbench.bak
                line=$(grep -m1 -E '^deb [^ ]+ bookworm main' /etc/apt/sources.list) \
                    || die "no 'deb ... bookworm main' line in /etc/apt/sources.list to extend"
                echo "${line/ bookworm / bookworm-backports }" >> /etc/apt/sources.list
            fi
        else
            die "no Debian sources file found (/etc/apt/sources.list.d/debian.sources or /etc/apt/sources.list)"
        fi
        VK_TARGET="-t bookworm-backports"
        ;;
    *)
        VK_TARGET=""
        ;;
esac

say "apt-get update"
apt-get update -qq
say "installing Mesa EGL/GL for MiniWorld: $GL_PKGS"
# shellcheck disable=SC2086
apt-get install -y -qq --no-install-recommends $GL_PKGS $TOOL_PKGS >/dev/null
say "installing the lavapipe Vulkan driver for ManiSkill/SAPIEN: $VK_PKGS ${VK_TARGET}"
# shellcheck disable=SC2086
apt-get install -y -qq --no-install-recommends $VK_TARGET $VK_PKGS >/dev/null
say "installing the browser of the report's test: $BROWSER_PKGS"
# shellcheck disable=SC2086
apt-get install -y -qq --no-install-recommends $BROWSER_PKGS >/dev/null
mesa_vk_ok || die "mesa-vulkan-drivers is $(dpkg-query -W -f='${Version}' mesa-vulkan-drivers) but Mesa >= 23 is needed"
say "done: lavapipe $(dpkg-query -W -f='${Version}' mesa-vulkan-drivers)"
