#!/usr/bin/env bash
# Make sure bubblewrap is installed: the sandbox for generated discriminator code runs its worker
# inside it and refuses to run generated code without it (docs/decomposition.md). Idempotent.
set -euo pipefail
if command -v bwrap >/dev/null; then
  echo "sandbox: bubblewrap $(bwrap --version | awk '{print $2}') found"
  exit 0
fi
if [ "$(id -u)" != 0 ] || ! command -v apt-get >/dev/null; then
  echo "error: the discriminator sandbox needs bubblewrap; install it (Debian/Ubuntu: apt-get install" \
       "bubblewrap) and rerun." >&2
  exit 1
fi
echo "sandbox: installing bubblewrap"
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq bubblewrap >/dev/null 2>&1 || {
  apt-get update -qq >/dev/null
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq bubblewrap >/dev/null
}
bwrap --version
