"""``make lerobot-check``'s two halves, as a slow test: our exports load in LeRobot 0.4.4's own
``LeRobotDataset``, its dataset tools rewrite them, and its ``DiffusionPolicy`` learns from them. It
needs the separate LeRobot venv (``scripts/install/ensure_lerobot_venv.sh``, 8 GB), so it skips with
the reason where that venv has not been built, and is never part of ``make test``."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
LEROBOT_PYTHON = REPO / ".lerobot-venv" / "bin" / "python"


def _lerobot_ready() -> bool:
    if not LEROBOT_PYTHON.is_file():
        return False
    return subprocess.run([str(LEROBOT_PYTHON), "-c", "import lerobot"], capture_output=True).returncode == 0


@pytest.mark.slow
@pytest.mark.skipif(not _lerobot_ready(), reason="no LeRobot venv (make lerobot-check builds .lerobot-venv)")
def test_lerobots_loader_tools_and_trainer_take_our_exports(tmp_path):
    prepare = subprocess.run(
        [sys.executable, str(REPO / "scripts/lerobot/prepare_check.py"), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert prepare.returncode == 0, prepare.stderr[-2000:]
    check = subprocess.run(
        [str(LEROBOT_PYTHON), str(REPO / "scripts/lerobot/check_export.py"), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=1800,
        env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    assert check.returncode == 0, check.stdout[-3000:] + check.stderr[-2000:]
    assert "lerobot-check: all checks passed" in check.stdout
    assert "FAIL" not in check.stdout
