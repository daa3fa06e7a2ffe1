"""Declarative task specs (``tasks/<task>.yaml``): objects, subtasks, randomization, expert, prompt.

A new task is an env file plus a spec; everything downstream (demos, decomposition, generation)
reads the spec, never task-specific code. Specs are validated on load: an unknown or missing key
raises ``SpecError`` naming the file and the key.
"""

from __future__ import annotations

import math
import types
import typing
from dataclasses import MISSING, dataclass, field, fields
from functools import cache
from pathlib import Path
from typing import Any

import yaml

from atg_maniskill.envs import limits
from atg_maniskill.inputs import InputError, nearest

SPEC_DIR = Path(__file__).resolve().parents[1] / "task_specs"
MAX_SPEC_BYTES = 2**20


class SpecError(InputError):
    """A task spec is malformed."""


SUBTASK_KINDS = ("press", "grasp", "place", "hang", "pour")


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
    wide_xy_half_range: tuple[float, float] | None = None
    """The ``wide`` layout range's +-half range of x and y (m; issue 35: the paper perturbs objects by
    20-30 cm), out towards the workspace's edges; where not given, the wide range is the default one."""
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
    paper_source_demos: tuple[SourceDemo, ...] = ()
    """Source demos with the paper's diversity (section V-A; ``atg demos --style paper``), where the
    task has them: e.g. the mouse's two grasps tilted so that one passes near a singularity."""
    path: Path = field(default=Path(), compare=False)

    @property
    def success_needs_contact(self) -> bool:
        """Whether the task's success lasts only while the tool holds it: a press (the sprung cap
        comes back up once the gripper lets go), so nothing recorded after it can move away."""
        return self.subtasks[-1].kind == "press"


