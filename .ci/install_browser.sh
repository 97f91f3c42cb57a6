#!/usr/bin/env bash
# Install Debian's chromium for the browser test of the meshcat page (tests/test_view.py).
#
# Idempotent (does nothing when chromium is already on PATH), quiet, and exits 0 even when
# it cannot install (no apt-get, no root, no network): it says so on stderr, and the browser
# test then skips with the reason, or fails when CI=true (CI must run it). Checked on Debian
# 12: `apt-get install --no-install-recommends chromium` brings everything headless
# rendering needs (SwiftShader is in the package).
set -u

if command -v chromium >/dev/null 2>&1; then
    exit 0
fi

warn() {
    echo "install_browser.sh: $*; the browser test will be skipped (and fail under CI=true)" >&2
}

if ! command -v apt-get >/dev/null 2>&1; then
    warn "no apt-get on this machine"
    exit 0
fi

# sudo resets the environment: DEBIAN_FRONTEND goes through env(1), or a package that asks a
# question (tzdata on a fresh machine) would wait for an answer
if [ "$(id -u)" -eq 0 ]; then
    as_root=(env DEBIAN_FRONTEND=noninteractive)
elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
    as_root=(sudo -n env DEBIAN_FRONTEND=noninteractive)
else
    warn "not root and no password-less sudo"
    exit 0
fi

log=$(mktemp)
# a fresh machine may still be running its first apt job (unattended-upgrades): wait for it
apt_opts=(-o DPkg::Lock::Timeout=300)
if ! "${as_root[@]}" apt-get "${apt_opts[@]}" update -qq >"$log" 2>&1; then
    warn "apt-get update failed ($(tail -n 1 "$log"))"
elif ! "${as_root[@]}" apt-get "${apt_opts[@]}" install -y -qq --no-install-recommends \
        chromium >"$log" 2>&1; then
    warn "apt-get install chromium failed ($(tail -n 1 "$log"))"
elif ! command -v chromium >/dev/null 2>&1; then
    warn "chromium installed but not on PATH"
fi
rm -f "$log"
exit 0
