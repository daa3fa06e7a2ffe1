"""Replay a dataset through ``atg replay`` into each control mode, and once as the older format did
(``reset_kwargs`` without the rebuild), and write the success rates to a JSON file (docs/replay.md);
for each episode a conversion loses, how many steps after its end success would have come.

    python scripts/docs/replay_conversions.py runs/mouse_placement/weighted --out bench/replay_mouse.json

The dataset is copied to a temporary folder first, so it is left as it is.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import atg_maniskill  # noqa: F401  (registers the envs)
from atg_maniskill.demos.replay import replay
from atg_maniskill.files import write_json
from atg_maniskill.stats import wilson_interval

TARGETS = ("pd_joint_pos", "pd_ee_pose", "pd_ee_delta_pose", "pd_joint_delta_pos")


def _format_1_success(folder: Path) -> tuple[int, int]:
    """Successes of ManiSkill's own tool on the dataset with its rebuilds removed from the json."""
    from mani_skill.trajectory import replay_trajectory

    info = json.loads((folder / "trajectory.json").read_text())
    for ep in info["episodes"]:
        ep["reset_kwargs"]["options"].pop("reconfigure", None)
    info.pop("atg_format", None)
    (folder / "trajectory.json").write_text(json.dumps(info))
    replay_trajectory.main(replay_trajectory.parse_args(["--traj-path", str(folder / "trajectory.h5"), "--save-traj"]))
    saved = json.loads((folder / "trajectory.state.pd_joint_pos.physx_cpu.json").read_text())["episodes"]
    return len(saved), len(info["episodes"])


def steps_to_success_after_end(dataset: Path, target: str, episode_id: int, hold: int = 40) -> int | None:
    """Convert one episode as the tool does, then hold the last converted action: the steps until
    success (None if it never comes). Tells a late success from a real failure."""
    import gymnasium as gym
    import h5py
    from mani_skill.trajectory.utils.actions import conversion

    info = json.loads((dataset / "trajectory.json").read_text())
    episode = next(e for e in info["episodes"] if e["episode_id"] == episode_id)
    kwargs = dict(info["env_info"]["env_kwargs"])
    source = gym.make(info["env_info"]["env_id"], **kwargs)
    env = gym.make(info["env_info"]["env_id"], **dict(kwargs, control_mode=target))
    source.reset(**episode["reset_kwargs"])
    env.reset(**episode["reset_kwargs"])
    with h5py.File(dataset / "trajectory.h5", "r") as f:
        actions = f[f"traj_{episode_id}/actions"][()]
    sent = []
    step = env.step
    env.step = lambda action: (sent.append(action), step(action))[1]
    conversion.from_pd_joint_pos(target, actions, source, env)
    env.step = step
    late = next((k for k in range(1, hold + 1) if bool(env.step(sent[-1])[-1]["success"])), None)
    source.close()
    env.close()
    return late


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path, help="folder with trajectory.h5 and trajectory.json")
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write")
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for target in (*TARGETS, "format 1"):
            folder = Path(tmp) / target.replace(" ", "_")
            folder.mkdir()
            for name in ("trajectory.h5", "trajectory.json"):
                shutil.copy(args.dataset / name, folder / name)
            started = time.perf_counter()
            if target == "format 1":
                saved, n = _format_1_success(folder)
            else:
                report = replay(["--traj-path", str(folder / "trajectory.h5"), "-c", target, "--save-traj"])
                saved, n = report["saved"], report["replayed"]
                failed = [e["episode_id"] for e in report["episodes"] if not e["success"]]
            low, high = wilson_interval(saved, n)
            late = (
                {}
                if target in ("format 1", "pd_joint_pos")
                else {i: steps_to_success_after_end(args.dataset, target, i) for i in failed}
            )
            rows.append(
                dict(
                    target=target,
                    saved=saved,
                    episodes=n,
                    rate=saved / n,
                    ci95=[low, high],
                    failed=failed if target != "format 1" else None,
                    steps_to_success_after_end=late,
                    wall_s=round(time.perf_counter() - started, 1),
                )
            )
            print(json.dumps(rows[-1]), flush=True)
    info = json.loads((args.dataset / "trajectory.json").read_text())
    write_json(args.out, dict(dataset=str(args.dataset), env_id=info["env_info"]["env_id"], rows=rows))


if __name__ == "__main__":
    main()