def _typed(value: Any, hint: Any, where: str) -> Any:
    """``value`` checked against a field's type (tuples from lists); ``SpecError`` naming ``where``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _typed(value, inner, where)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise SpecError(f"{where}: expected a list, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(value)  # the items are built and checked by the caller
        if len(value) != len(args):
            raise SpecError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_typed(v, a, f"{where}[{i}]") for i, (v, a) in enumerate(zip(value, args)))
    if origin is dict or hint is dict:
        if not isinstance(value, dict):
            raise SpecError(f"{where}: expected a mapping, got {type(value).__name__}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SpecError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if hint in (int, str, bool):
        if not isinstance(value, hint) or hint is int and isinstance(value, bool):
            raise SpecError(f"{where}: expected {hint.__name__}, got {value!r}")
        return value
    return value


def _build(cls, data: Any, where: str, **extra):
    if not isinstance(data, dict):
        raise SpecError(f"{where}: expected a mapping, got {type(data).__name__}")
    names = {f.name for f in fields(cls)} - set(extra)
    try:
        limits.check_keys(where, data, names)
    except limits.LimitError as e:
        raise SpecError(str(e)) from None
    required = {f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING}
    missing = required - set(data) - set(extra)
    if missing:
        raise SpecError(f"{where}: missing key(s) {sorted(missing)}")
    hints = typing.get_type_hints(cls)
    values = {k: _typed(v, hints[k], f"{where}.{k}") for k, v in data.items()}
    built = cls(**values, **extra)
    try:
        _check_ranges(built)
    except limits.LimitError as e:
        raise SpecError(f"{where}.{e}") from None
    return built


def _check_ranges(item: Any) -> None:
    """The physical ranges of one spec item (``limits``); ``LimitError('field: problem')``."""
    if isinstance(item, ObjectSpec):
        limits.on_table("xy", *item.xy)
        for key in ("xy_half_range", "wide_xy_half_range"):
            for i, half in enumerate(getattr(item, key) or ()):
                limits.in_range(f"{key}[{i}]", half, 0.0, limits.TABLE_SIZE[i] / 2 - abs(item.xy[i]))
        for i, yaw in enumerate(item.yaw_range):
            limits.in_range(f"yaw_range[{i}]", yaw, -180.0, 180.0)
        if item.yaw_range[0] > item.yaw_range[1]:
            raise limits.LimitError(f"yaw_range: {list(item.yaw_range)} runs backwards")
        limits.in_range("footprint", item.footprint, 0.0, limits.FOOTPRINT_MAX, lo_open=True)
        for key, bounds, lo, hi, lo_open in (
            ("friction", item.friction, 0.0, limits.FRICTION_MAX, False),
            ("mass_scale", item.mass_scale, 0.0, limits.MASS_SCALE_MAX, True),
        ):
            if bounds is not None:
                for i, v in enumerate(bounds):
                    limits.in_range(f"{key}[{i}]", v, lo, hi, lo_open=lo_open)
                if bounds[0] > bounds[1]:
                    raise limits.LimitError(f"{key}: {list(bounds)} runs backwards")
    elif isinstance(item, Waypoint):
        limits.in_range("gripper", item.gripper, -1.0, 1.0)
        limits.in_range("hold", item.hold, 0, 10_000)
        limits.in_range("speed", item.speed, 0.0, 2.0, lo_open=True)
        limits.in_range("rot_speed", item.rot_speed, 0.0, 720.0, lo_open=True)
        for i, v in enumerate(item.xyz):
            limits.in_range(f"xyz[{i}]", v, -2.0, 2.0)
    elif isinstance(item, SubtaskSpec):
        if item.kind not in SUBTASK_KINDS:
            raise limits.LimitError(f"kind: unknown kind {item.kind!r}{nearest(item.kind, SUBTASK_KINDS)}")
        if item.threshold is not None:
            limits.in_range("threshold", item.threshold, 0.0, 1.0, lo_open=True)
    elif isinstance(item, TaskSpec):
        limits.in_range("max_episode_steps", item.max_episode_steps, 1, limits.MAX_EPISODE_STEPS)
        if item.horizon not in ("short", "long"):
            raise limits.LimitError(f"horizon: {item.horizon!r} is not short or long")


def _mapping(value: Any, where: str) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise SpecError(f"{where}: expected a mapping, got {type(value).__name__}")
    return value


def _sequence(value: Any, where: str) -> list:
    if value is None:
        return []
    if not isinstance(value, list):
        raise SpecError(f"{where}: expected a list, got {type(value).__name__}")
    return value


def parse_spec(data: dict, path: Path) -> TaskSpec:
    where = str(path)
    if not isinstance(data, dict):
        raise SpecError(f"{where}: top level must be a mapping")
    data = dict(data)
    objects = {
        name: _build(ObjectSpec, o, f"{where}: objects.{name}", name=str(name))
        for name, o in _mapping(data.pop("objects", None), f"{where}: objects").items()
    }
    subtasks = tuple(
        _build(SubtaskSpec, s, f"{where}: subtasks[{i}]")
        for i, s in enumerate(_sequence(data.pop("subtasks", None), f"{where}: subtasks"))
    )
    expert = {}
    for variant, segments in _mapping(data.pop("expert", None), f"{where}: expert").items():
        segs = []
        for j, seg in enumerate(_sequence(segments, f"{where}: expert.{variant}")):
            loc = f"{where}: expert.{variant}[{j}]"
            seg = _mapping(seg, loc)
            wps = tuple(
                _build(Waypoint, w, f"{loc}.waypoints[{k}]")
                for k, w in enumerate(_sequence(seg.get("waypoints"), f"{loc}.waypoints"))
            )
            segs.append(_build(ExpertSegment, {**seg, "waypoints": wps}, loc))
        expert[variant] = tuple(segs)
    demos = {}
    for key in ("source_demos", "paper_source_demos"):
        demos[key] = []
        given = data.pop(key, None if key == "source_demos" else [])
        for i, d in enumerate(_sequence(given, f"{where}: {key}")):
            loc = f"{where}: {key}[{i}]"
            d = dict(_mapping(d, loc))
            poses = _mapping(d.get("object_poses"), f"{loc}.object_poses")
            d["object_poses"] = {
                k: _typed(v, tuple[float, float, float], f"{loc}.object_poses.{k}") for k, v in poses.items()
            }
            demos[key].append(_build(SourceDemo, d, loc))
    spec = _build(
        TaskSpec,
        data,
        where,
        objects=objects,
        subtasks=subtasks,
        expert=expert,
        source_demos=tuple(demos["source_demos"]),
        paper_source_demos=tuple(demos["paper_source_demos"]),
        path=path,
    )
    _check_references(spec)
    return spec


class _UniqueKeyLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
    """YAML's safe loader (libyaml's where PyYAML has it: eight times faster, and ``import atg_maniskill``
    reads every spec), refusing a key given twice in one mapping (YAML would keep the last)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise SpecError(f"line {key_node.start_mark.line + 1}: the key {key!r} is given twice")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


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
    for key in ("source_demos", "paper_source_demos"):
        for i, d in enumerate(getattr(spec, key)):
            if d.variant not in spec.expert:
                raise SpecError(f"{where}: {key}[{i}] uses unknown expert variant {d.variant!r}")
            for name, pose in d.object_poses.items():
                if name not in spec.objects or len(pose) != 3:
                    raise SpecError(f"{where}: {key}[{i}]: bad object pose {name}: {pose}")


def task_names() -> list[str]:
    return sorted(p.stem for p in SPEC_DIR.glob("*.yaml"))


def spec_for_env(env_id: str) -> TaskSpec | None:
    """The spec of the task whose env is ``env_id``; None for an env that is not one of ours."""
    return next((s for s in map(load_spec, task_names()) if s.env_id == env_id), None)


def load_spec_file(path: Path) -> TaskSpec:
    """A spec from any YAML file (e.g. a copy of a task's spec with a scanned mesh swapped in)."""
    path = Path(path)
    if not path.is_file():
        raise SpecError(f"no spec file {path}")
    if path.stat().st_size > MAX_SPEC_BYTES:
        raise SpecError(f"{path}: {path.stat().st_size / 2**20:.0f} MiB, more than a task spec can be")
    with open(path, encoding="utf-8") as f:
        try:
            data = yaml.load(f, Loader=_UniqueKeyLoader)  # safe: plain data only, no tags that build objects
        except SpecError as e:
            raise SpecError(f"{path}: {e}") from None
        except (yaml.YAMLError, UnicodeDecodeError, TypeError) as e:
            raise SpecError(f"{path}: not valid YAML ({' '.join(str(e).split())[:160]})") from None
    return parse_spec(data, path)


@cache
def load_spec(task: str) -> TaskSpec:
    """The spec of ``task`` (a file stem in ``tasks/``); unknown names list the known ones."""
    path = SPEC_DIR / f"{task}.yaml"
    if not path.is_file():
        raise SpecError(f"unknown task {task!r}; known tasks: {', '.join(task_names())}")
    return load_spec_file(path)
