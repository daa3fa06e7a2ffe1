#!/usr/bin/env bash
# Make sure SAPIEN finds a Vulkan device it supports.
#
# SAPIEN needs descriptorBindingPartiallyBound, which Debian 12's own lavapipe (Mesa 22.3) lacks.
# Mesa >= 23 from the bookworm-backports suite has it. We add that suite by reusing the URI of the
# system's existing Debian source entry (no host name is written here), then install
# mesa-vulkan-drivers from it. Idempotent: a supported device means nothing is done.
set -euo pipefail
PY="${1:-.venv/bin/python}"

probe() {
  "$PY" - <<'PYEOF' 2>/dev/null
import sys, sapien
summary = sapien.render.get_device_summary()
sys.exit(0 if "Supported: 1" in summary else 1)
PYEOF
}

if probe; then
  echo "vulkan: SAPIEN found a supported render device"
  exit 0
fi

codename=""
[ -r /etc/os-release ] && codename=$(. /etc/os-release && echo "${VERSION_CODENAME:-}")
if [ "$codename" != "bookworm" ] || [ "$(id -u)" != 0 ]; then
  echo "error: SAPIEN found no supported Vulkan device. Install a Vulkan driver with" \
       "descriptorBindingPartiallyBound (e.g. Mesa >= 23 lavapipe: mesa-vulkan-drivers) and rerun." >&2
  exit 1
fi

# The URI of the system's Debian entry, from deb822 (.sources) or one-line (.list) files.
uri=$(grep -hE '^URIs:' /etc/apt/sources.list.d/*.sources 2>/dev/null | awk '{print $2}' \
        | grep -vE 'security' | head -n1 || true)
if [ -z "$uri" ]; then
  uri=$(grep -hE '^deb\s' /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null \
          | grep -E '\sbookworm\s' | awk '{print $2}' | head -n1 || true)
fi
if [ -z "$uri" ]; then
  echo "error: no Debian source entry found to reuse for bookworm-backports; add the suite by hand" \
       "and install mesa-vulkan-drivers from it." >&2
  exit 1
fi

list=/etc/apt/sources.list.d/atg-bookworm-backports.list
echo "vulkan: adding bookworm-backports from $uri and installing mesa-vulkan-drivers"
keyring=/usr/share/keyrings/debian-archive-keyring.gpg
opts=""; [ -r "$keyring" ] && opts="[signed-by=$keyring] "
echo "deb ${opts}$uri bookworm-backports main" > "$list"
apt-get update -qq >/dev/null
DEBIAN_FRONTEND=noninteractive apt-get install -y -qq -t bookworm-backports \
  mesa-vulkan-drivers libvulkan1 >/dev/null

if probe; then
  echo "vulkan: SAPIEN found a supported render device"
else
  echo "error: mesa-vulkan-drivers from bookworm-backports is installed but SAPIEN still finds" \
       "no supported Vulkan device (run: $PY -c 'import sapien; print(sapien.render.get_device_summary())')" >&2
  exit 1
fi
