"""`atg train`: DDPM training of the Diffusion Policy on a dataset; the checkpoint holds everything
inference needs (config, normalizers, EMA weights, task, dataset hash).

A checkpoint folder holds ``policy.safetensors`` (the weights and the normalizers' buffers) and
``config.json`` (the training summary, with the policy config). Loading parses JSON and safetensors
only, so a checkpoint cannot run code. Checkpoints from before (``policy.pt``, a pickle) are refused;
``atg convert-checkpoint CKPT --trust`` converts one, reading it with torch's restricted unpickler."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
import warnings
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import torch
import tyro
from diffusers import DDIMScheduler, DDPMScheduler
from diffusers.optimization import get_cosine_schedule_with_warmup
from diffusers.training_utils import EMAModel
from tqdm import tqdm

from atg_maniskill.demos.dataset import read_dataset_info
from atg_maniskill.envs.spec import load_spec
from atg_maniskill.inputs import UsageError, nearest, output_folder, read_json, require
from atg_maniskill.policy.data import (
    ACTION_DIM,
    Demos,
    Normalizer,
    PolicyDataError,
    gripper_levels,
    load_demos,
    windows,
)
from atg_maniskill.policy.network import NETWORK_PRESETS, build_network


@dataclass(frozen=True)
class PolicyConfig:
    """Horizons, network and optimisation of one preset (Chi et al.'s settings unless noted)."""

    network: str = "cpu"
    obs_horizon: int = 2
    action_horizon: int = 8
    pred_horizon: int = 16
    train_timesteps: int = 100
    inference_steps: int = 10
    """DDIM steps at inference."""
    iters: int = 3000
    batch_size: int = 256
    lr: float = 1e-4
    weight_decay: float = 1e-6
    warmup_steps: int = 500
    ema_power: float = 0.75
    tcp_in_object_frames: bool = False
    """Add the tcp pose in each object's frame to the observation (data.observation)."""


PRESETS = {
    "smoke": PolicyConfig(network="smoke", iters=300, batch_size=64, lr=1e-3, warmup_steps=20),
    # batch 64 and lr 1e-3: a CPU affords ~1/50 of the paper's sample budget; 8000 iterations are
    # ~24 minutes on 2 cores, and mouse placement still gained from 6000 to 8000 (docs/policy.md)
    "cpu": PolicyConfig(network="cpu", iters=8000, batch_size=64, lr=1e-3, warmup_steps=50),
    "paper": PolicyConfig(network="paper", iters=100_000, batch_size=256, warmup_steps=500),
}


def ddpm(cfg: PolicyConfig) -> DDPMScheduler:
    return DDPMScheduler(
        num_train_timesteps=cfg.train_timesteps,
        beta_schedule="squaredcos_cap_v2",
        clip_sample=True,
        prediction_type="epsilon",
    )


def ddim(cfg: PolicyConfig) -> DDIMScheduler:
    return DDIMScheduler(
        num_train_timesteps=cfg.train_timesteps,
        beta_schedule="squaredcos_cap_v2",
        clip_sample=True,
        prediction_type="epsilon",
        set_alpha_to_one=True,
        steps_offset=0,
    )


class DiffusionPolicy(torch.nn.Module):
    """Normalizers + noise network; ``act`` turns an observation window into an action sequence."""

    def __init__(self, cfg: PolicyConfig, obs_dim: int):
        super().__init__()
        self.cfg, self.obs_dim = cfg, obs_dim
        self.obs_norm, self.action_norm = Normalizer(obs_dim), Normalizer(ACTION_DIM)
        self.net = build_network(cfg.network, ACTION_DIM, cfg.pred_horizon, cfg.obs_horizon * obs_dim)
        self.sampler = ddim(cfg)
        self._traced: dict[tuple, torch.jit.ScriptModule] = {}
        self.gripper_levels: list[float] | None = None
        """The demos' gripper commands (``data.gripper_levels``): ``act`` snaps its prediction to the nearest."""

    def train(self, mode: bool = True) -> DiffusionPolicy:
        self._traced = {}  # weights may change from here on
        return super().train(mode)

    def load_state_dict(self, *args, **kwargs):
        self._traced = {}
        return super().load_state_dict(*args, **kwargs)

    def _denoiser(self, x: torch.Tensor, k: torch.Tensor, cond: torch.Tensor):
        """The noise network for inference. On the CPU, a frozen TorchScript trace with oneDNN fusion:
        at batch 1 the U-Net is some 200 tiny operators, and fusing them takes one evaluation from
        3.5 to 1.7 ms (outputs within 2e-6 of eager). One trace per input shape, dropped when the
        module changes mode or loads weights."""
        if self.training or x.device.type != "cpu":
            return self.net
        key = (tuple(x.shape), tuple(cond.shape))
        if key not in self._traced:
            torch.jit.enable_onednn_fusion(True)  # a global flag, read only by TorchScript graphs
            with warnings.catch_warnings():
                # TorchScript is deprecated upstream, but torch.compile gains only 18 % here; and the
                # trace's shape checks (GroupNorm's) hold because each shape gets its own trace.
                warnings.simplefilter("ignore", DeprecationWarning)
                warnings.simplefilter("ignore", torch.jit.TracerWarning)
                self._traced[key] = torch.jit.freeze(torch.jit.trace(self.net, (x, k, cond)))
        return self._traced[key]

    def loss(self, obs: torch.Tensor, actions: torch.Tensor, scheduler: DDPMScheduler) -> torch.Tensor:
        """obs: (B, T_obs, O), actions: (B, T_pred, A), both raw -> the epsilon-prediction MSE."""
        cond = self.obs_norm.normalize(obs).flatten(1)
        x0 = self.action_norm.normalize(actions)
        noise = torch.randn_like(x0)
        k = torch.randint(0, self.cfg.train_timesteps, (len(x0),), device=x0.device)
        return torch.nn.functional.mse_loss(self.net(scheduler.add_noise(x0, noise, k), k, cond), noise)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """obs: (B, T_obs, O) raw -> actions (B, T_action, A) raw: the executed part of the prediction."""
        if obs.shape[1:] != (self.cfg.obs_horizon, self.obs_dim):
            raise PolicyDataError(
                f"observation window of shape {tuple(obs.shape[1:])}; this policy takes "
                f"({self.cfg.obs_horizon}, {self.obs_dim}) (a checkpoint from another task?)"
            )
        cond = self.obs_norm.normalize(obs).flatten(1)
        x = torch.randn((len(obs), self.cfg.pred_horizon, ACTION_DIM), generator=generator, device=obs.device)
        self.sampler.set_timesteps(self.cfg.inference_steps)
        net = self._denoiser(x, self.sampler.timesteps[:1].expand(len(x)).to(obs.device), cond)
        for k in self.sampler.timesteps:
            eps = net(x, k.expand(len(x)).to(obs.device), cond)
            x = self.sampler.step(eps, k, x).prev_sample
        start = self.cfg.obs_horizon - 1
        actions = self.action_norm.unnormalize(x[:, start : start + self.cfg.action_horizon])
        if self.gripper_levels is not None:
            levels = torch.tensor(self.gripper_levels, dtype=actions.dtype, device=actions.device)
            actions[..., -1] = levels[(actions[..., -1:] - levels).abs().argmin(dim=-1)]
        return actions


@dataclass
class TrainConfig:
    """Train a Diffusion Policy (DDPM, conditional 1-D U-Net) on a dataset folder."""

    dataset: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="DATASET_DIR")]
    """Folder with trajectory.h5 + trajectory.json (source, expert or generated demos)."""
    out: Path
    """Checkpoint folder (policy.safetensors + config.json)."""
    preset: Literal["smoke", "cpu", "paper"] = "cpu"
    """Network size and schedule: smoke (seconds), cpu (minutes on 2 cores), paper (GPU)."""
    demos: int | None = None
    """Use only the first N episodes."""
    seed: int = 0
    iters: int | None = None
    """Override the preset's iteration count."""
    device: Literal["auto", "cpu", "cuda"] = "auto"
    progress: bool = True
    checkpoint_every: int = 500
    """Save the training state (``train_state.*``: weights, optimizer, EMA, schedule, random
    generators) every this many iterations, for --resume; 0: never."""
    resume: bool = False
    """Go on from OUT's training state (same dataset and settings); the result equals an
    uninterrupted run's, bit for bit on the same device."""
    log: bool = True
    """Write TensorBoard event files (loss, learning rate) into OUT: ``tensorboard --logdir OUT``."""
    tcp_in_object_frames: bool = False
    """Add the tcp pose in each object's frame to the observation (every preset leaves it off)."""
    snapshot_every: int = 0
    """Also save the EMA policy every this many iterations as OUT/snapshots/<iteration>/, a
    checkpoint `atg evaluate` takes (for learning curves); 0: never."""
    eval_episodes: int = 0
    """Evaluate each snapshot on this many episodes (`atg evaluate`, seed 0) and log its success to
    TensorBoard (``eval/success_once``); the time it takes is not counted as training time."""
    eval_workers: int = 1
    """Worker processes of those evaluations."""


