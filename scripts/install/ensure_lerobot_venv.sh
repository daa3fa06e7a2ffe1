#!/usr/bin/env bash
# Build, once, the separate Python 3.11 venv in which LeRobot's own loader and trainer check our
# exports (make lerobot-check). LeRobot 0.4.4 needs torch < 2.11 and a torchvision, which cannot sit
# beside the project's CPU torch 2.13, so it gets its own venv: about 8 GB, 15-20 minutes to download.
# Idempotent: a venv that imports lerobot is kept.
set -euo pipefail
VENV=${1:-.lerobot-venv}
if [ -x "$VENV/bin/python" ] && "$VENV/bin/python" -c "import lerobot" 2>/dev/null; then
  echo "lerobot venv: $VENV has lerobot $("$VENV/bin/python" -c 'import importlib.metadata as m; print(m.version("lerobot"))')"
  exit 0
fi
PY311=$(command -v python3.11 || true)
if [ -z "$PY311" ]; then
  echo "error: the LeRobot check needs Python 3.11 (LeRobot 0.4.4's newest supported); none found" >&2
  exit 1
fi
echo "lerobot venv: building $VENV (about 8 GB, 15-20 minutes)"
"$PY311" -m venv "$VENV"
"$VENV/bin/python" -m pip install -q --upgrade pip
"$VENV/bin/python" -m pip install -q torch==2.9.1 torchvision==0.24.1 lerobot==0.4.4
"$VENV/bin/python" -c "import lerobot, torch; print('lerobot venv: lerobot', lerobot.__version__, 'torch', torch.__version__)"
