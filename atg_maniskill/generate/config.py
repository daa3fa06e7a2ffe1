"""The typed settings of generation, with no heavy imports: ``atg generate --help`` and
``atg selection-report --help`` read them without loading the simulator, the harness plans its jobs
from the methods' ``AttemptOptions`` without it, and every module that names a strategy, a method or
a reading of eq. 1 takes its type from here."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal, get_args

import tyro

Strategy = Literal["weighted", "random", "nearest_object", "nearest_robot"]
"""Skill selection: eq. 1-5 (``selection.py``), or one of MimicGen's three."""
STRATEGIES: tuple[Strategy, ...] = get_args(Strategy)
Method = Literal["autotrialgen", "mimicgen"]
"""The named bundles of settings (``methods.METHODS``, keyed by these names)."""
METHOD_NAMES: tuple[Method, ...] = get_args(Method)
ManipPenalty = Literal["printed", "normalized"]
"""The two readings of eq. 1 (``selection.py``'s docstring)."""
MANIP_PENALTIES: tuple[ManipPenalty, ...] = get_args(ManipPenalty)
DEFAULT_MANIP_PENALTY: ManipPenalty = "normalized"
"""The reading the measurements support (docs/generation.md, "The default"): on cup hanging the
printed reading's 1:1 generates 80 % against the normalized reading's 95 % (p = 0.002)."""
Segments = Literal["object_centric", "contiguous"]
Transition = Literal["ruckig", "interpolate"]
ExecutorName = Literal["ik", "clipped_delta"]
"""The keys of ``executors.EXECUTORS``."""
TABLE3_RATIOS = ((0, 1), (1, 5), (1, 2), (1, 1), (2, 1), (5, 1), (1, 0))
"""lambda_1 (manipulability) : lambda_2 (pose proximity), the paper's seven (Table III)."""


@dataclass(frozen=True)
class Weights:
    """lambda_1 : lambda_2 and alpha, beta of eq. 4 (the paper's defaults: all equal), and the reading
    of eq. 1."""

    lambda_manip: float = 1.0
    lambda_prox: float = 1.0
    alpha: float = 1.0
    beta: float = 1.0
    manip_penalty: ManipPenalty = DEFAULT_MANIP_PENALTY


@dataclass(frozen=True)
class AttemptOptions:
    """Everything an attempt depends on besides its seed (picklable: sent to workers). The defaults
    are our method, ``autotrialgen``; ``generate/methods.py`` names the bundles and cites MimicGen's."""

    strategy: Strategy = "weighted"
    """Skill selection (``selection.STRATEGIES``)."""
    select_per_subtask: bool = True
    """Select for every subtask; False: select a source demo for the first subtask and use its
    segments for all the others (MimicGen's ``select_src_per_subtask=False``)."""
    weights: Weights = Weights()
    segments: Segments = "object_centric"
    """object_centric: the library's skills, free-space approach cut off (ours); contiguous: the whole
    source demo cut at the subtask ends, approach included (MimicGen's, ``generate/segments.py``)."""
    term_offset: tuple[int, int] = (0, 0)
    """Contiguous segments: each non-final end moves later by a uniform draw from this range (steps)."""
    transition: Transition = "ruckig"
    """ruckig: our jerk-limited line timed from the joint limits, with a retreat; interpolate: MimicGen's
    fixed number of interpolated steps from the last target pose."""
    interpolation_steps: int = 5
    """interpolate: poses strictly between the last target and the segment's first (MimicGen's
    ``num_interpolation_steps``)."""
    fixed_steps: int = 0
    """interpolate: steps then held at the segment's first pose (MimicGen's ``num_fixed_steps``)."""
    action_noise: float = 0.0
    """Std of Gaussian noise on each segment step's command, in MimicGen's normalized units
    (x 0.05 m, x 0.5 rad per component; ``executors.POS_CLIP``/``ROT_CLIP``)."""
    noise_in_transitions: bool = False
    """Put ``action_noise`` on the transitions' steps too (ours reaches each object by its transition, so
    only this puts noise on the free-space approach; MimicGen's ``apply_noise_during_interpolation``,
    False there, where the approach is in the segment)."""
    noise_in_segments: bool = True
    """Put ``action_noise`` on the segments' steps (MimicGen's only place for it). False with
    ``noise_in_transitions``: noise on our free-space approach only, the contacts as the source did them."""
    executor: ExecutorName = "ik"
    """ik: our IK, aborting on a branch change; clipped_delta: MimicGen's clipped deltas from the
    measured pose (``generate/executors.py``)."""
    checks: bool = True
    """Check each subtask's discriminator after its segment and stop the attempt when it does not
    fire (ours); False: run every segment to its end and judge only the task (MimicGen's)."""
    speed_scale: float = 0.5
    """ruckig transitions: fraction of the UR10's joint speed (and its square/cube of acceleration/jerk)."""
    randomize_dynamics: bool = True
    layout: str = "default"
    """The objects' randomization ranges (``envs/table_top.LAYOUTS``): default, or wide (issue 35)."""
    hold_after_success: int = 0
    """Control steps recorded after the task first succeeds, the last commanded pose and gripper held,
    so that a policy sees what follows success (0: the demo ends at its first successful step)."""
    retreat_after_success_m: float = 0.0
    """Then the tcp rises this far (m) at ``attempt.RETREAT_SPEED``, recorded too."""

    protective_stop: float = 0.0
    """A twin of a real UR10 controller's stop near a singularity: a commanded configuration whose
    manipulability is below this fraction of P_max fails the attempt as ``singular``, in segments and
    transitions alike, whatever the executor (0: off, the default; issue 35)."""

    @property
    def records_after_success(self) -> bool:
        return bool(self.hold_after_success or self.retreat_after_success_m)