def _device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: no CUDA device is available")
    return torch.device(name)


def train(cfg: TrainConfig) -> dict:
    """Train and write ``cfg.out``/policy.pt; returns the training summary (also in config.json)."""
    env_id = read_dataset_info(cfg.dataset)["env_info"]["env_id"]
    task = _task_of(env_id)
    spec = load_spec(task)
    pcfg = PRESETS[cfg.preset] if cfg.iters is None else replace(PRESETS[cfg.preset], iters=cfg.iters)
    if cfg.tcp_in_object_frames:
        pcfg = replace(pcfg, tcp_in_object_frames=True)
    demos = load_demos(cfg.dataset, list(spec.objects), cfg.demos, pcfg.tcp_in_object_frames)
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


class TrainingRun:
    """The training state of a run in its checkpoint folder, for resuming, and its TensorBoard log.

    ``train_state.safetensors`` holds every tensor (weights with the normalizers, optimizer moments,
    EMA shadow weights, torch's generator state) and ``train_state.json`` the rest (iteration, losses
    so far, schedule and EMA counters, numpy's generator state, the run's identity), written in that
    order, each atomically; the json names the iteration of the tensors beside it. Neither is a pickle."""

    STATE, TENSORS = "train_state.json", "train_state.safetensors"

    def __init__(
        self,
        out: Path,
        identity: dict,
        every: int,
        resume: bool,
        log: bool,
        snapshot_every: int = 0,
        described: dict | None = None,
        evaluation: tuple[int, int] = (0, 1),
    ):
        self.out, self.identity, self.every, self.log = Path(out), json.loads(json.dumps(identity)), every, log
        self.snapshot_every, self.described, (self.eval_episodes, self.eval_workers) = (
            snapshot_every,
            described or {},
            evaluation,
        )
        self.resumed, self.earlier_s, self.paused_s = None, 0.0, 0.0
        self.started = time.perf_counter()
        if resume:
            if not (self.out / self.STATE).is_file():
                raise CheckpointError(
                    f"--resume: no training state in {self.out} ({self.STATE}); train without --resume"
                )
            state = read_json(self.out / self.STATE, CheckpointError, 64 * MAX_CONFIG_BYTES)
            require(
                state,
                self.out / self.STATE,
                dict(identity=dict, iteration=int, losses=list, rest=dict),
                CheckpointError,
            )
            if state["identity"] != self.identity:
                changed = sorted(k for k in self.identity if state["identity"].get(k) != self.identity[k])
                raise CheckpointError(
                    f"{self.out / self.STATE}: a training run with other settings "
                    f"({', '.join(changed)} differ); train without --resume or into another folder"
                )
            self.resumed = state
            self.earlier_s = float(state["rest"].get("train_s", 0.0))
        self.writer = None

    def train_s(self) -> float:
        """Training time so far, over every process of the run (resumed ones included), evaluations excluded."""
        return self.earlier_s + time.perf_counter() - self.started - self.paused_s

    def snapshot(self, iteration: int, policy: DiffusionPolicy) -> None:
        """Save ``policy`` (holding the EMA weights) as a checkpoint in snapshots/<iteration>/, and
        evaluate and log it if asked to."""
        folder = self.out / "snapshots" / f"{iteration:07d}"
        save_checkpoint(
            folder,
            policy,
            dict(
                self.described,
                gripper_levels=policy.gripper_levels,
                iteration=iteration,
                train_s=round(self.train_s(), 2),
            ),
        )
        if not self.eval_episodes:
            return
        from atg_maniskill.policy.rollout import EvaluateConfig, evaluate

        paused = time.perf_counter()
        report = evaluate(
            EvaluateConfig(folder, episodes=self.eval_episodes, workers=self.eval_workers, progress=False)
        )
        if self.writer is not None:
            self.writer.add_scalar("eval/success_once", report["success_once"], iteration)
            self.writer.add_scalar("eval/success_at_end", report["success_at_end"], iteration)
        self.paused_s += time.perf_counter() - paused

    def start(self, iteration: int):
        if self.log:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(log_dir=str(self.out), purge_step=iteration)

    def record(self, iteration: int, loss: float, lr: float) -> None:
        if self.writer is not None:
            self.writer.add_scalar("train/loss", loss, iteration)
            self.writer.add_scalar("train/lr", lr, iteration)

    def save(self, iteration: int, losses: list[float], tensors: dict[str, torch.Tensor], rest: dict) -> None:
        from safetensors.torch import save_file

        self.out.mkdir(parents=True, exist_ok=True)
        tmp = self.out / f".{self.TENSORS}.tmp"
        save_file({k: v.detach().cpu().contiguous() for k, v in tensors.items()}, str(tmp))
        os.replace(tmp, self.out / self.TENSORS)
        tmp = self.out / f".{self.STATE}.tmp"
        tmp.write_text(json.dumps(dict(identity=self.identity, iteration=iteration, losses=losses, rest=rest)))
        os.replace(tmp, self.out / self.STATE)
        if self.writer is not None:
            self.writer.flush()

    def load_tensors(self) -> dict[str, torch.Tensor]:
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        try:
            return load_file(str(self.out / self.TENSORS))
        except (SafetensorError, OSError, ValueError) as e:
            raise CheckpointError(
                f"{self.out / self.TENSORS}: not a readable safetensors file ({str(e).splitlines()[0]})"
            ) from None

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()

    def finish(self) -> None:
        """The run is done and its checkpoint written: its training state is no longer needed."""
        for name in (self.STATE, self.TENSORS):
            (self.out / name).unlink(missing_ok=True)


