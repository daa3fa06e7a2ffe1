"""Checkpoints: a folder with ``policy.safetensors`` (the weights and the normalizers' buffers)
and ``config.json`` (the training summary, with the policy config). Loading parses JSON and
safetensors only, so a checkpoint cannot run code; the config is typed and size-checked before the
network is built. Checkpoints from before (``policy.pt``, a pickle) are refused; ``atg
convert-checkpoint CKPT --trust`` converts one, reading it with torch's restricted unpickler."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import torch

from atg_maniskill.decompose.allow_list import SandboxError, function_names
from atg_maniskill.files import replacing, write_json
from atg_maniskill.inputs import nearest, read_json, require
from atg_maniskill.policy.config import ACTION_FRAMES, PolicyConfig
from atg_maniskill.policy.data import PolicyDataError
from atg_maniskill.policy.model import DiffusionPolicy
from atg_maniskill.policy.network import NETWORK_PRESETS
from atg_maniskill.policy.phase import PhaseSource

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

    with replacing(Path(out) / WEIGHTS_FILE) as tmp:
        save_file({k: v.detach().cpu().contiguous() for k, v in policy.state_dict().items()}, str(tmp))
    write_json(Path(out) / CONFIG_FILE, dict(summary, checkpoint_format=CHECKPOINT_FORMAT))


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
    if cfg.action_frame not in ACTION_FRAMES:
        raise CheckpointError(
            f"{where}: policy.action_frame is {cfg.action_frame!r}, expected one of {', '.join(ACTION_FRAMES)}"
        )
    if cfg.inference_steps > cfg.train_timesteps:
        raise CheckpointError(
            f"{where}: inference_steps {cfg.inference_steps} is more than train_timesteps {cfg.train_timesteps}"
        )
    return cfg


def _phase_source(summary: dict, cfg: PolicyConfig, where: Path) -> PhaseSource | None:
    """The discriminators a policy with the phase cue or object-frame actions computes its phase with,
    once the sandbox's allow-list has passed them: the code only ever runs in the sandbox."""
    if not cfg.uses_phase:
        return None
    given = summary.get("phase_source")
    if not isinstance(given, dict) or not all(isinstance(given.get(k), str) for k in ("code", "library")):
        raise CheckpointError(f"{where}: the policy uses the subtask in progress but phase_source is {given!r}")
    try:
        function_names(given["code"])
    except SandboxError as e:
        raise CheckpointError(f"{where}: phase_source.code is refused by the sandbox: {e}") from None
    return PhaseSource(given["code"], given["library"])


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
        policy.phase_source = _phase_source(summary, pcfg, where / CONFIG_FILE)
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
