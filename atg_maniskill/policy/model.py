"""The Diffusion Policy as a module: its config and presets, the DDPM/DDIM schedulers, and the
network wrapper with the normalizers (``DiffusionPolicy``). Training is ``train.py``; saving and
loading, ``checkpoint.py``."""

from __future__ import annotations

import warnings

import torch
from diffusers import DDIMScheduler, DDPMScheduler

from atg_maniskill.policy.config import PolicyConfig
from atg_maniskill.policy.data import ACTION_DIM, Normalizer, PolicyDataError
from atg_maniskill.policy.network import build_network
from atg_maniskill.policy.phase import PhaseSource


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
        self.phase_source: PhaseSource | None = None
        """The discriminators the phase comes from, for ``cfg.phase_cue`` and object-frame actions."""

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