def _training_tensors(policy, optimizer, ema) -> dict[str, torch.Tensor]:
    tensors = {f"policy.{k}": v for k, v in policy.state_dict().items()}
    for i, moments in optimizer.state_dict()["state"].items():
        tensors.update({f"optimizer.{i}.{k}": torch.as_tensor(v) for k, v in moments.items()})
    tensors.update({f"ema.{i}": t for i, t in enumerate(ema.shadow_params)})
    tensors["torch_rng"] = torch.get_rng_state()
    return tensors


def fit(
    demos: Demos,
    pcfg: PolicyConfig,
    seed: int = 0,
    device: torch.device | None = None,
    progress: bool = False,
    run: TrainingRun | None = None,
) -> tuple[DiffusionPolicy, list[float], int]:
    """Train from scratch, or on from ``run``'s saved state: (the policy with its EMA weights, the
    loss per iteration, the window count). ``device``: the CPU unless given."""
    device = device or torch.device("cpu")
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    obs_w, act_w = windows(demos, pcfg.obs_horizon, pcfg.pred_horizon)  # (N, T_obs, O), (N, T_pred, A)
    policy = DiffusionPolicy(pcfg, obs_w.shape[-1])
    policy.gripper_levels = gripper_levels(demos)
    policy.obs_norm.fit(obs_w.reshape(-1, obs_w.shape[-1]))
    policy.action_norm.fit(act_w.reshape(-1, ACTION_DIM))
    policy.to(device)
    obs_t, act_t = torch.as_tensor(obs_w, device=device), torch.as_tensor(act_w, device=device)
    optimizer = torch.optim.AdamW(
        policy.net.parameters(), lr=pcfg.lr, betas=(0.95, 0.999), weight_decay=pcfg.weight_decay
    )
    schedule = get_cosine_schedule_with_warmup(optimizer, pcfg.warmup_steps, pcfg.iters)
    ema = EMAModel(policy.net.parameters(), decay=0.9999, use_ema_warmup=True, power=pcfg.ema_power)
    scheduler = ddpm(pcfg)
    losses, start = [], 0
    if run is not None and run.resumed is not None:
        start, losses = _restore(run, policy, optimizer, schedule, ema, rng, device)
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
                        _training_tensors(policy, optimizer, ema),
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
    finally:
        if run is not None:
            run.close()
    ema.copy_to(policy.net.parameters())
    return policy, losses, len(obs_w)


