#!/usr/bin/env bash
# A headless browser for tests/test_browser.py: Chromium and its WebDriver (Debian/Ubuntu, as
# root). The tests drive it with selenium (the test extra); without it they are skipped.
set -euo pipefail
if command -v chromedriver >/dev/null 2>&1 && { command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1; }; then
  exit 0
fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "installing chromium and chromium-driver with apt-get" >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y -qq chromium chromium-driver >/dev/null 2>&1 || { apt-get update -qq >/dev/null && apt-get install -y -qq chromium chromium-driver >/dev/null; }
  exit 0
fi
echo "error: the browser tests need Chromium and chromedriver (Debian: sudo apt-get install chromium chromium-driver; elsewhere: Chromium or Chrome and the matching chromedriver on PATH)" >&2
exit 1
