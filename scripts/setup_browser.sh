#!/usr/bin/env bash
# Installs Debian's Chromium for the headless viewer tests (tests/test_viewer.py, tools/viewer_check.mjs).
# Idempotent: does nothing when /usr/bin/chromium (or $CHROMIUM) is already there. Needs root to install.
# The npm side (playwright-core, three) comes from scripts/setup.sh (npm ci in tools/); this script never
# runs `npx playwright install` (its downloads fail here): playwright-core drives the system Chromium.
set -euo pipefail
CHROMIUM=${CHROMIUM:-/usr/bin/chromium}
if [ -x "$CHROMIUM" ]; then
  echo "setup_browser: $("$CHROMIUM" --version 2>/dev/null || echo "$CHROMIUM") already installed" >&2
  exit 0
fi
if [ "$(id -u)" != 0 ]; then
  echo "setup_browser: $CHROMIUM missing; run as root (sudo $0) or: sudo apt-get install chromium" >&2
  exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq chromium >/dev/null
echo "setup_browser: installed $(/usr/bin/chromium --version 2>/dev/null)" >&2
