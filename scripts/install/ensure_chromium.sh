#!/usr/bin/env bash
# Make sure a headless Chromium is installed: the slow test of `atg report` opens the results page in
# it (tests/harness/test_results_page.py). Debian's package; not part of `make install`. Idempotent.
set -euo pipefail
if command -v chromium >/dev/null; then
  echo "report check: $(chromium --version 2>/dev/null) found"
  exit 0
fi
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
  echo "error: the results page check needs Chromium; install it (Debian: apt-get install chromium)" \
       "and rerun." >&2
  exit 1
fi
echo "report check: installing chromium"
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null 2>&1 || {
  apt-get update -qq >/dev/null
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
}
chromium --version
