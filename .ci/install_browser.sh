#!/usr/bin/env bash
# Install Debian's chromium for the browser test of the meshcat page (tests/test_view.py).
#
# Idempotent (does nothing when chromium is already on PATH), quiet, and never fails the
# CI run: when it cannot install (no apt-get, no root, no network) it says so on stderr
# and exits 0; the browser test then skips with the reason.
set -u

if command -v chromium >/dev/null 2>&1; then
    exit 0
fi

warn() { echo "install_browser.sh: $*; the browser test will be skipped" >&2; }

if ! command -v apt-get >/dev/null 2>&1; then
    warn "no apt-get on this machine"
    exit 0
fi

if [ "$(id -u)" -eq 0 ]; then
    as_root=()
elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
    as_root=(sudo -n)
else
    warn "not root and no password-less sudo"
    exit 0
fi

export DEBIAN_FRONTEND=noninteractive
log=$(mktemp)
if ! "${as_root[@]}" apt-get update -qq >"$log" 2>&1; then
    warn "apt-get update failed ($(tail -n 1 "$log"))"
elif ! "${as_root[@]}" apt-get install -y -qq --no-install-recommends chromium >"$log" 2>&1; then
    warn "apt-get install chromium failed ($(tail -n 1 "$log"))"
elif ! command -v chromium >/dev/null 2>&1; then
    warn "chromium installed but not on PATH"
fi
rm -f "$log"
exit 0
