#!/usr/bin/env bash
# Make sure a Debian package's command is there, installing the package when it is not (root + apt
# only; otherwise one line saying what to install). Idempotent.
#   ensure_debian_package.sh PACKAGE COMMAND WHAT_NEEDS_IT
# make install: bubblewrap (bwrap), which the sandbox for generated discriminator code runs its worker
# inside and without which it refuses to run generated code (docs/decomposition.md).
# The results page's slow test: chromium, which opens the page headless (tests/harness/test_results_page.py).
set -euo pipefail
if [ $# -ne 3 ]; then
  echo "usage: $0 PACKAGE COMMAND WHAT_NEEDS_IT" >&2
  exit 2
fi
package=$1 command=$2 need=$3
if command -v "$command" >/dev/null; then
  echo "$need: $package found ($("$command" --version 2>/dev/null | head -1))"
  exit 0
fi
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
  echo "error: $need needs $package; install it (Debian/Ubuntu: apt-get install $package) and rerun." >&2
  exit 1
fi
echo "$need: installing $package"
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$package" >/dev/null 2>&1 || {
  apt-get update -qq >/dev/null
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$package" >/dev/null
}
"$command" --version | head -1
