"""Writing files atomically, the one way every output of the project is written: under a hidden
temporary name beside the final one, then renamed into place, so that a run killed mid-write leaves
the old file or the new one, never half of one; and ``locked``, so that writers in several processes
take turns. Standard library only, so that any layer can use it."""

from __future__ import annotations

import fcntl
import json
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


@contextmanager
def replacing(path: Path, suffix: str = ".tmp") -> Iterator[Path]:
    """The temporary path ``.<name><suffix>`` beside ``path`` (its folder made if missing) to write
    inside the block; renamed onto ``path`` when the block ends without an error. ``suffix`` keeps an
    extension a writer insists on (``.tmp.npz`` for ``np.savez``, ``.tmp.png`` for matplotlib)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}{suffix}")
    yield tmp
    os.replace(tmp, path)


@contextmanager
def locked(lock: Path, waiting: str | None = None) -> Iterator[None]:
    """Hold an exclusive lock on the file ``lock`` (made, with its folder, if missing) for the block: writers
    in other processes that take the same lock wait for it. ``waiting`` is printed if this one must wait."""
    lock = Path(lock)
    lock.parent.mkdir(parents=True, exist_ok=True)
    with lock.open("w") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if waiting:
                print(waiting, file=sys.stderr, flush=True)
            fcntl.flock(f, fcntl.LOCK_EX)
        yield


def write_text(path: Path, text: str) -> None:
    """``text`` at ``path``, atomically."""
    with replacing(path) as tmp:
        tmp.write_text(text)


def write_json(path: Path, data: Any, indent: int | None = 1) -> None:
    """``data`` as JSON (indented unless ``indent`` is None) and a newline at ``path``, atomically."""
    write_text(path, json.dumps(data, indent=indent) + "\n")
