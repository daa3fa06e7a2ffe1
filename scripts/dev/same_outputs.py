"""Compare two outputs of ``fixed_seed_pipeline.sh``: every file's bytes, and where the bytes differ, the
contents -- HDF5 and safetensors arrays exactly, JSON without wall times (keys ending in ``_s``) and with
the two output folders' paths made equal. Exit status 1 when anything differs.

    python scripts/dev/same_outputs.py BEFORE AFTER
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import h5py
import numpy as np
from safetensors.numpy import load_file


def _without_times(value, folders: tuple[Path, Path]):
    if isinstance(value, dict):
        return {k: _without_times(v, folders) for k, v in value.items() if not k.endswith("_s")}
    if isinstance(value, list):
        return [_without_times(v, folders) for v in value]
    if isinstance(value, str):
        return value.replace(str(folders[0]), "OUT").replace(str(folders[1]), "OUT")
    return value


def _arrays(path: Path) -> dict[str, np.ndarray]:
    if path.suffix == ".safetensors":
        return load_file(path)
    out: dict[str, np.ndarray] = {}
    with h5py.File(path) as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


def same_content(a: Path, b: Path, folders: tuple[Path, Path]) -> bool:
    if a.suffix == ".json":
        return _without_times(json.loads(a.read_text()), folders) == _without_times(json.loads(b.read_text()), folders)
    if a.suffix == ".jsonl":
        rows = [[json.loads(line) for line in p.read_text().splitlines()] for p in (a, b)]
        return _without_times(rows[0], folders) == _without_times(rows[1], folders)
    if a.suffix in (".h5", ".safetensors"):
        x, y = _arrays(a), _arrays(b)
        return x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x)
    return False


def main(before: Path, after: Path) -> int:
    names = {p.relative_to(root) for root in (before, after) for p in root.rglob("*") if p.is_file()}
    equal, differ = 0, 0
    for name in sorted(names):
        a, b = before / name, after / name
        if not (a.is_file() and b.is_file()):
            print(f"only in {'before' if a.is_file() else 'after'}: {name}")
            differ += 1
        elif a.read_bytes() == b.read_bytes():
            equal += 1
        elif same_content(a, b, (before, after)):
            print(f"same content, other bytes: {name}")
            equal += 1
        else:
            print(f"DIFFERENT: {name}")
            differ += 1
    print(f"{equal} files equal, {differ} differ")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]).resolve(), Path(sys.argv[2]).resolve()))
