"""Render the pictures the README shows: docs/robot.png and docs/tasks/<task>.png (the initial
scene of each task's first source demo, seen by the human render camera)."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from PIL import Image

import atg_maniskill  # noqa: F401
from atg_maniskill.envs.spec import load_spec, task_names

DOCS = Path(__file__).resolve().parents[2] / "docs"


def render(env_id: str, out: Path, options: dict | None = None) -> None:
    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=0, options=options or {})
    image = np.asarray(env.render()[0].cpu().numpy(), dtype=np.uint8)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(out)
    env.close()
    print(f"wrote {out}")


if __name__ == "__main__":
    render("ATG-EmptyTable-v1", DOCS / "robot.png")
    for task in task_names():
        spec = load_spec(task)
        demo = spec.source_demos[0]
        render(
            spec.env_id,
            DOCS / "tasks" / f"{task}.png",
            {"object_poses": {n: list(p) for n, p in demo.object_poses.items()}},
        )
