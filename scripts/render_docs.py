"""Render the pictures the README shows (docs/*.png) from the simulated scenes."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from PIL import Image

import atg_maniskill  # noqa: F401

DOCS = Path(__file__).resolve().parents[1] / "docs"


def render(env_id: str, out: Path, **kwargs) -> None:
    env = gym.make(env_id, render_mode="rgb_array", **kwargs)
    env.reset(seed=0)
    frame = env.render()
    image = np.asarray(frame[0].cpu().numpy() if hasattr(frame, "cpu") else frame, dtype=np.uint8)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(out)
    env.close()
    print(f"wrote {out}")


if __name__ == "__main__":
    render("ATG-EmptyTable-v1", DOCS / "robot.png")
