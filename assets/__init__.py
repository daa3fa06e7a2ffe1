"""Robot and object assets, built by the scripts in ``scripts/``; installed as ``atg_maniskill.assets``."""

from pathlib import Path

ASSET_DIR = Path(__file__).resolve().parent