@dataclass
class GenerateConfig:
    """Generate demonstrations by trial and error from a task's skill library (paper IV-C)."""

    task: Annotated[str, tyro.conf.Positional, tyro.conf.arg(metavar="TASK")]
    """Task name (a file stem in tasks/)."""
    num: int = 500
    """Successful demonstrations to keep."""
    method: Method = "autotrialgen"
    """Named bundle of generation settings (generate/methods.py, docs/generation.md): ours, or MimicGen's
    as its code does it. The settings below, when given, replace the method's."""
    strategy: Strategy | None = None
    """Skill selection: weighted manipulability (eq. 1-5), or MimicGen's random / nearest-neighbour
    (default: the method's, weighted / random)."""
    select_per_subtask: bool | None = None
    """Select for every subtask (autotrialgen), or once per episode for all subtasks (mimicgen)."""
    segments: Segments | None = None
    """object_centric: the library's skills (autotrialgen); contiguous: whole source demos cut at the
    subtask ends, approach included (mimicgen)."""
    term_offset: tuple[int, int] | None = None
    """Contiguous segments: range (steps, inclusive) of the random delay of each non-final subtask end
    (autotrialgen 0 0, mimicgen 10 20)."""
    transition: Transition | None = None
    """ruckig: jerk-limited line timed from the joint limits (autotrialgen); interpolate: a fixed step
    count from the last target pose (mimicgen)."""
    interpolation_steps: int | None = None
    """interpolate: interpolated poses per transition (mimicgen: 5)."""
    fixed_steps: int | None = None
    """interpolate: steps held at the segment's first pose after them (mimicgen: 0)."""
    executor: ExecutorName | None = None
    """ik: our IK, a branch change fails the attempt (autotrialgen); clipped_delta: deltas from the
    measured pose clipped to 0.05 m / 0.5 rad per step (mimicgen)."""
    checks: bool | None = None
    """Check each subtask's discriminator and stop when it fails (autotrialgen), or judge only the task (mimicgen)."""
    seed: int = 0
    """Attempt i resets the scene with seed SEED + i."""
    workers: int = 1
    """Parallel workers (processes, or Ray tasks in flight)."""
    lambda_manip: float = 1.0
    """lambda_1 of eq. 4 (manipulability penalty)."""
    lambda_prox: float = 1.0
    """lambda_2 of eq. 4 (pose-proximity penalty)."""
    alpha: float = 1.0
    """Weight of the translation distance in the proximity penalty."""
    beta: float = 1.0
    """Weight of the rotation distance in the proximity penalty."""
    manip_penalty: ManipPenalty = DEFAULT_MANIP_PENALTY
    """Reading of eq. 1: printed = 1 / ((w + eps) P_max), as the paper prints it (7.8 and up); normalized =
    1 - w / P_max, in [0, 1] like the proximity terms, the default (docs/generation.md says why)."""
    max_attempts: int | None = None
    """Stop after this many attempts even if short of NUM (default: 10 x NUM + 20)."""
    action_noise: float | None = None
    """Std of Gaussian noise on every segment step's command in MimicGen's normalized units (x 0.05 m,
    x 0.5 rad per axis) (autotrialgen 0, mimicgen 0.05)."""
    noise_in_transitions: bool | None = None
    """Put the action noise on the transitions' steps too, the free-space approach of autotrialgen's demos
    (default: no, as MimicGen's ``apply_noise_during_interpolation=False``)."""
    noise_in_segments: bool | None = None
    """Put the action noise on the segments' steps (default: yes, MimicGen's only place for it); False
    with --noise-in-transitions True: on the free-space approach only."""
    layout: Literal["default", "wide"] | None = None
    """The objects' randomization ranges: default, or wide (each object's wide_xy_half_range, out
    towards the workspace's edges, as the paper's 20-30 cm; issue 35)."""
    hold_after_success: int | None = None
    """Control steps recorded after the task first succeeds, the last pose held, so that a policy sees
    what follows success (default 0: a demo ends at its first successful step; the paper does not say)."""
    retreat_after_success_m: float | None = None
    """Then the tcp rises this far (m), recorded too (default 0)."""
    protective_stop: float | None = None
    """A twin of a real UR10 controller's stop near a singularity: an attempt whose commanded joints'
    manipulability falls below this fraction of P_max fails as `singular` (default 0: never; issue 35)."""
    speed_scale: float | None = None
    """ruckig transitions: fraction of the UR10's joint speed (and its square/cube of acceleration/jerk)
    (default 0.5)."""
    dynamics: bool = True
    """Randomize object friction and mass per attempt within the spec's ranges."""
    videos: int = 0
    """Render the first K successes to MP4 (videos/ in the output folder)."""
    ray_address: str | None = None
    """Send the attempts to the Ray cluster at this address instead of local processes."""
    skills: Path | None = None
    """Skill library folder (default runs/<task>/skills)."""
    out: Path | None = None
    """Output folder (default runs/<task>/<strategy> for autotrialgen, runs/<task>/<method> otherwise)."""
    progress: bool = True
    """Show a progress bar."""
    adopt: Path | None = None
    """A JSON file of failed attempts that a run with these settings made elsewhere (``{"wall_s": s,
    "outcomes": [...]}``, as the harness writes it from a progress record or a ledger record), committed
    before attempting when the output folder holds none, so that only the other attempts run here."""


@dataclass
class SelectionReportConfig:
    """Recompute a run's skill choices offline at every Table III ratio, under both readings of eq. 1."""

    run: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="RUN_DIR")]
    """A generation run folder (``atg generate --strategy weighted``)."""
    out: Path | None = None
    """Where selection_report.csv / .md / .png go (default: RUN_DIR)."""
