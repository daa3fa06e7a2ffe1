"""Table-top tasks, one file each (``registration.py`` says how they are registered).

The env classes are importable from here (``from atg_maniskill.envs import ButtonPressingEnv``); each
is loaded, with ManiSkill, the first time it is asked for.
"""

from __future__ import annotations

import importlib

_CLASSES = {
    "BeveragePlacementEnv": "beverage_placement",
    "ButtonPressingEnv": "button_pressing",
    "CupHangingEnv": "cup_hanging",
    "MousePlacementEnv": "mouse_placement",
    "StorageBoxT0Env": "storage_box",
    "StorageBoxT1Env": "storage_box",
    "StorageBoxT2Env": "storage_box",
    "TeaPouringEnv": "tea_pouring",
    "EmptyTableEnv": "table_top",
    "TableTopEnv": "table_top",
}

__all__ = list(_CLASSES)


def __getattr__(name: str):
    if name in _CLASSES:
        return getattr(importlib.import_module(f"atg_maniskill.envs.{_CLASSES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
