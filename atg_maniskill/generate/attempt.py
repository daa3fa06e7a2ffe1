"""One trial-and-error attempt (paper IV-C): reset to a random scene, then for every subtask select a
skill, adapt it to the object's pose, bridge to it, execute it, and (with ``checks``) check its
discriminator.

How each of those steps is done is set by ``AttemptOptions``, whose named bundles are the methods
(``generate/methods.py``: ours, ``autotrialgen``, and ``mimicgen``). The recorded action of the paper is
the commanded absolute tcp pose, whatever the executor (``generate/executors.py``). Failure reasons:
``ik`` (no reachable candidate, or a pose on the way has no IK solution or needs a branch change: our
executor and transitions only), ``subtask:<name>`` (its discriminator did not fire within
``SUBTASK_BUDGET_STEPS`` after the segment; without checks, the first subtask whose discriminator never
fired in the episode), ``timeout`` (the episode step limit, or no task success within
``SUCCESS_BUDGET_STEPS`` after the last subtask), ``singular`` (with ``protective_stop``: a commanded
configuration too close to a singularity).
"""

from __future__ import annotations

import gc
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from atg_maniskill.decompose.pipeline import discriminator_names
from atg_maniskill.decompose.sandbox import Sandbox
from atg_maniskill.decompose.state import recording_states
from atg_maniskill.demos.collect import demo_env_kwargs
from atg_maniskill.demos.dataset import Episode, reset_for_recording
from atg_maniskill.demos.expert import ExecutionFailure
from atg_maniskill.demos.sim_state import joint_velocities
from atg_maniskill.envs.registration import load_envs
from atg_maniskill.envs.spec import TaskSpec
from atg_maniskill.generate.config import AttemptOptions
from atg_maniskill.generate.executors import EXECUTORS, Executor
from atg_maniskill.generate.segments import contiguous_skill, draw_ends
from atg_maniskill.generate.selection import adapt, select
from atg_maniskill.generate.skills import LibraryError, SkillLibrary
from atg_maniskill.generate.transition import interpolate_transition, plan_transition
from atg_maniskill.geometry import rotation_angle

load_envs()  # here, so that the worker processes forked from this module's import have them

SUBTASK_BUDGET_STEPS = 20
"""Control steps (1 s) the subtask's discriminator may still take to fire after its segment ends."""
RETREAT_SPEED = 0.1
"""m/s (and rad/s) of the recorded rise after success (``config.AttemptOptions.retreat_after_success_m``)."""
SUCCESS_BUDGET_STEPS = 40
"""Control steps (2 s) the task may take to succeed after the last subtask (objects settling). Our
source demos end at their first successful step, where a teleoperated demo runs on a little; both
methods hold the last pose this long for that reason."""


@dataclass
class Outcome:
    """What an attempt did; stored per attempt (json) whether it succeeded or not."""

    index: int
    seed: int
    success: bool
    reason: str | None = None
    detail: str = ""
    steps: int = 0
    skills: list[str] = field(default_factory=list)
    """Key of the source segment each executed subtask used (``demo<i>_sub<k>``)."""
    penalties: list[dict[str, dict]] = field(default_factory=list)
    """Per subtask: candidate key -> its selection terms."""
    transitions: list[dict[str, float]] = field(default_factory=list)
    """Per executed subtask: the transition the choice implies, from the commanded tcp pose to the
    chosen segment's adapted start (``trans_m``, ``rot_deg``)."""
    vel_change_deg_s: list[float] = field(default_factory=list)
    """|qdot_{t+1} - qdot_t| of the arm joints per step (deg/s), for the smoothness metric."""
    held: bool | None = None
    """A success with a recorded after-success: whether the task still held at the demo's last step."""


def check_library(spec: TaskSpec, library: SkillLibrary, options: AttemptOptions) -> None:
    """Raises ``LibraryError`` when the library lacks what the options need."""
    if options.segments == "contiguous" and not library.sources:
        raise LibraryError(
            f"{library.folder}: contiguous segments need the whole source demos "
            f"(source_demos.npz); run `atg decompose {spec.name}` again"
        )


