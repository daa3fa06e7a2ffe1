"""Reading the files users hand us: one exception base for bad input, and guarded readers.

Every error about an input file subclasses ``InputError``; its message is one line that names the
file and the problem. The CLI prints that line and exits with ``EXIT_BAD_INPUT``. Nothing we read is
executable: JSON and safetensors only, never a pickle.
"""

from __future__ import annotations

import difflib
import json
import math
import os
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

EXIT_BAD_INPUT = 2
"""Exit status of every command given a bad input file (argparse's, for bad arguments)."""

MAX_JSON_BYTES = 64 * 2**20
"""The largest JSON file we read (a run's stats or a 10 000-episode dataset's json are far smaller)."""


class InputError(ValueError):
    """A file we were given cannot be used; the message names it and says what is wrong."""


class UsageError(InputError):
    """A command-line option outside what the command can use; the message names the option."""


MAX_SEED = 2**31 - 1
"""Seeds are reset seeds of the simulator's numpy generators: non-negative, below 2**31."""


def check_seed_range(option: str, first: int, count: int) -> None:
    """Seeds ``first .. first + count - 1`` are all valid reset seeds; ``UsageError`` naming ``option``."""
    if first < 0 or first + count - 1 > MAX_SEED:
        raise UsageError(
            f"{option} {first}: seeds must lie in [0, {MAX_SEED}] (this run uses {first} .. {first + count - 1})"
        )


def cap_workers(option: str, workers: int) -> int:
    """``workers`` local processes, at least 1 and at most the machine's cores (with a note)."""
    if workers < 1:
        raise UsageError(f"{option} must be at least 1, got {workers}")
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if workers > cores:
        print(f"note: {option} {workers} is more than this machine's {cores} cores; using {cores}", file=sys.stderr)
        return cores
    return workers


def output_folder(path: Path, option: str, markers: tuple[str, ...]) -> Path:
    """``path`` as a folder this command may write: created if missing; ``UsageError`` if it is a
    file, cannot be created or written, or is a non-empty folder that holds none of ``markers``
    (the files this command leaves there), so another command's data is never overwritten."""
    path = Path(path)
    try:
        if path.exists() and not path.is_dir():
            raise UsageError(f"{option} {path}: is a file, not a folder")
        if path.is_dir() and any(path.iterdir()) and not any((path / m).exists() for m in markers):
            held = sorted(p.name for p in path.iterdir())[:4]
            raise UsageError(
                f"{option} {path}: already holds other data ({', '.join(held)}); choose an empty or new folder"
            )
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".atg-write-probe"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise UsageError(
            f"{option} {str(path)[:120]}{'...' if len(str(path)) > 120 else ''}: cannot be written ({e.strerror})"
        ) from None
    return path


def nearest(key: str, valid: Iterable[str]) -> str:
    """`` (did you mean 'friction'?)`` for a typo of a valid key, else `` (valid: ...)``."""
    valid = sorted(valid)
    close = difflib.get_close_matches(key, valid, n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else f" (valid: {', '.join(valid)})"


def _reject_constant(name: str) -> Any:
    raise ValueError(f"holds {name}, which is not a number JSON allows")


def read_json(path: Path, error: type[InputError] = InputError, max_bytes: int = MAX_JSON_BYTES) -> Any:
    """The parsed JSON of ``path``; ``error`` (naming the file) if it is missing, empty, too large,
    not UTF-8, torn or malformed, or holds NaN / Infinity."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except OSError as e:
        raise error(f"{path}: cannot be read ({e.strerror})") from None
    if size == 0:
        raise error(f"{path}: empty file")
    if size > max_bytes:
        raise error(f"{path}: {size / 2**20:.0f} MiB, more than the {max_bytes / 2**20:.0f} MiB such a file can be")
    try:
        return json.loads(path.read_bytes().decode("utf-8"), parse_constant=_reject_constant)
    except UnicodeDecodeError:
        raise error(f"{path}: not a text file (not UTF-8)") from None
    except json.JSONDecodeError as e:
        torn = e.pos >= len(e.doc.rstrip()) - 1 or e.msg.startswith("Unterminated")
        raise error(
            f"{path}: {'torn (it ends mid-value)' if torn else 'not valid JSON'}: {e.msg} at line {e.lineno}"
        ) from None
    except ValueError as e:
        raise error(f"{path}: {e}") from None


MAX_NPZ_BYTES = 256 * 2**20
"""The most an NPZ file we read may unpack to (a long teleoperation log or a skill library is far less)."""


def read_npz(path: Path, error: type[InputError] = InputError, max_bytes: int = MAX_NPZ_BYTES) -> dict[str, Any]:
    """Every array of an NPZ file as float64, never unpickling; ``error`` for a missing, empty,
    damaged or non-numeric file, or one that would unpack to more than ``max_bytes`` (checked from
    the archive's directory before anything is unpacked)."""
    import zipfile
    import zlib

    import numpy as np

    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise error(f"{path}: empty file")
    try:
        with zipfile.ZipFile(path) as z:
            declared = sum(i.file_size for i in z.infolist())
        if declared > max_bytes:
            raise error(
                f"{path}: unpacks to {declared / 2**20:.0f} MiB, more than the {max_bytes / 2**20:.0f} MiB "
                "such a file can be"
            )
        with np.load(path, allow_pickle=False) as data:
            return {k: np.asarray(data[k], dtype=np.float64) for k in data.files}
    except InputError:
        raise
    except (OSError, ValueError, TypeError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as e:
        raise error(
            f"{path}: not a readable NPZ file ({str(e).splitlines()[0][:100] if str(e) else type(e).__name__})"
        ) from None


def require(
    data: Any, path: Path, fields: dict[str, type | tuple[type, ...]], error: type[InputError] = InputError
) -> None:
    """``data`` is a JSON object holding each of ``fields`` with the given type (finite if a number)."""
    if not isinstance(data, dict):
        raise error(f"{path}: expected a JSON object, found {type(data).__name__}")
    for name, kind in fields.items():
        if name not in data:
            raise error(f"{path}: missing the field {name!r}")
        value = data[name]
        if (
            not isinstance(value, kind)
            or isinstance(value, bool)
            and bool not in (kind if isinstance(kind, tuple) else (kind,))
        ):
            raise error(
                f"{path}: the field {name!r} is {type(value).__name__}, expected "
                f"{' or '.join(k.__name__ for k in (kind if isinstance(kind, tuple) else (kind,)))}"
            )
        if isinstance(value, float) and not math.isfinite(value):
            raise error(f"{path}: the field {name!r} is {value}")
