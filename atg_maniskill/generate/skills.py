"""The skill library as generation reads it (written by `atg decompose`, see decompose/library.py)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atg_maniskill.decompose.allow_list import MAX_SOURCE_CHARS, SandboxError, function_names
from atg_maniskill.decompose.pipeline import discriminator_names
from atg_maniskill.envs.spec import TaskSpec
from atg_maniskill.inputs import InputError, read_json, read_npz, require


class LibraryError(InputError):
    """The skill library is missing or does not belong to the task."""


@dataclass(frozen=True)
class Skill:
    """One object-centric segment of one source demo."""

    key: str  # e.g. "demo1_sub0"
    demo: int
    subtask: int
    object: str
    T_O_E: np.ndarray  # (K, 4, 4) tcp poses in the reference object's frame
    gripper: np.ndarray  # (K,) gripper commands
    T_W_O: np.ndarray  # (4, 4) the object's world pose when the source segment started

    @property
    def initiation(self) -> np.ndarray:
        return self.T_O_E[0]


@dataclass(frozen=True)
class SourceDemo:
    """One whole source demo, for MimicGen's contiguous segments (``generate/segments.py``)."""

    tcp_cmd: np.ndarray  # (T, 4, 4) commanded world tcp poses, one per action
    tcp_pose0: np.ndarray  # (4, 4) the tcp measured before the first action
    gripper: np.ndarray  # (T,)
    ends: np.ndarray  # (K,) each subtask's end (action index at which its discriminator fired)
    object_poses: dict[str, np.ndarray]  # reference object -> (T+1, 4, 4) world poses


@dataclass(frozen=True)
class SkillLibrary:
    folder: Path
    skills: tuple[Skill, ...]
    discriminators: str  # the discriminator source code
    digest: str  # content hash of the library's files
    sources: tuple[SourceDemo, ...] = ()
    """The whole source demos (``source_demos.npz``); empty for a library decomposed before they were kept."""

    def candidates(self, subtask: int) -> list[Skill]:
        return [s for s in self.skills if s.subtask == subtask]


def load_library(folder: Path, spec: TaskSpec) -> SkillLibrary:
    """Read ``library.json`` + ``library.npz`` + ``discriminators.py``; raises ``LibraryError``."""
    folder = Path(folder)
    files = [folder / "library.json", folder / "library.npz", folder / "discriminators.py"]
    missing = [f.name for f in files if not f.is_file()]
    if missing:
        raise LibraryError(
            f"no skill library in {folder} (missing {', '.join(missing)}); run `atg decompose {spec.name}` first"
        )
    source_file = folder / "source_demos.npz"
    digest = hashlib.sha256(b"".join(f.read_bytes() for f in files + [source_file] if f.is_file())).hexdigest()[:16]
    index = read_json(files[0], LibraryError)
    require(index, files[0], {"skills": list}, LibraryError)
    skills = []
    arrays = read_npz(files[1], LibraryError)
    for i, e in enumerate(index["skills"]):
        try:
            require(e, files[0], {"arrays": str, "name": str, "demo": int, "subtask": int, "object": str}, LibraryError)
        except LibraryError as error:
            raise LibraryError(f"{error} (skill {i})") from None
        if not 0 <= e["subtask"] < len(spec.subtasks) or spec.subtasks[e["subtask"]].name != e["name"]:
            raise LibraryError(
                f"{folder}: skill {e['arrays']} ({e['name']}) does not match the subtasks of "
                f"{spec.name} ({', '.join(s.name for s in spec.subtasks)})"
            )
        if e["object"] not in spec.objects:
            raise LibraryError(
                f"{files[0]}: skill {e['arrays']} names unknown object {e['object']!r}; "
                f"{spec.name}'s objects: {', '.join(spec.objects)}"
            )
        key = e["arrays"]
        parts = {}
        for suffix, shape in (("T_O_E", (None, 4, 4)), ("gripper", (None,)), ("T_W_O", (4, 4))):
            a = arrays.get(f"{key}_{suffix}")
            if a is None or a.ndim != len(shape) or any(n is not None and n != m for n, m in zip(shape, a.shape)):
                raise LibraryError(f"{files[1]}: {key}_{suffix} is {'missing' if a is None else f'of shape {a.shape}'}")
            if not np.isfinite(a).all():
                raise LibraryError(f"{files[1]}: {key}_{suffix} holds NaN or inf")
            parts[suffix] = a
        if len(parts["T_O_E"]) == 0 or len(parts["gripper"]) != len(parts["T_O_E"]):
            raise LibraryError(
                f"{files[1]}: {key} has {len(parts['T_O_E'])} poses and {len(parts['gripper'])} gripper commands"
            )
        skills.append(
            Skill(key, e["demo"], e["subtask"], e["object"], parts["T_O_E"], parts["gripper"], parts["T_W_O"])
        )
    for k, sub in enumerate(spec.subtasks):
        if not any(s.subtask == k for s in skills):
            raise LibraryError(f"{folder}: no skill for subtask {k} ({sub.name})")
    sources = _load_sources(source_file, spec, 1 + max(s.demo for s in skills)) if source_file.is_file() else ()
    return SkillLibrary(folder, tuple(skills), _read_discriminators(files[2], spec), digest, sources)


