#!/usr/bin/env bash
# Makes sure /usr/bin/chromium exists, for the browser test of the HTML replays
# (tests/test_replay_browser.py). Installs Debian's "chromium" package when it
# is missing; does nothing when it is there. Needs root (or sudo) for apt-get.
# Fails (non-zero) if chromium cannot be installed: on a fresh machine the
# browser test must run, not be skipped.
set -euo pipefail

CHROMIUM=${CHROMIUM:-/usr/bin/chromium} # the path tests/test_replay_browser.py uses

if [ -x "$CHROMIUM" ]; then
    exit 0
fi

if [ "$(id -u)" -eq 0 ]; then
    SUDO=()
elif command -v sudo >/dev/null 2>&1; then
    SUDO=(sudo -n)
else
    echo "ensure_chromium: $CHROMIUM is missing and this is not root (no sudo);" \
        "install Debian's chromium package" >&2
    exit 1
fi

if ! command -v apt-get >/dev/null 2>&1; then
    echo "ensure_chromium: $CHROMIUM is missing and there is no apt-get;" \
        "install Chromium at $CHROMIUM" >&2
    exit 1
fi

echo "ensure_chromium: installing Debian's chromium package (for the replay browser test)"
log=$(mktemp)
trap 'rm -f "$log"' EXIT
export DEBIAN_FRONTEND=noninteractive
if ! { "${SUDO[@]}" apt-get update -qq &&
    "${SUDO[@]}" apt-get install -y -qq --no-install-recommends chromium; } >"$log" 2>&1; then
    cat "$log" >&2
    echo "ensure_chromium: apt-get failed to install chromium" >&2
    exit 1
fi

if ! "$CHROMIUM" --version; then
    echo "ensure_chromium: $CHROMIUM was installed but does not run" >&2
    exit 1
fi