def _restore(run: TrainingRun, policy, optimizer, schedule, ema, rng, device) -> tuple[int, list[float]]:
    """Put the saved training state back in place; returns (its iteration, its losses)."""
    state, tensors = run.resumed, run.load_tensors()
    where = run.out / run.TENSORS
    try:
        policy.load_state_dict({k[len("policy.") :]: v for k, v in tensors.items() if k.startswith("policy.")})
        opt = optimizer.state_dict()
        opt["param_groups"] = state["rest"]["param_groups"]
        for i in opt["param_groups"][0]["params"]:
            opt["state"][i] = {
                k.split(".", 2)[2]: v.to(device) for k, v in tensors.items() if k.startswith(f"optimizer.{i}.")
            }
        optimizer.load_state_dict(opt)
        ema.shadow_params = [tensors[f"ema.{i}"].to(device) for i in range(len(ema.shadow_params))]
        ema.optimization_step = int(state["rest"]["ema_step"])
        schedule.load_state_dict(state["rest"]["schedule"])
        torch.set_rng_state(tensors["torch_rng"])
        rng.bit_generator.state = state["rest"]["numpy_rng"]
    except (KeyError, RuntimeError, ValueError, TypeError) as e:
        raise CheckpointError(
            f"{where}: does not hold this run's training state ({str(e).splitlines()[0][:120]})"
        ) from None
    policy.to(device)
    return state["iteration"], [float(x) for x in state["losses"]]


