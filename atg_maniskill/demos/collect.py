"""Collecting expert demonstrations: the spec's source demos, or N re-targeted ones from random seeds."""

from __future__ import annotations

import gc
from pathlib import Path

import gymnasium as gym
import numpy as np
from PIL import Image
from tqdm import tqdm

from atg_maniskill.demos.dataset import Episode, reset_for_recording, write_dataset
from atg_maniskill.demos.expert import ExecutionFailure, TeleopStyle, run_expert
from atg_maniskill.envs.spec import TaskSpec, load_spec
from atg_maniskill.inputs import UsageError

RETARGET_SEED_OFFSET = 1_000_000
"""Re-targeted expert demos use seeds from here on, so they never share a layout with generation
(seeds S + attempt) or policy evaluation."""


class DemoError(RuntimeError):
    """A source demonstration failed: the task, its spec or its expert is broken."""


def demo_env_kwargs(randomize_dynamics: bool = False, layout: str = "default") -> dict:
    """The env settings demos are recorded in (and their datasets name); the layout range only where
    it is not the default, so default datasets name what they always have."""
    kwargs = dict(control_mode="pd_joint_pos", obs_mode="state", randomize_dynamics=randomize_dynamics)
    return kwargs if layout == "default" else dict(kwargs, layout=layout)


DEMO_STYLES = ("scripted", "teleop", "paper")
STYLE_TRIES = 10
"""Draws of the operator's style a teleop-style source demo may take to succeed."""


def attempt(
    env,
    spec: TaskSpec,
    variant: str,
    seed: int,
    options: dict,
    style: TeleopStyle | None = None,
    rng: np.random.Generator | None = None,
) -> Episode:
    """Reset with ``seed``/``options`` (and a scene rebuild) and run the expert; raises ``ExecutionFailure``."""
    options = reset_for_recording(env, seed, options)
    dynamics = {k: dict(v) for k, v in env.unwrapped.dynamics.items()}
    return Episode(seed, options, variant, run_expert(env, spec, variant, style, rng), dynamics)


def global_camera_rgb(env) -> np.ndarray:
    """The global camera's (H, W, 3) uint8 RGB view of the current scene, in any obs mode."""
    unwrapped = env.unwrapped
    unwrapped.scene.update_render()
    camera = unwrapped.scene.sensors["global_camera"]
    camera.capture()
    rgb = camera.get_obs(rgb=True, depth=False, position=False, segmentation=False)["rgb"]
    return rgb[0].cpu().numpy().astype(np.uint8)


def save_scene_image(env, path: Path) -> None:
    """The global camera's view of the current scene (the image the decomposition prompt sends)."""
    Image.fromarray(global_camera_rgb(env)).save(path)


def collect_source(task: str, out: Path, style: str = "scripted", seed: int = 0) -> list[Episode]:
    """The spec's source demonstrations (fixed layouts); every one must succeed. ``style`` teleop
    runs them as an operator would (``expert.TeleopStyle``, drawn from ``seed``), redrawing the
    operator's choices up to ``STYLE_TRIES`` times per demo until it succeeds; ``style`` paper runs
    the spec's ``paper_source_demos`` instead, scripted."""
    if style not in DEMO_STYLES:
        raise ValueError(f"unknown demo style {style!r}; use one of {', '.join(DEMO_STYLES)}")
    spec = load_spec(task)
    demos = spec.paper_source_demos if style == "paper" else spec.source_demos
    if not demos:
        raise UsageError(
            f"--style paper: {task} has no paper-style source demos (no paper_source_demos in {spec.path})"
        )
    kwargs = demo_env_kwargs()
    env = gym.make(spec.env_id, camera="paper", **kwargs)  # the scene image is the paper's camera view
    episodes = []
    for i, demo in enumerate(tqdm(demos, desc=f"{task} source demos", unit="demo")):
        options = {"object_poses": {n: list(p) for n, p in demo.object_poses.items()}}
        for trial in range(1 if style == "scripted" else STYLE_TRIES):
            teleop = (TeleopStyle(), np.random.default_rng([seed, i, trial])) if style == "teleop" else (None, None)
            try:
                episodes.append(attempt(env, spec, demo.variant, i, options, *teleop))
                break
            except ExecutionFailure as e:
                failure = e
        else:
            raise DemoError(
                f"{task}: source demo {i} ({demo.variant}) failed"
                + (f" in all {STYLE_TRIES} teleop draws" if style == "teleop" else "")
                + f": {failure}"
            )
        if i == 0:
            out.mkdir(parents=True, exist_ok=True)
            env.reset(seed=i, options=options)
            save_scene_image(env, out / "scene.png")
    write_dataset(out, spec.env_id, kwargs, spec.max_episode_steps, episodes, [s.name for s in spec.subtasks])
    env.close()
    return episodes


def collect_retargeted(
    task: str,
    num: int,
    seed: int,
    out: Path | None = None,
    max_attempts: int | None = None,
    randomize_dynamics: bool = False,
    progress: bool = True,
) -> tuple[list[Episode], dict[str, int]]:
    """``num`` successful expert demos on random layouts (seeds ``RETARGET_SEED_OFFSET + seed + j``),
    the source demos' expert variants taken in turn. Returns the episodes and failure counts by reason."""
    if num < 1:
        raise ValueError(f"--num must be at least 1, got {num}")
    spec = load_spec(task)
    kwargs = demo_env_kwargs(randomize_dynamics)
    env = gym.make(spec.env_id, **kwargs)
    gc.freeze()  # every reset rebuilds the scene, and each rebuild's gc.collect would walk all of this
    variants = sorted({d.variant for d in spec.source_demos})  # not the paper style's
    max_attempts = max_attempts or 3 * num + 10
    episodes, failures = [], {}
    bar = tqdm(total=num, desc=f"{task} expert demos", unit="demo", disable=not progress)
    for j in range(max_attempts):
        if len(episodes) == num:
            break
        try:
            episodes.append(attempt(env, spec, variants[j % len(variants)], RETARGET_SEED_OFFSET + seed + j, {}))
            bar.update()
        except ExecutionFailure as e:
            failures[e.reason] = failures.get(e.reason, 0) + 1
        bar.set_postfix(attempts=j + 1)
    bar.close()
    env.close()
    if out is not None:
        write_dataset(out, spec.env_id, kwargs, spec.max_episode_steps, episodes, [s.name for s in spec.subtasks])
    return episodes, failures
