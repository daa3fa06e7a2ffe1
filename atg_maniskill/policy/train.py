"""`atg train`: DDPM training of the Diffusion Policy on a dataset, resumable, with TensorBoard
logs and optional snapshots; the checkpoint (``checkpoint.py``) holds everything inference needs
(config, normalizers, EMA weights, task, dataset hash)."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from diffusers.optimization import get_cosine_schedule_with_warmup
from diffusers.training_utils import EMAModel
from tqdm import tqdm

from atg_maniskill.demos.dataset_reader import read_dataset_info
from atg_maniskill.envs.spec import spec_for_env
from atg_maniskill.inputs import UsageError, output_folder
from atg_maniskill.policy.checkpoint import CONFIG_FILE, save_checkpoint
from atg_maniskill.policy.config import PolicyConfig, TrainConfig, recipe
from atg_maniskill.policy.data import ACTION_DIM, Demos, PhaseUse, gripper_levels, load_demos, windows
from atg_maniskill.policy.model import DiffusionPolicy, ddpm
from atg_maniskill.policy.phase import PhaseSource
from atg_maniskill.policy.training_state import TrainingRun, restore, training_tensors


def _device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: no CUDA device is available")
    return torch.device(name)


def train(cfg: TrainConfig, policy: PolicyConfig | None = None) -> dict:
    """Train and write the checkpoint into ``cfg.out``; returns the training summary (also in
    config.json). ``policy``: the settings to train with, in place of ``cfg``'s preset and flags (a
    harness job names its whole recipe)."""
    env_id = read_dataset_info(cfg.dataset)["env_info"]["env_id"]
    spec = spec_for_env(env_id)  # one of ours: read_dataset_info checked it
    task = spec.name
    pcfg = policy or recipe(
        cfg.preset,
        iters=cfg.iters,
        tcp_in_object_frames=cfg.tcp_in_object_frames or None,
        phase_cue=cfg.phase_cue or None,
        action_frame=cfg.action_frame,
    )
    phase = None
    if pcfg.uses_phase:
        if cfg.skills is None:
            raise UsageError(
                "--phase-cue and --action-frame object take the subtask in progress from the task's "
                "discriminators: give --skills SKILLS_DIR, the library the dataset was generated from"
            )
        phase = PhaseUse.for_policy(spec, PhaseSource.from_library(cfg.skills, spec), pcfg)
    demos = load_demos(cfg.dataset, list(spec.objects), cfg.demos, pcfg.tcp_in_object_frames, phase)
    for name, value in (
        ("--checkpoint-every", cfg.checkpoint_every),
        ("--snapshot-every", cfg.snapshot_every),
        ("--eval-episodes", cfg.eval_episodes),
    ):
        if value < 0:
            raise UsageError(f"{name} must not be negative, got {value}")
    if cfg.eval_episodes and not cfg.snapshot_every:
        raise UsageError("--eval-episodes evaluates the snapshots: set --snapshot-every too")
    output_folder(cfg.out, "--out", (CONFIG_FILE, TrainingRun.STATE))
    device = _device(cfg.device)
    described = dict(
        task=task,
        env_id=env_id,
        dataset=str(cfg.dataset),
        dataset_hash=demos.digest,
        episodes=len(demos.obs),
        samples=sum(len(a) for a in demos.actions),
        mean_episode_length=demos.mean_length,
        objects=demos.objects,
        obs_dim=int(demos.obs[0].shape[1]),
        policy=asdict(pcfg),
        seed=cfg.seed,
        device=str(device),
    )
    if phase is not None:
        described["phase_source"] = asdict(phase.source)
    run = TrainingRun(
        Path(cfg.out),
        dict(dataset_hash=demos.digest, policy=asdict(pcfg), seed=cfg.seed),
        cfg.checkpoint_every,
        cfg.resume,
        cfg.log,
        cfg.snapshot_every,
        described,
        (cfg.eval_episodes, cfg.eval_workers),
    )
    policy, losses, _ = fit(demos, pcfg, cfg.seed, device, cfg.progress, run)
    policy.phase_source = None if phase is None else phase.source
    wall = run.train_s()
    summary = dict(
        described,
        gripper_levels=policy.gripper_levels,
        train_s=round(wall, 2),
        samples_per_s=pcfg.iters * pcfg.batch_size / wall,
        loss_first=float(np.mean(losses[:10])),
        loss_last=float(np.mean(losses[-10:])),
    )
    save_checkpoint(cfg.out, policy.cpu(), summary)
    run.finish()
    return summary


def fit(
    demos: Demos,
    pcfg: PolicyConfig,
    seed: int = 0,
    device: torch.device | None = None,
    progress: bool = False,
    run: TrainingRun | None = None,
    compile_net: bool = False,
) -> tuple[DiffusionPolicy, list[float], int]:
    """Train from scratch, or on from ``run``'s saved state: (the policy with its EMA weights, the
    loss per iteration, the window count). ``device``: the CPU unless given. ``compile_net``: train
    through ``torch.compile`` (in place, so the weights' names stay; measured by
    bench/training_throughput.py --compile)."""
    device = device or torch.device("cpu")
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    obs_w, act_w = windows(demos, pcfg.obs_horizon, pcfg.pred_horizon)  # (N, T_obs, O), (N, T_pred, A)
    policy = DiffusionPolicy(pcfg, obs_w.shape[-1])
    policy.gripper_levels = gripper_levels(demos)
    policy.obs_norm.fit(obs_w.reshape(-1, obs_w.shape[-1]))
    policy.action_norm.fit(act_w.reshape(-1, ACTION_DIM))
    policy.to(device)
    if compile_net:
        policy.net.compile()
    obs_t, act_t = torch.as_tensor(obs_w, device=device), torch.as_tensor(act_w, device=device)
    optimizer = torch.optim.AdamW(
        policy.net.parameters(), lr=pcfg.lr, betas=(0.95, 0.999), weight_decay=pcfg.weight_decay
    )
    schedule = get_cosine_schedule_with_warmup(optimizer, pcfg.warmup_steps, pcfg.iters)
    ema = EMAModel(policy.net.parameters(), decay=0.9999, use_ema_warmup=True, power=pcfg.ema_power)
    scheduler = ddpm(pcfg)
    losses, start = [], 0
    if run is not None and run.resumed is not None:
        start, losses = restore(run, policy, optimizer, schedule, ema, rng, device)
    if run is not None:
        run.start(start)
    try:
        for it in tqdm(
            range(start, pcfg.iters), initial=start, total=pcfg.iters, desc="train", unit="it", disable=not progress
        ):
            idx = torch.as_tensor(rng.integers(0, len(obs_t), pcfg.batch_size), device=device)
            loss = policy.loss(obs_t[idx], act_t[idx], scheduler)
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            schedule.step()
            ema.step(policy.net.parameters())
            losses.append(loss.item())
            if run is not None:
                run.record(it, losses[-1], schedule.get_last_lr()[0])
                if run.every and (it + 1) % run.every == 0 and it + 1 < pcfg.iters:
                    run.save(
                        it + 1,
                        losses,
                        training_tensors(policy, optimizer, ema),
                        dict(
                            schedule=schedule.state_dict(),
                            ema_step=ema.optimization_step,
                            param_groups=optimizer.state_dict()["param_groups"],
                            numpy_rng=rng.bit_generator.state,
                            train_s=run.train_s(),
                        ),
                    )
                if run.snapshot_every and (it + 1) % run.snapshot_every == 0 and it + 1 < pcfg.iters:
                    ema.store(policy.net.parameters())
                    ema.copy_to(policy.net.parameters())
                    run.snapshot(it + 1, policy)
                    ema.restore(policy.net.parameters())
    except KeyboardInterrupt:
        if run is not None:
            run.abandon()
        raise
    if run is not None:
        run.close()
    ema.copy_to(policy.net.parameters())
    return policy, losses, len(obs_w)
