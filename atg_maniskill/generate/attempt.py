"""One trial-and-error attempt (paper IV-C): reset to a random scene, then for every subtask select a
skill, adapt it to the object's pose, bridge to it, execute it, and check its discriminator.

Execution goes through our IK to ``pd_joint_pos`` targets (``demos.expert.TcpDriver``); the recorded
action of the paper is the commanded absolute tcp pose. Failure reasons: ``ik`` (no reachable
candidate, or a pose on the way has no IK solution or needs a branch change), ``subtask:<name>``
(its discriminator did not fire within ``SUBTASK_BUDGET_STEPS`` after the segment), ``timeout``
(the episode step limit, or no task success within ``SUCCESS_BUDGET_STEPS`` after the last subtask).
"""

from __future__ import annotations

import gc
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

import atg_maniskill  # noqa: F401  (registers the envs)
from atg_maniskill.decompose.pipeline import discriminator_names
from atg_maniskill.decompose.sandbox import Sandbox
from atg_maniskill.decompose.state import recording_states
from atg_maniskill.demos.collect import demo_env_kwargs
from atg_maniskill.demos.dataset import Episode, reset_for_recording
from atg_maniskill.demos.expert import ExecutionFailure, TcpDriver
from atg_maniskill.demos.sim_state import joint_velocities
from atg_maniskill.envs.spec import TaskSpec
from atg_maniskill.generate.selection import Weights, adapt, rotation_angle, select
from atg_maniskill.generate.skills import SkillLibrary
from atg_maniskill.generate.transition import plan_transition

SUBTASK_BUDGET_STEPS = 20
"""Control steps (1 s) the subtask's discriminator may still take to fire after its segment ends."""
SUCCESS_BUDGET_STEPS = 40
"""Control steps (2 s) the task may take to succeed after the last subtask (objects settling)."""


@dataclass(frozen=True)
class AttemptOptions:
    """Everything an attempt depends on besides its seed (picklable: sent to workers)."""

    strategy: str = "weighted"
    weights: Weights = Weights()
    action_noise: float = 0.0
    speed_scale: float = 0.5
    randomize_dynamics: bool = True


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


class Attempter:
    """Owns one env and one discriminator sandbox; runs attempts one after another."""

    def __init__(self, spec: TaskSpec, library: SkillLibrary, options: AttemptOptions):
        self.spec, self.library, self.options = spec, library, options
        # Generation records the simulator's state and never reads an observation or a reward, so
        # the env builds neither: that is a third of a button step. Neither mode touches the
        # physics, so the datasets still name the standard kwargs (obs_mode="state") for replay.
        self.env = gym.make(spec.env_id, **lean_env_kwargs(options.randomize_dynamics))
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
        driver = TcpDriver(self.env, self.flag_keys)
        try:
            self._execute(driver, outcome, np.random.default_rng([seed, 1]))
        except ExecutionFailure as e:
            outcome.reason, outcome.detail = e.reason, str(e)
        outcome.steps = len(driver.rec.actions)
        if not outcome.success:
            return outcome, None
        outcome.vel_change_deg_s = _velocity_changes(driver, self.env.unwrapped).round(3).tolist()
        dynamics = {k: dict(v) for k, v in self.env.unwrapped.dynamics.items()}
        episode = Episode(seed, reset_options, "generated", driver.rec, dynamics,
                          extra=dict(attempt=index, skills=outcome.skills, strategy=self.options.strategy))
        return outcome, episode

    def _execute(self, driver: TcpDriver, outcome: Outcome, rng: np.random.Generator) -> None:
        opts, dt = self.options, 1.0 / self.env.unwrapped.control_freq
        gripper = None

        def noisy(poses: np.ndarray) -> np.ndarray:
            if opts.action_noise > 0:
                poses = poses.copy()
                poses[:, :3, 3] += rng.normal(0.0, opts.action_noise, (len(poses), 3))
            return poses

        for k, sub in enumerate(self.spec.subtasks):
            T_W_O = driver.object_world(sub.object)  # observed when the subtask starts (A3)
            chosen, candidates = select(opts.strategy, self.library.candidates(k), T_W_O, driver.T_cmd, driver.q,
                                        driver.T_base_world, rng, opts.weights)
            outcome.penalties.append({c.skill.key: c.penalty for c in candidates if c.penalty is not None})
            if chosen is None:
                raise ExecutionFailure("ik", f"no candidate for {sub.name} is reachable")
            outcome.skills.append(chosen.skill.key)
            outcome.transitions.append(dict(
                trans_m=round(float(np.linalg.norm(chosen.T_W_start[:3, 3] - driver.T_cmd[:3, 3])), 5),
                rot_deg=round(float(np.degrees(rotation_angle(chosen.T_W_start[:3, :3], driver.T_cmd[:3, :3]))), 3)))
            poses, grip = adapt(chosen.skill, T_W_O), chosen.skill.gripper
            hold_gripper = grip[0] if gripper is None else gripper
            transition = plan_transition(driver.T_cmd, poses[0], driver.q, driver.T_base_world, dt, opts.speed_scale)
            driver.follow(noisy(transition), hold_gripper)
            start = len(driver.rec.actions)
            if not driver.done:
                driver.follow(noisy(poses), grip)
            gripper = float(grip[-1])
            if driver.done:
                outcome.success = True
                return
            if not self._fired(driver, k, start, poses[-1], gripper):
                raise ExecutionFailure(f"subtask:{sub.name}", f"its discriminator did not fire within "
                                       f"{SUBTASK_BUDGET_STEPS} steps of the segment's end")
            if driver.done:
                outcome.success = True
                return
        driver.follow(noisy(np.repeat(driver.T_cmd[None], SUCCESS_BUDGET_STEPS, axis=0)), gripper)
        if driver.done:
            outcome.success = True
            return
        raise ExecutionFailure("timeout", f"no task success within {SUCCESS_BUDGET_STEPS} steps of the last subtask")

    def _fired(self, driver: TcpDriver, k: int, start: int, T_hold: np.ndarray, gripper: float) -> bool:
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


def lean_env_kwargs(randomize_dynamics: bool) -> dict:
    """``demo_env_kwargs`` without observations or rewards: what attempts run in."""
    return dict(demo_env_kwargs(randomize_dynamics), obs_mode="none", reward_mode="none")


def _velocity_changes(driver: TcpDriver, env) -> np.ndarray:
    """|qdot_{t+1} - qdot_t| over the arm joints, per step (deg/s), from the simulator's joint
    velocities."""
    name = env.agent.robot.name
    qvel = np.stack([joint_velocities(s, name)[:6] for s in driver.rec.states])
    return np.rad2deg(np.linalg.norm(np.diff(qvel, axis=0), axis=1))