def _read_discriminators(path: Path, spec: TaskSpec) -> str:
    """The library's discriminator code, once it has passed the sandbox's allow-list (wall 1) and
    defines every subtask's function: hostile or broken code is refused here, before any worker."""
    if path.stat().st_size > 4 * MAX_SOURCE_CHARS:
        raise LibraryError(f"{path}: {path.stat().st_size} bytes, more than discriminator code can be")
    try:
        code = path.read_bytes().decode("utf-8")
        defined = function_names(code)
    except UnicodeDecodeError:
        raise LibraryError(f"{path}: not a text file (not UTF-8)") from None
    except SandboxError as e:
        raise LibraryError(f"{path}: refused by the sandbox: {e}") from None
    missing = [n for n in discriminator_names(spec) if n not in defined]
    if missing:
        raise LibraryError(f"{path}: defines no {', '.join(missing)}")
    return code


def _load_sources(path: Path, spec: TaskSpec, demos: int) -> tuple[SourceDemo, ...]:
    arrays = read_npz(path, LibraryError)
    objects = list(dict.fromkeys(sub.object for sub in spec.subtasks))
    sources = []
    for i in range(demos):
        names = ["tcp_cmd", "tcp_pose0", "gripper", "ends"] + [f"object_{o}" for o in objects]
        missing = [n for n in names if f"demo{i}_{n}" not in arrays]
        if missing:
            raise LibraryError(f"{path}: demo {i} lacks {', '.join(missing)}")
        a = {n: arrays[f"demo{i}_{n}"] for n in names}
        T = len(a["tcp_cmd"])
        shapes = dict(
            tcp_cmd=(T, 4, 4),
            tcp_pose0=(4, 4),
            gripper=(T,),
            ends=(len(spec.subtasks),),
            **{f"object_{o}": (T + 1, 4, 4) for o in objects},
        )
        for n, shape in shapes.items():
            if a[n].shape != shape:
                raise LibraryError(f"{path}: demo{i}_{n} has shape {a[n].shape}, expected {shape}")
            if not np.isfinite(a[n]).all():
                raise LibraryError(f"{path}: demo{i}_{n} holds NaN or inf")
        ends = a["ends"]
        if T == 0 or (np.diff(ends) <= 0).any() or ends[0] < 0 or ends[-1] >= T:
            raise LibraryError(f"{path}: demo{i}_ends {ends.tolist()} do not increase within its {T} steps")
        sources.append(
            SourceDemo(
                a["tcp_cmd"], a["tcp_pose0"], a["gripper"], ends.astype(int), {o: a[f"object_{o}"] for o in objects}
            )
        )
    return tuple(sources)
