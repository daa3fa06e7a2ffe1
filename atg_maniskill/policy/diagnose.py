"""`atg open-loop`: a policy's predicted action chunks against a dataset's recorded ones, with no
simulation, so a failing policy can be diagnosed before (and apart from) rollouts.

At every ``stride``-th step of each episode the policy gets the recorded observation window and
predicts its executed chunk ``draws`` times (different diffusion noise). On the training demos the
error measures fit; on held-out demos, generalization. The spread between draws separates the two
ways a chunk can be wrong: draws that agree and are all off are bias (underfitting); draws that
disagree are the sampler picking between modes (e.g. the two mouse grasps), and their mean, whose
error is reported too, averages them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from atg_maniskill.envs.spec import load_spec
from atg_maniskill.files import write_json
from atg_maniskill.geometry import rotation_from_6d
from atg_maniskill.policy.checkpoint import load_checkpoint
from atg_maniskill.policy.config import OpenLoopConfig
from atg_maniskill.policy.data import PhaseUse, PolicyDataError, load_demos
from atg_maniskill.policy.phase import to_object_frame

BATCH = 512
"""Windows denoised at once."""


def chunk_errors(predicted: np.ndarray, recorded: np.ndarray) -> dict[str, np.ndarray]:
    """Per window and chunk step: position error (m), rotation error (deg), gripper error.
    ``predicted``, ``recorded``: (N, T, 10) actions (position, 6-D rotation, gripper)."""
    R_p, R_r = rotation_from_6d(predicted[..., 3:9]), rotation_from_6d(recorded[..., 3:9])
    cos = (np.einsum("...ij,...ij->...", R_p, R_r) - 1) / 2  # trace(R_pᵀ R_r) = 1 + 2 cos θ
    return dict(
        position_m=np.linalg.norm(predicted[..., :3] - recorded[..., :3], axis=-1),
        rotation_deg=np.rad2deg(np.arccos(np.clip(cos, -1.0, 1.0))),
        gripper=np.abs(predicted[..., 9] - recorded[..., 9]),
    )


def _summary(values: np.ndarray) -> dict[str, float]:
    return dict(mean=float(values.mean()), median=float(np.median(values)), p90=float(np.quantile(values, 0.9)))


def open_loop_error(cfg: OpenLoopConfig) -> dict:
    """The report (also written to ``cfg.out``): errors of the first executed action and of the
    whole chunk, the draws' mean's error, and the spread between draws."""
    if cfg.draws < 1:
        raise ValueError(f"--draws must be at least 1, got {cfg.draws}")
    policy, summary = load_checkpoint(cfg.checkpoint)
    policy.eval()
    pcfg = policy.cfg
    stride = cfg.stride or pcfg.action_horizon
    if stride < 1:
        raise ValueError(f"--stride must be at least 1, got {stride}")
    phase = None
    if policy.phase_source is not None:
        spec = load_spec(summary["task"])
        phase = PhaseUse.for_policy(spec, policy.phase_source, pcfg)
    demos = load_demos(cfg.dataset, summary["objects"], cfg.episodes, pcfg.tcp_in_object_frames, phase)
    if demos.obs[0].shape[1] != policy.obs_dim:
        raise PolicyDataError(
            f"{cfg.dataset}: observations of size {demos.obs[0].shape[1]}; the policy in "
            f"{cfg.checkpoint} takes {policy.obs_dim} (another task?)"
        )
    obs_w, act_w = [], []
    for e, (obs, act) in enumerate(zip(demos.obs, demos.actions)):
        T = len(act)
        for t in range(0, T, stride):
            obs_w.append(obs[np.clip(np.arange(t - pcfg.obs_horizon + 1, t + 1), 0, T - 1)])
            chunk = act[np.clip(np.arange(t, t + pcfg.action_horizon), 0, T - 1)]
            # object-frame actions: errors in the frame, which leaves distances and angles as they are
            act_w.append(chunk if demos.frames is None else to_object_frame(chunk, demos.frames[e][t]))
    obs_w, recorded = torch.as_tensor(np.stack(obs_w)), np.stack(act_w)
    draws = []
    for d in range(cfg.draws):
        generator = torch.Generator().manual_seed(cfg.seed * 1000 + d)
        draws.append(
            np.concatenate([policy.act(obs_w[i : i + BATCH], generator).numpy() for i in range(0, len(obs_w), BATCH)])
        )
    draws = np.stack(draws)  # (draws, N, T_action, 10)
    per_draw = [chunk_errors(p, recorded) for p in draws]
    mean_prediction = chunk_errors(draws.mean(axis=0), recorded)
    spread = np.linalg.norm(draws[..., :3] - draws[..., :3].mean(axis=0), axis=-1).mean(axis=0)  # (N, T)
    report = dict(
        checkpoint=str(cfg.checkpoint),
        dataset=str(cfg.dataset),
        episodes=len(demos.actions),
        windows=len(recorded),
        stride=stride,
        draws=cfg.draws,
        seed=cfg.seed,
        action_horizon=pcfg.action_horizon,
        first_action={k: _summary(np.concatenate([e[k][:, 0] for e in per_draw])) for k in per_draw[0]},
        chunk={k: _summary(np.concatenate([e[k].ravel() for e in per_draw])) for k in per_draw[0]},
        mean_of_draws_chunk={k: _summary(v.ravel()) for k, v in mean_prediction.items()},
        draw_spread_m=_summary(spread.ravel()),
    )
    out = cfg.out or Path(cfg.checkpoint) / f"open-loop-{Path(cfg.dataset).resolve().name}.json"
    write_json(out, report)
    return report
