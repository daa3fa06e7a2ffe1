"""A mapping filled on first use, for session fixtures that build one thing per task only when a test asks."""

from collections.abc import Callable
from typing import Any


class PerTask(dict):
    """task -> ``make(task)``, made the first time a test reads it and kept for the rest."""

    def __init__(self, make: Callable[[str], Any]):
        super().__init__()
        self._make = make

    def __missing__(self, task: str) -> Any:
        self[task] = made = self._make(task)
        return made