def _task_of(env_id: str) -> str:
    from atg_maniskill.envs.spec import task_names

    for task in task_names():
        if load_spec(task).env_id == env_id:
            return task
    raise PolicyDataError(f"the dataset's env {env_id} is not one of our tasks")


WEIGHTS_FILE = "policy.safetensors"
CONFIG_FILE = "config.json"
LEGACY_FILE = "policy.pt"
"""The pickle checkpoints of earlier versions: never loaded, only converted on request."""
CHECKPOINT_FORMAT = 2
MAX_CONFIG_BYTES = 2**20


class CheckpointError(PolicyDataError):
    """A checkpoint folder that cannot be loaded: missing, damaged, inconsistent, or an old pickle."""


def save_checkpoint(out: Path, policy: DiffusionPolicy, summary: dict) -> None:
    """Weights first, then the config that names them, each atomically."""
    from safetensors.torch import save_file

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / f".{WEIGHTS_FILE}.tmp"
    save_file({k: v.detach().cpu().contiguous() for k, v in policy.state_dict().items()}, str(tmp))
    os.replace(tmp, out / WEIGHTS_FILE)
    (out / f".{CONFIG_FILE}.tmp").write_text(
        json.dumps(dict(summary, checkpoint_format=CHECKPOINT_FORMAT), indent=1) + "\n"
    )
    os.replace(out / f".{CONFIG_FILE}.tmp", out / CONFIG_FILE)


