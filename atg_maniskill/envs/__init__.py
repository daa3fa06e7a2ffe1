"""Table-top tasks, one file each; importing this package registers them."""

from atg_maniskill.envs.beverage_placement import BeveragePlacementEnv
from atg_maniskill.envs.button_pressing import ButtonPressingEnv
from atg_maniskill.envs.cup_hanging import CupHangingEnv
from atg_maniskill.envs.mouse_placement import MousePlacementEnv
from atg_maniskill.envs.storage_box import StorageBoxT0Env, StorageBoxT1Env, StorageBoxT2Env
from atg_maniskill.envs.table_top import EmptyTableEnv, TableTopEnv
from atg_maniskill.envs.tea_pouring import TeaPouringEnv

__all__ = [
    "BeveragePlacementEnv",
    "ButtonPressingEnv",
    "CupHangingEnv",
    "MousePlacementEnv",
    "StorageBoxT0Env",
    "StorageBoxT1Env",
    "StorageBoxT2Env",
    "TeaPouringEnv",
    "EmptyTableEnv",
    "TableTopEnv",
]
