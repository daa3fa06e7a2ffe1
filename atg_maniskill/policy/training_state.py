"""A training run's state on disk, so that ``atg train --resume`` goes on bit for bit: the tensors
(weights, optimizer, EMA, generator) in ``train_state.safetensors``, the rest in
``train_state.json``, TensorBoard logs, and snapshots (optionally evaluated) for learning curves."""

from __future__ import annotations

import json
import time
from pathlib import Path

import torch

from atg_maniskill.files import replacing, write_json
from atg_maniskill.inputs import read_json, require
from atg_maniskill.policy.checkpoint import MAX_CONFIG_BYTES, CheckpointError, save_checkpoint
from atg_maniskill.policy.model import DiffusionPolicy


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
        from atg_maniskill.policy.config import EvaluateConfig
        from atg_maniskill.policy.rollout import evaluate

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

        with replacing(self.out / self.TENSORS) as tmp:
            save_file({k: v.detach().cpu().contiguous() for k, v in tensors.items()}, str(tmp))
        state = dict(identity=self.identity, iteration=iteration, losses=losses, rest=rest)
        write_json(self.out / self.STATE, state, indent=None)  # one line: the losses run to thousands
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

    def abandon(self) -> None:
        """Ctrl-C: leave the TensorBoard writer's thread (a daemon) unjoined. The interrupt may have
        landed inside the writer's queue bookkeeping, and joining its queue could then wait forever;
        the events up to the last checkpoint are already flushed (``save``), and a resumed run purges
        those after it."""
        self.writer = None

    def finish(self) -> None:
        """The run is done and its checkpoint written: its training state is no longer needed."""
        for name in (self.STATE, self.TENSORS):
            (self.out / name).unlink(missing_ok=True)


def saved_train_s(out: Path) -> float:
    """The training time up to the state saved in ``out`` (0 if none, or torn by a kill): what an
    interrupted run has done that a resumed one goes on from."""
    try:
        state = read_json(Path(out) / TrainingRun.STATE, CheckpointError, 64 * MAX_CONFIG_BYTES)
        seconds = state["rest"]["train_s"]
    except (CheckpointError, KeyError, TypeError):
        return 0.0
    return float(seconds) if isinstance(seconds, (int, float)) and seconds > 0 else 0.0


def training_tensors(policy, optimizer, ema) -> dict[str, torch.Tensor]:
    tensors = {f"policy.{k}": v for k, v in policy.state_dict().items()}
    for i, moments in optimizer.state_dict()["state"].items():
        tensors.update({f"optimizer.{i}.{k}": torch.as_tensor(v) for k, v in moments.items()})
    tensors.update({f"ema.{i}": t for i, t in enumerate(ema.shadow_params)})
    tensors["torch_rng"] = torch.get_rng_state()
    return tensors


def restore(run: TrainingRun, policy, optimizer, schedule, ema, rng, device) -> tuple[int, list[float]]:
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
