"""Table-top tasks, one file each (``registration.py`` says how they are registered).

The env classes are importable from here (``from atg_maniskill.envs import ButtonPressingEnv``); each
is loaded, with ManiSkill, the first time it is asked for.
"""

from __future__ import annotations

import importlib

from atg_maniskill.envs.registration import ENV_CLASSES

__all__ = list(ENV_CLASSES)


def __getattr__(name: str):
    if name in ENV_CLASSES:
        return getattr(importlib.import_module(f"atg_maniskill.envs.{ENV_CLASSES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