class Attempter:
    """Owns one env and one discriminator sandbox; runs attempts one after another."""

    def __init__(self, spec: TaskSpec, library: SkillLibrary, options: AttemptOptions):
        check_library(spec, library, options)
        self.spec, self.library, self.options = spec, library, options
        # Generation records the simulator's state and never reads an observation or a reward, so
        # the env builds neither: that is a third of a button step. Neither mode touches the
        # physics, so the datasets still name the standard kwargs (obs_mode="state") for replay.
        self.env = gym.make(spec.env_id, **lean_env_kwargs(options.randomize_dynamics, options.layout))
        # Each reset rebuilds the scene, and ManiSkill's rebuild calls gc.collect, which walks every
        # object in the process: 0.25 s with torch and SAPIEN loaded, more than a short attempt's
        # physics. What exists now lives as long as this worker, so keep it out of that walk
        # (gc.freeze): a rebuild then takes 0.02 s, and memory stays flat over 400 rebuilds.
        gc.freeze()
        self.flag_keys = discriminator_names(spec)
        self.sandbox = Sandbox(library.discriminators, self.flag_keys)
        self.objects = list(spec.objects)

    def close(self) -> None:
        self.sandbox.close()
        self.env.close()

    def run(self, index: int, seed: int) -> tuple[Outcome, Episode | None]:
        """Attempt ``index`` of a run, on the scene of ``seed``; never raises ``ExecutionFailure``."""
        outcome = Outcome(index, seed, success=False)
        reset_options = reset_for_recording(self.env, seed)
        driver = EXECUTORS[self.options.executor](self.env, self.flag_keys, self.options.protective_stop)
        try:
            self._execute(driver, outcome, seed)
        except ExecutionFailure as e:
            outcome.reason, outcome.detail = e.reason, str(e)
        outcome.steps = len(driver.rec.actions)
        if not outcome.success:
            return outcome, None
        outcome.vel_change_deg_s = _velocity_changes(driver, self.env.unwrapped).round(3).tolist()
        dynamics = {k: dict(v) for k, v in self.env.unwrapped.dynamics.items()}
        episode = Episode(
            seed,
            reset_options,
            "generated",
            driver.rec,
            dynamics,
            extra=dict(attempt=index, skills=outcome.skills, strategy=self.options.strategy),
        )
        return outcome, episode

    def _execute(self, driver: Executor, outcome: Outcome, seed: int) -> None:
        opts, dt = self.options, 1.0 / self.env.unwrapped.control_freq
        # One random stream per purpose, so that adding one (noise, offsets) leaves the others' draws alone.
        select_rng = np.random.default_rng([seed, 1])
        offset_rng, noise_rng = np.random.default_rng([seed, 2]), np.random.default_rng([seed, 3])

        def noise(steps: int, here: bool) -> np.ndarray | None:
            """The action noise for ``steps`` commands, where the settings put it (drawn only there)."""
            return noise_rng.normal(0.0, opts.action_noise, (steps, 6)) if here and opts.action_noise > 0 else None

        ends = draw_ends(self.library.sources, opts.term_offset, offset_rng) if opts.segments == "contiguous" else None
        gripper, demo = None, None
        T_last_target = driver.T_cmd
        for k, sub in enumerate(self.spec.subtasks):
            T_W_O = driver.object_world(sub.object)  # observed when the subtask starts (A3)
            skills = (
                self.library.candidates(k)
                if ends is None
                else [contiguous_skill(self.library, i, k, ends) for i in range(len(self.library.sources))]
            )
            if demo is not None:
                skills = [s for s in skills if s.demo == demo]
            chosen, candidates = select(
                opts.strategy, skills, T_W_O, driver.T_cmd, driver.q, driver.T_base_world, select_rng, opts.weights
            )
            outcome.penalties.append({c.skill.key: c.penalty for c in candidates if c.penalty is not None})
            if chosen is None:
                raise ExecutionFailure("ik", f"no candidate for {sub.name} is reachable")
            if not opts.select_per_subtask:
                demo = chosen.skill.demo
            outcome.skills.append(chosen.skill.key)
            outcome.transitions.append(
                dict(
                    trans_m=round(float(np.linalg.norm(chosen.T_W_start[:3, 3] - driver.T_cmd[:3, 3])), 5),
                    rot_deg=round(float(np.degrees(rotation_angle(chosen.T_W_start[:3, :3], driver.T_cmd[:3, :3]))), 3),
                )
            )
            poses, grip = adapt(chosen.skill, T_W_O), chosen.skill.gripper
            hold_gripper = grip[0] if gripper is None else gripper
            if opts.transition == "interpolate":
                transition = interpolate_transition(T_last_target, poses[0], opts.interpolation_steps, opts.fixed_steps)
            else:
                transition = plan_transition(
                    driver.T_cmd, poses[0], driver.q, driver.T_base_world, dt, opts.speed_scale
                )
            driver.track(transition, hold_gripper, noise(len(transition), opts.noise_in_transitions))
            start = len(driver.rec.actions)
            if not driver.done:
                driver.track(poses, grip, noise(len(poses), opts.noise_in_segments))
            gripper, T_last_target = float(grip[-1]), poses[-1]
            if driver.done:
                return self._succeeded(driver, outcome)
            if opts.checks and not self._fired(driver, k, start, poses[-1], gripper):
                raise ExecutionFailure(
                    f"subtask:{sub.name}",
                    f"its discriminator did not fire within {SUBTASK_BUDGET_STEPS} steps of the segment's end",
                )
            if driver.done:
                return self._succeeded(driver, outcome)
        driver.track(np.repeat(T_last_target[None], SUCCESS_BUDGET_STEPS, axis=0), gripper)
        if driver.done:
            return self._succeeded(driver, outcome)
        if not opts.checks and (unmet := self._first_unmet(driver)) is not None:
            raise ExecutionFailure(f"subtask:{unmet}", "its discriminator never fired in the episode")
        raise ExecutionFailure("timeout", f"no task success within {SUCCESS_BUDGET_STEPS} steps of the last subtask")

    def _succeeded(self, driver: Executor, outcome: Outcome) -> None:
        """The task has succeeded: record what the options say follows (a hold, a rise), then stop."""
        outcome.success = True
        opts, gripper = self.options, driver.rec.gripper_cmd[-1]
        if opts.hold_after_success:
            driver.follow_on(np.repeat(driver.T_cmd[None], opts.hold_after_success, axis=0), gripper)
        if opts.retreat_after_success_m:
            goal = driver.T_cmd.copy()
            goal[2, 3] += opts.retreat_after_success_m
            driver.follow_on(driver.line(goal, RETREAT_SPEED, RETREAT_SPEED), gripper)
        if opts.records_after_success:
            outcome.held = bool(driver.rec.success[-1])

    def _fired(self, driver: Executor, k: int, start: int, T_hold: np.ndarray, gripper: float) -> bool:
        """Subtask ``k``'s discriminator fires on a state of its segment, or while holding the last pose."""
        rec = driver.rec
        if self.sandbox.evaluate(recording_states(rec, self.objects, start, len(rec.actions)))[:, k].any():
            return True
        for _ in range(SUBTASK_BUDGET_STEPS):
            driver.step(T_hold, gripper)
            t = len(rec.actions)
            if driver.done or self.sandbox.evaluate(recording_states(rec, self.objects, t - 1, t))[0, k]:
                return True
        return False

    def _first_unmet(self, driver: Executor) -> str | None:
        """Without checks: the first subtask whose discriminator never fired (in order) in the episode."""
        rec = driver.rec
        flags = self.sandbox.evaluate(recording_states(rec, self.objects, 0, len(rec.actions)))
        start = 0
        for k, sub in enumerate(self.spec.subtasks):
            hits = np.flatnonzero(flags[start:, k])
            if len(hits) == 0:
                return sub.name
            start += int(hits[0])
        return None


def lean_env_kwargs(randomize_dynamics: bool, layout: str = "default") -> dict:
    """``demo_env_kwargs`` without observations or rewards: what attempts run in."""
    return dict(demo_env_kwargs(randomize_dynamics, layout), obs_mode="none", reward_mode="none")


def _velocity_changes(driver: Executor, env) -> np.ndarray:
    """|qdot_{t+1} - qdot_t| over the arm joints, per step (deg/s), from the simulator's joint
    velocities."""
    name = env.agent.robot.name
    qvel = np.stack([joint_velocities(s, name)[:6] for s in driver.rec.states])
    return np.rad2deg(np.linalg.norm(np.diff(qvel, axis=0), axis=1))
