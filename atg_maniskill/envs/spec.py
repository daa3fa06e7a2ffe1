"""Declarative task specs (``tasks/<task>.yaml``): objects, subtasks, randomization, expert, prompt.

A new task is an env file plus a spec; everything downstream (demos, decomposition, generation)
reads the spec, never task-specific code. Specs are validated on load: an unknown or missing key
raises ``SpecError`` naming the file and the key.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml

from atg_maniskill.inputs import InputError

SPEC_DIR = Path(__file__).resolve().parents[1] / "task_specs"
MAX_SPEC_BYTES = 2**20


class SpecError(InputError):
    """A task spec is malformed."""


@dataclass(frozen=True)
class ObjectSpec:
    """One task object and how its initial pose and dynamics are randomized."""

    name: str
    description: str
    xy: tuple[float, float]
    """Nominal position on the table (world frame, m)."""
    yaw: float = 0.0
    """Nominal yaw (deg)."""
    xy_half_range: tuple[float, float] = (0.0, 0.0)
    """Uniform perturbation of x and y: +-half range (m); the paper uses 20-30 cm regions."""
    yaw_range: tuple[float, float] = (0.0, 0.0)
    """Uniform yaw perturbation range (deg), up to +-180."""
    footprint: float = 0.05
    """Radius (m) of a disk that covers the object from above; used to reject overlapping layouts."""
    friction: tuple[float, float] | None = None
    """Static = dynamic friction range sampled per episode when dynamics randomization is on."""
    mass_scale: tuple[float, float] | None = None
    """Range of the factor applied to the nominal mass (and inertia) when dynamics randomization is on."""
    mesh: dict | None = None
    """Real-to-sim: ``{file, scale, origin, mass | density}`` to use a mesh file (e.g. a scan; path
    relative to the spec's folder) instead of the built-in asset (``envs/mesh_assets.py``)."""


@dataclass(frozen=True)
class SubtaskSpec:
    name: str
    object: str
    """The reference object: the skill's poses are stored in its frame."""
    kind: str
    """press | grasp | place | hang | pour: tells the offline discriminator synthesis what to look for."""
    threshold: float | None = None
    """A criterion the task itself states, e.g. for pour the fraction of the contents that must
    end in the target; the env's success check and the discriminator synthesis both use it."""


@dataclass(frozen=True)
class Waypoint:
    """A tcp target in the reference object's frame (pose observed when the subtask starts)."""

    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    """Fixed-axis x-y-z Euler angles (deg) of the tcp in the object frame."""
    gripper: float
    """+1 open, -1 closed, held while moving to the waypoint."""
    hold: int = 0
    """Control steps to stay at the waypoint once reached (e.g. while the gripper closes)."""
    speed: float = 0.25
    """Tcp speed limit on the way to this waypoint (m/s)."""
    rot_speed: float = 90.0
    """Tcp rotation speed limit on the way to this waypoint (deg/s)."""
    relative: bool = False
    """``xyz`` is a world-frame displacement of the tcp from where it is (``rpy`` must be zeros),
    e.g. backing off after letting go."""


@dataclass(frozen=True)
class ExpertSegment:
    subtask: str
    waypoints: tuple[Waypoint, ...]
    carry: str | None = None
    """Object held in the gripper: the waypoints then give its pose (not the tcp's) in the
    reference frame, and the tcp follows through the grasp measured when the segment starts."""


@dataclass(frozen=True)
class SourceDemo:
    """One source demonstration: a fixed initial layout and the expert variant that solves it."""

    variant: str
    object_poses: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    """Object name -> (x, y, yaw_deg); objects left out are sampled from the demo's seed (its index)."""


@dataclass(frozen=True)
class TaskSpec:
    name: str
    env_id: str
    horizon: str
    """short | long (Table III groups tasks by it)."""
    goal: str
    prompt: str
    """The task-specific part of the decomposition prompt (paper IV-A)."""
    objects: dict[str, ObjectSpec]
    subtasks: tuple[SubtaskSpec, ...]
    expert: dict[str, tuple[ExpertSegment, ...]]
    """Variant name -> one waypoint segment per subtask, in subtask order."""
    source_demos: tuple[SourceDemo, ...]
    max_episode_steps: int = 300
    path: Path = field(default=Path(), compare=False)


def _build(cls, data: Any, where: str, **extra):
    if not isinstance(data, dict):
        raise SpecError(f"{where}: expected a mapping, got {type(data).__name__}")
    names = {f.name for f in fields(cls)} - set(extra)
    unknown = set(data) - names
    if unknown:
        raise SpecError(f"{where}: unknown key(s) {sorted(unknown)}; allowed: {sorted(names)}")
    required = {f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING}
    missing = required - set(data) - set(extra)
    if missing:
        raise SpecError(f"{where}: missing key(s) {sorted(missing)}")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    return cls(**values, **extra)


def parse_spec(data: dict, path: Path) -> TaskSpec:
    where = str(path)
    if not isinstance(data, dict):
        raise SpecError(f"{where}: top level must be a mapping")
    data = dict(data)
    objects = {name: _build(ObjectSpec, o, f"{where}: objects.{name}", name=name)
               for name, o in (data.pop("objects", None) or {}).items()}
    subtasks = tuple(_build(SubtaskSpec, s, f"{where}: subtasks[{i}]")
                     for i, s in enumerate(data.pop("subtasks", None) or []))
    expert = {}
    for variant, segments in (data.pop("expert", None) or {}).items():
        segs = []
        for j, seg in enumerate(segments):
            loc = f"{where}: expert.{variant}[{j}]"
            wps = tuple(_build(Waypoint, w, f"{loc}.waypoints[{k}]") for k, w in enumerate(seg.get("waypoints", [])))
            segs.append(_build(ExpertSegment, {**seg, "waypoints": wps}, loc))
        expert[variant] = tuple(segs)
    demos = []
    for i, d in enumerate(data.pop("source_demos", None) or []):
        d = dict(d)
        d["object_poses"] = {k: tuple(v) for k, v in (d.get("object_poses") or {}).items()}
        demos.append(_build(SourceDemo, d, f"{where}: source_demos[{i}]"))
    spec = _build(TaskSpec, data, where, objects=objects, subtasks=subtasks, expert=expert,
                  source_demos=tuple(demos), path=path)
    _check_references(spec)
    return spec


def _check_references(spec: TaskSpec) -> None:
    where = str(spec.path)
    if not spec.subtasks:
        raise SpecError(f"{where}: no subtasks")
    for s in spec.subtasks:
        if s.object not in spec.objects:
            raise SpecError(f"{where}: subtask {s.name!r} names unknown object {s.object!r}")
    order = [s.name for s in spec.subtasks]
    for variant, segs in spec.expert.items():
        if [seg.subtask for seg in segs] != order:
            raise SpecError(f"{where}: expert variant {variant!r} must have one segment per subtask in order {order}")
    for i, d in enumerate(spec.source_demos):
        if d.variant not in spec.expert:
            raise SpecError(f"{where}: source_demos[{i}] uses unknown expert variant {d.variant!r}")
        for name, pose in d.object_poses.items():
            if name not in spec.objects or len(pose) != 3:
                raise SpecError(f"{where}: source_demos[{i}]: bad object pose {name}: {pose}")


def task_names() -> list[str]:
    return sorted(p.stem for p in SPEC_DIR.glob("*.yaml"))


def load_spec_file(path: Path) -> TaskSpec:
    """A spec from any YAML file (e.g. a copy of a task's spec with a scanned mesh swapped in)."""
    path = Path(path)
    if not path.is_file():
        raise SpecError(f"no spec file {path}")
    if path.stat().st_size > MAX_SPEC_BYTES:
        raise SpecError(f"{path}: {path.stat().st_size / 2**20:.0f} MiB, more than a task spec can be")
    with open(path, encoding="utf-8") as f:
        try:
            data = yaml.safe_load(f)  # safe: plain data only, no tags that build objects
        except (yaml.YAMLError, UnicodeDecodeError) as e:
            raise SpecError(f"{path}: not valid YAML ({' '.join(str(e).split())[:160]})") from None
    return parse_spec(data, path)


@lru_cache(maxsize=None)
def load_spec(task: str) -> TaskSpec:
    """The spec of ``task`` (a file stem in ``tasks/``); unknown names list the known ones."""
    path = SPEC_DIR / f"{task}.yaml"
    if not path.is_file():
        raise SpecError(f"unknown task {task!r}; known tasks: {', '.join(task_names())}")
    return load_spec_file(path)