CONFIG_LIMITS = dict(
    obs_dim=(1, 4096),
    obs_horizon=(1, 16),
    action_horizon=(1, 256),
    pred_horizon=(1, 256),
    train_timesteps=(1, 10_000),
    inference_steps=(1, 10_000),
    iters=(0, 10_000_000),
    batch_size=(1, 65_536),
    warmup_steps=(0, 10_000_000),
)
"""Sizes a checkpoint's config may give, checked before the network is built (a 1e8 ``obs_dim``
would allocate 51 GB)."""


def check_policy_config(summary: dict, where: Path) -> PolicyConfig:
    """The checkpoint's ``PolicyConfig``, once every field has its type and a size within
    ``CONFIG_LIMITS`` and the horizons fit together; ``CheckpointError`` naming ``where``."""
    given = summary["policy"]
    valid = {f.name: f.type for f in dataclasses.fields(PolicyConfig)}
    for key, value in given.items():
        if key not in valid:
            raise CheckpointError(f"{where}: policy has an unknown field {key!r}{nearest(key, valid)}")
        kinds = {"int": (int,), "float": (int, float), "str": (str,), "bool": (bool,)}[valid[key]]
        wrong = not isinstance(value, kinds) or isinstance(value, bool) and bool not in kinds
        if wrong or isinstance(value, float) and not math.isfinite(value):
            raise CheckpointError(f"{where}: policy.{key} is {value!r}, expected {valid[key]}")
    sizes = {"obs_dim": summary["obs_dim"], **given}
    for key, (lo, hi) in CONFIG_LIMITS.items():
        if key in sizes and not lo <= sizes[key] <= hi:
            raise CheckpointError(f"{where}: {key} is {sizes[key]}, outside [{lo}, {hi}]")
    cfg = PolicyConfig(**given)
    if cfg.network not in NETWORK_PRESETS:
        raise CheckpointError(f"{where}: unknown network {cfg.network!r}{nearest(cfg.network, NETWORK_PRESETS)}")
    if cfg.obs_horizon - 1 + cfg.action_horizon > cfg.pred_horizon:
        raise CheckpointError(
            f"{where}: obs_horizon {cfg.obs_horizon} - 1 + action_horizon {cfg.action_horizon} "
            f"is more than pred_horizon {cfg.pred_horizon}"
        )
    if cfg.inference_steps > cfg.train_timesteps:
        raise CheckpointError(
            f"{where}: inference_steps {cfg.inference_steps} is more than train_timesteps {cfg.train_timesteps}"
        )
    return cfg


def _policy_from(summary: dict, state: dict[str, torch.Tensor], where: Path) -> DiffusionPolicy:
    pcfg = check_policy_config(summary, where / CONFIG_FILE)
    try:
        policy = DiffusionPolicy(pcfg, int(summary["obs_dim"]))
        levels = summary.get("gripper_levels")  # absent in checkpoints from before it existed: no snapping
        if levels is not None and not (
            isinstance(levels, list) and levels and all(isinstance(v, (int, float)) for v in levels)
        ):
            raise TypeError(f"gripper_levels must be a list of numbers, got {levels!r}")
        policy.gripper_levels = None if levels is None else [float(v) for v in levels]
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{where / CONFIG_FILE}: not a policy config ({e})") from None
    try:
        policy.load_state_dict(state)
    except RuntimeError as e:
        raise CheckpointError(
            f"{where / WEIGHTS_FILE}: does not fit {where / CONFIG_FILE} ({str(e).splitlines()[0].strip()} ...)"
        ) from None
    if not all(torch.isfinite(t).all() for t in state.values()):
        raise CheckpointError(f"{where / WEIGHTS_FILE}: holds NaN or infinite weights")
    return policy.eval()


