"""Registering the ``ATG-*`` envs with Gymnasium cheaply, and with ManiSkill when one is made.

``import atg_maniskill`` registers every id with Gymnasium from the task specs alone (the env id and
episode length of each ``tasks/*.yaml``), exactly as ManiSkill's ``register_env`` would: the same
``max_episode_steps``, no env checker, ManiSkill's time-limit wrapper. The env modules, and ManiSkill
and SAPIEN with them, are imported at the first ``gym.make`` of one of them (or by ``load_envs``), so
``atg --help`` and every module that does not simulate start in a fraction of a second.
"""

from __future__ import annotations

import importlib
from functools import partial
from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import WrapperSpec

ENV_CLASSES = {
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
"""Each env class -> its module under ``atg_maniskill/envs/`` (a new task adds its class here)."""
ENV_MODULES = tuple(dict.fromkeys(ENV_CLASSES.values()))
"""The modules whose classes carry ``@register_env``."""
EMPTY_TABLE = ("ATG-EmptyTable-v1", 200)
"""The one env without a task spec: its id and episode length."""


def episode_steps() -> dict[str, int]:
    """Every ATG env id -> its ``max_episode_steps`` (from the task specs)."""
    from atg_maniskill.envs.spec import load_spec, task_names

    return dict([EMPTY_TABLE, *((s.env_id, s.max_episode_steps) for s in map(load_spec, task_names()))])


def load_envs() -> None:
    """Import every env module, which registers each env with ManiSkill (and replaces its lazy
    Gymnasium entry with ManiSkill's own). Idempotent."""
    for name in ENV_MODULES:
        importlib.import_module(f"atg_maniskill.envs.{name}")


def make(env_id: str, **kwargs: Any):
    """The lazy entries' ``gym.make`` entry point: ManiSkill's ``make`` once the envs are loaded."""
    load_envs()
    from mani_skill.utils.registration import make as make_registered

    return make_registered(env_id, **kwargs)


def make_vec(env_id: str, **kwargs: Any):
    """The lazy entries' vector entry point: ManiSkill's ``make_vec`` once the envs are loaded."""
    load_envs()
    from mani_skill.utils.registration import make_vec as make_vec_registered

    return make_vec_registered(env_id, **kwargs)


def _is_lazy(env_id: str) -> bool:
    spec = gym.registry.get(env_id)
    return spec is not None and isinstance(spec.entry_point, partial) and spec.entry_point.func is make


def register_lazily() -> None:
    """A Gymnasium entry for every ATG env not registered yet, with ManiSkill's settings."""
    for env_id, steps in episode_steps().items():
        if env_id in gym.registry:
            continue
        gym.register(
            env_id,
            entry_point=partial(make, env_id=env_id),
            vector_entry_point=partial(make_vec, env_id=env_id),
            max_episode_steps=steps,
            disable_env_checker=True,
            additional_wrappers=(
                WrapperSpec(
                    "MSTimeLimit",
                    entry_point="mani_skill.utils.registration:TimeLimitWrapper",
                    kwargs=dict(max_episode_steps=steps),
                ),
            ),
        )


def register_env(uid: str, max_episode_steps: int):
    """ManiSkill's ``register_env`` decorator, after dropping the lazy entry of the same id (so
    Gymnasium does not warn that it is overridden)."""
    from mani_skill.utils.registration import register_env as register_with_mani_skill

    if _is_lazy(uid):
        gym.registry.pop(uid)
    return register_with_mani_skill(uid, max_episode_steps=max_episode_steps)
