"""Training resumes from its periodic state to the very weights of an uninterrupted run, and logs
to TensorBoard."""

import json
import signal
import subprocess
import sys
import time

import pytest
from safetensors.torch import load_file

from atg_maniskill.policy.checkpoint import CheckpointError, load_checkpoint
from atg_maniskill.policy.config import TrainConfig
from atg_maniskill.policy.train import train

ITERS, EVERY = 120, 20


def weights(folder):
    return load_file(str(folder / "policy.safetensors"))


def test_a_killed_run_resumes_to_the_weights_of_an_uninterrupted_one(source, tmp_path):
    """The uninterrupted run also saves snapshots; the resumed one doesn't, so their equality also
    shows that taking a snapshot leaves training untouched."""
    dataset = source["button_pressing"]
    whole = tmp_path / "whole"
    train(
        TrainConfig(
            dataset,
            whole,
            preset="smoke",
            iters=ITERS,
            checkpoint_every=EVERY,
            progress=False,
            snapshot_every=2 * EVERY,
        )
    )
    assert not (whole / "train_state.json").exists()  # a finished run keeps only its checkpoint
    snapshots = sorted((whole / "snapshots").iterdir())
    assert [int(f.name) for f in snapshots] == [2 * EVERY, 4 * EVERY]  # the last iteration is the checkpoint itself
    earlier, summary = load_checkpoint(snapshots[0])
    assert summary["iteration"] == 2 * EVERY and 0 < summary["train_s"]
    assert any((earlier.state_dict()[k] != v).any() for k, v in weights(whole).items())
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(whole))
    events.Reload()
    assert [e.step for e in events.Scalars("train/loss")] == list(range(ITERS))
    assert len(events.Scalars("train/lr")) == ITERS

    killed = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "atg_maniskill.cli",
        "train",
        str(dataset),
        "--out",
        str(killed),
        "--preset",
        "smoke",
        "--iters",
        str(ITERS),
        "--checkpoint-every",
        str(EVERY),
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while not (killed / "train_state.json").exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    state = json.loads((killed / "train_state.json").read_text())
    assert 0 < state["iteration"] < ITERS and state["iteration"] % EVERY == 0
    assert not (killed / "policy.safetensors").exists()
    out = subprocess.run(cmd + ["--resume"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    a, b = weights(whole), weights(killed)
    assert a.keys() == b.keys() and all((a[k] == b[k]).all() for k in a)
    loss_a = json.loads((whole / "config.json").read_text())["loss_last"]
    assert json.loads((killed / "config.json").read_text())["loss_last"] == loss_a


def test_resume_refuses_another_runs_state_or_none(source, tmp_path):
    dataset = source["button_pressing"]
    with pytest.raises(CheckpointError, match="no training state"):
        train(TrainConfig(dataset, tmp_path / "none", preset="smoke", iters=10, resume=True, progress=False))
    out = tmp_path / "other"
    out.mkdir()
    (out / "train_state.json").write_text(json.dumps(dict(identity=dict(seed=5), iteration=3, losses=[], rest={})))
    with pytest.raises(CheckpointError, match="a training run with other settings"):
        train(TrainConfig(dataset, out, preset="smoke", iters=10, resume=True, progress=False))


def test_snapshots_are_evaluated_and_their_success_logged_outside_the_training_time(source, tmp_path):
    out = tmp_path / "ckpt"
    started = time.perf_counter()
    summary = train(
        TrainConfig(
            source["button_pressing"], out, preset="smoke", iters=20, snapshot_every=10, eval_episodes=1, progress=False
        )
    )
    wall = time.perf_counter() - started
    report = json.loads((out / "snapshots" / "0000010" / "eval-s0.json").read_text())
    assert report["episodes"] == 1 and report["success_once"] in (0.0, 1.0)
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(out))
    events.Reload()
    assert [(e.step, e.value) for e in events.Scalars("eval/success_once")] == [(10, report["success_once"])]
    # the evaluation (a worker process with its own simulator: seconds) is not training time
    assert summary["train_s"] < wall - 1.0


def test_evaluating_snapshots_needs_snapshots(source, tmp_path):
    with pytest.raises(ValueError, match="--snapshot-every"):
        train(TrainConfig(source["button_pressing"], tmp_path / "x", preset="smoke", iters=5, eval_episodes=2))