def load_checkpoint(folder: Path) -> tuple[DiffusionPolicy, dict]:
    """The policy and its summary; ``CheckpointError`` for anything but a sound checkpoint folder."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    folder = Path(folder)
    weights = folder / WEIGHTS_FILE
    if not weights.is_file():
        if (folder / LEGACY_FILE).is_file():
            raise CheckpointError(
                f"{folder / LEGACY_FILE}: a checkpoint of an earlier version, a pickle that can "
                f"run code when loaded, so it is not loaded; if you trust where it came from, "
                f"convert it with `atg convert-checkpoint {folder} --trust`, or train again"
            )
        raise CheckpointError(
            f"no checkpoint in {folder} (expected {WEIGHTS_FILE} and {CONFIG_FILE}; run `atg train` first)"
        )
    summary = read_json(folder / CONFIG_FILE, CheckpointError, MAX_CONFIG_BYTES)
    require(summary, folder / CONFIG_FILE, dict(policy=dict, obs_dim=int, task=str, env_id=str), CheckpointError)
    if summary.get("checkpoint_format") != CHECKPOINT_FORMAT:
        raise CheckpointError(
            f"{folder / CONFIG_FILE}: checkpoint format {summary.get('checkpoint_format')!r}, "
            f"this version reads {CHECKPOINT_FORMAT}"
        )
    try:
        state = load_file(str(weights))
    except (SafetensorError, OSError, ValueError) as e:
        raise CheckpointError(f"{weights}: not a readable safetensors file ({str(e).splitlines()[0]})") from None
    return _policy_from(summary, state, folder), summary


def convert_legacy_checkpoint(folder: Path, trust: bool) -> Path:
    """Write ``policy.safetensors`` + ``config.json`` from an earlier version's ``policy.pt``.

    Only with ``trust``; even then the pickle is read by torch's restricted unpickler
    (``weights_only=True``), which refuses anything but tensors and plain containers, so a file
    crafted to run code fails here instead."""
    import pickle

    folder = Path(folder)
    legacy = folder / LEGACY_FILE
    if not legacy.is_file():
        raise CheckpointError(f"{legacy}: no such file (nothing to convert)")
    if not trust:
        raise CheckpointError(
            f"{legacy}: a pickle can run code when loaded; add --trust if you trust where it came "
            "from (it is then read with torch's restricted unpickler)"
        )
    try:
        blob = torch.load(legacy, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        raise CheckpointError(
            f"{legacy}: holds objects other than tensors and plain values, which could run "
            f"code; refused even with --trust ({str(e).splitlines()[0][:120]})"
        ) from None
    except (EOFError, RuntimeError, OSError) as e:
        raise CheckpointError(f"{legacy}: not a readable torch checkpoint ({str(e).splitlines()[0][:120]})") from None
    if (
        not isinstance(blob, dict)
        or not isinstance(blob.get("summary"), dict)
        or not isinstance(blob.get("state"), dict)
    ):
        raise CheckpointError(f"{legacy}: not a checkpoint of ours (expected a summary and a state dict)")
    summary = {k: v for k, v in blob["summary"].items() if k != "checkpoint_format"}
    policy = _policy_from(summary, blob["state"], folder)
    save_checkpoint(folder, policy, summary)
    return folder / WEIGHTS_FILE
