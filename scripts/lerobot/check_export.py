"""LeRobot's half of ``make lerobot-check`` (runs in the separate LeRobot 0.4.4 venv, offline): load
each export with ``LeRobotDataset`` and hold it against ``expected.npz``; check a 16-action
``delta_timestamps`` chunk and its padding; decode video frames with PyAV; split the export and delete
an episode with LeRobot's dataset tools; train LeRobot's own
``DiffusionPolicy`` on the object poses for a few hundred steps and check that its loss falls.
Prints one line per check and exits non-zero on the first failure.

    HF_HUB_OFFLINE=1 .lerobot-venv/bin/python scripts/lerobot/check_export.py [ROOT]
"""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets.dataset_tools import delete_episodes, split_dataset
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.utils import dataset_to_policy_features
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.factory import make_policy, make_pre_post_processors

CHUNK = 16
TRAIN_STEPS = 300


def check(condition: bool, what: str) -> None:
    print(("ok    " if condition else "FAIL  ") + what, flush=True)
    if not condition:
        sys.exit(1)


def column(ds: LeRobotDataset, key: str) -> np.ndarray:
    return np.stack([np.asarray(v, dtype=np.float64) for v in ds.hf_dataset[key]])


def check_export(root: Path) -> None:
    expected = np.load(root / "expected.npz")
    ds = LeRobotDataset(f"local/{root.name}", root=root, video_backend="pyav")
    lengths = expected["lengths"]
    check(ds.num_episodes == len(lengths), f"{root.name}: {ds.num_episodes} episodes, as the source")
    check(ds.num_frames == lengths.sum(), f"{root.name}: {ds.num_frames} frames, as the source")
    for key in ("action", "env_action", "state", "env_state"):
        feature = {"state": "observation.state", "env_state": "observation.environment_state"}.get(key, key)
        diff = np.abs(column(ds, feature) - expected[key]).max()
        check(diff < 1e-6, f"{root.name}: {feature} equals the source (max difference {diff:.1e})")
    fps = ds.fps
    chunked = LeRobotDataset(
        f"local/{root.name}",
        root=root,
        video_backend="pyav",
        delta_timestamps={"action": [i / fps for i in range(CHUNK)]},
    )
    last = int(lengths[0]) - 1
    item = chunked[last]
    pad = item["action_is_pad"].numpy()
    check(item["action"].shape == (CHUNK, 8), f"{root.name}: a {CHUNK}-action chunk has shape (16, 8)")
    check(not pad[0] and pad[1:].all(), f"{root.name}: at an episode's last frame, 15 of 16 chunk actions are padding")
    first = chunked[0]
    check(not first["action_is_pad"].any(), f"{root.name}: at its first frame, none is")
    diff = np.abs(first["action"].numpy() - expected["action"][:CHUNK]).max()
    check(diff < 1e-6, f"{root.name}: the chunk holds the episode's next 16 actions (max difference {diff:.1e})")
    if "first_episode_frames" in expected:
        frames = expected["first_episode_frames"]
        for t in (0, len(frames) // 2, len(frames) - 1):
            image = ds[t]["observation.images.global_camera"]
            decoded = (image.permute(1, 2, 0).numpy() * 255).round()
            error = np.abs(decoded - frames[t]).mean()
            check(
                tuple(image.shape) == (3, *frames.shape[1:3]) and error < 6,
                f"{root.name}: video frame {t} decodes as (3, {frames.shape[1]}, {frames.shape[2]}), "
                f"mean error {error:.2f} / 255 against the rendered frame",
            )
        end = ds[ds.num_frames - 1]["observation.images.global_camera"]
        check(tuple(end.shape) == (3, *frames.shape[1:3]), f"{root.name}: the dataset's last video frame decodes")


def check_dataset_tools(root: Path, work: Path) -> None:
    """LeRobot's own dataset tools rewrite the export: a train/val split and an episode deletion (data,
    videos, episode metadata and stats re-indexed), and the results load again."""
    shutil.rmtree(work, ignore_errors=True)
    ds = LeRobotDataset(f"local/{root.name}", root=root, video_backend="pyav")
    lengths = np.load(root / "expected.npz")["lengths"]
    train = [i for i in range(ds.num_episodes) if i % 5]
    val = [i for i in range(ds.num_episodes) if i % 5 == 0]
    parts = split_dataset(ds, {"train": train, "val": val}, output_dir=work / "split")
    for name, episodes in (("train", train), ("val", val)):
        part = LeRobotDataset(f"local/{root.name}_{name}", root=parts[name].root, video_backend="pyav")
        check(
            part.num_episodes == len(episodes) and part.num_frames == lengths[episodes].sum(),
            f"{root.name}: LeRobot's split_dataset gives a {name} split of {part.num_episodes} episodes that loads",
        )
    fewer = delete_episodes(ds, [0], output_dir=work / "deleted", repo_id=f"local/{root.name}_deleted")
    again = LeRobotDataset(f"local/{root.name}_deleted", root=fewer.root, video_backend="pyav")
    image = again[0].get("observation.images.global_camera")
    check(
        again.num_frames == lengths[1:].sum() and (image is None or image.shape[0] == 3),
        f"{root.name}: LeRobot's delete_episodes drops episode 0 ({again.num_frames} frames left, video re-cut)",
    )


def check_training(root: Path) -> None:
    """LeRobot's DiffusionPolicy on observation.state + observation.environment_state."""
    torch.manual_seed(0)
    meta_ds = LeRobotDataset(f"local/{root.name}", root=root, video_backend="pyav")
    cfg = DiffusionConfig(
        device="cpu",
        n_obs_steps=2,
        horizon=16,
        n_action_steps=8,
        down_dims=(64, 128, 256),
        diffusion_step_embed_dim=64,
        num_train_timesteps=100,
    )
    features = dataset_to_policy_features(meta_ds.meta.features)  # LeRobot's reading of our features
    cfg.input_features = {k: features[k] for k in ("observation.state", "observation.environment_state")}
    policy = make_policy(cfg, ds_meta=meta_ds.meta)
    check(
        list(policy.config.output_features) == ["action"]
        and features["observation.environment_state"].type.name == "ENV",
        f"{root.name}: LeRobot reads action as the one action and the object poses as the environment state",
    )
    preprocessor, _ = make_pre_post_processors(policy.config, dataset_stats=meta_ds.meta.stats)
    delta = resolve_delta_timestamps(cfg, meta_ds.meta)
    ds = LeRobotDataset(f"local/{root.name}", root=root, delta_timestamps=delta, video_backend="pyav")
    loader = torch.utils.data.DataLoader(ds, batch_size=32, shuffle=True, drop_last=True)
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-4)
    losses, start, steps = [], time.perf_counter(), iter(())
    policy.train()
    while len(losses) < TRAIN_STEPS:
        try:
            batch = next(steps)
        except StopIteration:
            steps = iter(loader)
            continue
        loss, _ = policy.forward(preprocessor(batch))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    before, after = np.mean(losses[:30]), np.mean(losses[-30:])
    check(
        after < 0.7 * before,
        f"{root.name}: LeRobot's DiffusionPolicy, {TRAIN_STEPS} steps in {time.perf_counter() - start:.0f} s: "
        f"loss {before:.3f} (first 30 steps) -> {after:.3f} (last 30)",
    )


def main() -> None:
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "runs/lerobot-check") / "exports"
    for export in sorted(p for p in root.iterdir() if (p / "meta" / "info.json").is_file()):
        check_export(export)
    check_dataset_tools(root / "button_pressing", root.parent / "tools")
    check_training(root / "storage_box_t0")  # the state-only export: no video to decode while training
    print("lerobot-check: all checks passed")


if __name__ == "__main__":
    main()
