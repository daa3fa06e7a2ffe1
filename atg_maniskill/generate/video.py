"""MP4s of a run's first successes, rendered by restoring each recorded simulator state (no re-simulation)."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import h5py
import numpy as np
import torch
from mani_skill.utils.visualization.misc import images_to_video
from tqdm import tqdm


def render_videos(run: Path, count: int, fps: int = 20) -> list[Path]:
    """``run``/videos/episode_<i>.mp4 for the first ``count`` episodes of ``run``/trajectory.h5."""
    info = json.loads((run / "trajectory.json").read_text())
    env_info = info["env_info"]
    env = gym.make(env_info["env_id"], **env_info["env_kwargs"], render_mode="rgb_array")
    out, written = run / "videos", []
    with h5py.File(run / "trajectory.h5", "r") as f:
        for ep in tqdm(info["episodes"][:count], desc="videos", unit="video"):
            env.reset(**ep["reset_kwargs"])
            states = f[f"traj_{ep['episode_id']}"]["env_states"]
            arrays = {kind: {name: d[()] for name, d in group.items()} for kind, group in states.items()}
            frames = []
            for t in range(len(next(iter(arrays["actors"].values())))):
                env.unwrapped.set_state_dict(
                    {
                        kind: {name: torch.from_numpy(a[t : t + 1]) for name, a in group.items()}
                        for kind, group in arrays.items()
                    }
                )
                frames.append(np.asarray(env.render()[0].cpu().numpy(), dtype=np.uint8))
            name = f"episode_{ep['episode_id']}"
            images_to_video(frames, str(out), name, fps=fps, verbose=False)
            written.append(out / f"{name}.mp4")
    env.close()
    return written
